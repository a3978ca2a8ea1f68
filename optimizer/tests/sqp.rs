//! The converged SQP mode: fixed point, nonlinear model, obstacle side, refusals.

mod common;

use common::{Case, FEASIBLE_CASES, optimizer, setup};
use model::idx;
use optimizer::{PassingSide, QpSolverKind, SolverSettings, SqpStatus};

const TOLERANCE: f64 = 1e-6;

/// Scenes where the SQP converges to `TOLERANCE`: braking in lane (no rear slip) wet and dry, and the dry
/// R = 100 m curve. Where the optimum brakes at the polygon's pure-braking vertex while the vehicle moves
/// sideways, the controller model's rear capacity `sqrt(max(0, (mu Fzr)^2 - Fxr^2))` is not differentiable
/// at the optimum and the SQP stops within about 1e-1 to 1e-4 instead (reported as Stalled or
/// MaxIterations; see the crate documentation).
const CONVERGING: [Case; 3] = [
    FEASIBLE_CASES[1],
    Case {
        name: "straight, wet, braking in lane",
        mu: 0.55,
        ..FEASIBLE_CASES[1]
    },
    Case {
        name: "curve R = 100 m, dry, braking in lane",
        target_d: 0.0,
        ..FEASIBLE_CASES[2]
    },
];

#[test]
fn the_converged_sqp_is_a_fixed_point_and_satisfies_the_nonlinear_model() {
    for solver in QpSolverKind::ALL {
        for case in &CONVERGING {
            let s = setup(case);
            let mut opt = optimizer(&s, common::config(solver), SolverSettings::default());
            let rti = opt.step(&s.x0, &s.warm, &s.scene, &s.polytope);
            let sqp = opt.solve_to_convergence(&s.x0, &s.warm, &s.scene, &s.polytope, TOLERANCE, 300);
            assert_eq!(
                sqp.status,
                SqpStatus::Converged,
                "{}: last step {}",
                case.name,
                sqp.last_step
            );
            assert!(sqp.last_step <= TOLERANCE);
            // one more QP from the result changes nothing (to Clarabel's precision: with the two corner rows
            // per stage in its fixed pattern, results version 7, its step from the converged point of the dry
            // braking case is 1.24e-6 instead of below 1e-6; the Riccati solver's stays below 1e-6)
            let again_tolerance = match solver {
                QpSolverKind::Clarabel => 2.0 * TOLERANCE,
                _ => TOLERANCE,
            };
            let again =
                opt.solve_to_convergence(&s.x0, &sqp.trajectory, &s.scene, &s.polytope, again_tolerance, 1);
            assert_eq!(
                again.status,
                SqpStatus::Converged,
                "{} ({solver:?}): one more step moved {}",
                case.name,
                again.last_step
            );
            assert!(
                again.last_step <= again_tolerance,
                "{}: one more step moved {}",
                case.name,
                again.last_step
            );
            // the iterate satisfies the nonlinear model to the tolerance
            assert!(
                sqp.max_defect <= TOLERANCE,
                "{}: defect {}",
                case.name,
                sqp.max_defect
            );
            assert!((sqp.trajectory.state(0) - s.x0).amax() <= 1e-9);
            // and it is better than the warm start and than one RTI step from it
            assert!(
                sqp.cost < sqp.initial_cost && sqp.cost <= rti.cost + 1e-6,
                "{}",
                case.name
            );
            assert!((sqp.initial_cost - rti.warm_start_cost).abs() <= 1e-12);
            // The RTI step afterwards uses the RTI settings again.
            assert!(opt.step(&s.x0, &s.warm, &s.scene, &s.polytope).status.is_solved());
        }
    }
}

#[test]
fn the_sqp_keeps_the_side_of_the_initial_guess() {
    for solver in QpSolverKind::ALL {
        let left = setup(&FEASIBLE_CASES[0]);
        let right = setup(&Case {
            target_d: -2.2,
            ..FEASIBLE_CASES[0]
        });
        let obstacle = left.scene.obstacles()[0];
        let clearance = obstacle.radius + 0.5 * left.model.vehicle.width;
        for (s, side) in [(&left, PassingSide::Left), (&right, PassingSide::Right)] {
            let mut opt = optimizer(s, common::config(solver), SolverSettings::default());
            let sqp = opt.solve_to_convergence(&s.x0, &s.warm, &s.scene, &s.polytope, TOLERANCE, 40);
            assert!(
                matches!(
                    sqp.status,
                    SqpStatus::Converged | SqpStatus::Stalled | SqpStatus::MaxIterations
                ),
                "{:?}",
                sqp.status
            );
            assert_eq!(sqp.sides.as_slice(), &[side]);
            assert!(
                sqp.cost < sqp.initial_cost,
                "{side:?}: {} vs {}",
                sqp.cost,
                sqp.initial_cost
            );
            // beside the obstacle the centre of mass stays on the guess's side and the footprint keeps clear
            // of it, up to the slack (the bound is the band `clearance` from the centre, or the guess's own d
            // where it passes at an angle clear of the obstacle)
            let slack = sqp.slack[1] + 1e-3;
            for k in 0..=50 {
                let x = sqp.trajectory.state(k);
                let beside = (x[idx::S] - 0.19 - obstacle.s).abs() <= 2.0 + obstacle.radius;
                if beside {
                    let d = x[idx::D];
                    let pose = model::Pose {
                        s: x[idx::S],
                        d,
                        dpsi: x[idx::DPSI],
                    };
                    let clear = s
                        .scene
                        .road
                        .obstacle_clearance(&s.model.vehicle, &pose, &obstacle);
                    assert!(
                        clear >= -slack || (d - obstacle.d).abs() >= clearance - slack,
                        "step {k}: d {d}, clearance {clear}"
                    );
                    match side {
                        PassingSide::Left => assert!(d > obstacle.d, "step {k}: d {d}"),
                        PassingSide::Right => assert!(d < obstacle.d, "step {k}: d {d}"),
                    }
                }
            }
        }
    }
}

#[test]
fn the_sqp_refuses_unusable_input() {
    for solver in QpSolverKind::ALL {
        let s = setup(&FEASIBLE_CASES[1]);
        let mut opt = optimizer(&s, common::config(solver), SolverSettings::default());
        for (tolerance, iterations) in [(0.0, 10), (f64::NAN, 10), (1e-6, 0)] {
            let r = opt.solve_to_convergence(&s.x0, &s.warm, &s.scene, &s.polytope, tolerance, iterations);
            assert_eq!(r.status, SqpStatus::InvalidInput);
            assert_eq!(r.iterations, 0);
        }
        let mut short = s.warm;
        short.len = 10;
        let r = opt.solve_to_convergence(&s.x0, &short, &s.scene, &s.polytope, 1e-6, 10);
        assert_eq!(r.status, SqpStatus::InvalidInput);
    }
}
