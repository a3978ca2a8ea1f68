//! The RTI step: feasibility of the warm start, optimality against it, the constraints of eq. 4 on the
//! solution, in-place updates against fresh builds, the SSS-MPC objective and the fallbacks.

mod common;

use common::{FEASIBLE_CASES, TIGHT_CASE, assert_feasible_candidate, optimizer, setup};
use model::{Input, idx};
use optimizer::bounds::{PassingSides, StageBounds, stage_bounds};
use optimizer::{
    Objective, OptimizerConfig, QpRefresh, QpSolverKind, QpStatus, SolverSettings, max_scaled_difference,
};

/// Settings that solve the QP to near machine precision, for comparisons between solutions.
fn tight() -> SolverSettings {
    SolverSettings {
        tol_gap_abs: 1e-10,
        tol_gap_rel: 1e-10,
        tol_feas: 1e-10,
        iterative_refinement: true,
        max_iter: 100,
        ..SolverSettings::default()
    }
}

#[test]
fn the_warm_start_is_feasible_with_zero_slack_and_the_optimum_is_never_worse() {
    for solver in QpSolverKind::ALL {
        for case in &FEASIBLE_CASES {
            let s = setup(case);
            assert_feasible_candidate(&s, case);
            let mut opt = optimizer(&s, common::config(solver), SolverSettings::default());
            let r = opt.step(&s.x0, &s.warm, &s.scene, &s.polytope);
            assert_eq!(r.status, QpStatus::Solved, "{}", case.name);
            assert!(!r.applied_fallback);
            // Delta = 0 meets every bound without slack, so it is a feasible point of the QP ...
            assert_eq!(r.warm_start_slack, [0.0; 3], "{}", case.name);
            assert_eq!(r.warm_start_objective, r.warm_start_cost, "{}", case.name);
            // ... and the optimum is no worse than it (the gap tolerance is 1e-4 relative).
            let tolerance = 1e-4 * (1.0 + r.warm_start_objective.abs());
            assert!(
                r.cost + r.slack_penalty <= r.warm_start_cost + tolerance,
                "{}: J* {} + penalty {} > J^ {}",
                case.name,
                r.cost,
                r.slack_penalty,
                r.warm_start_cost
            );
            assert!((r.objective - (r.cost + r.slack_penalty)).abs() <= 1e-12 * r.objective.abs());
            // The sampled warm start is suboptimal; the QP improves on it by more than the solver's tolerance.
            assert!(
                r.cost < 0.95 * r.warm_start_cost,
                "{}: {} vs {}",
                case.name,
                r.cost,
                r.warm_start_cost
            );
            assert_eq!(r.input, Input::from(r.plan.inputs[0]));
        }
    }
}

#[test]
fn the_solution_satisfies_the_linearised_dynamics_the_polytope_and_the_soft_bounds() {
    for solver in QpSolverKind::ALL {
        for case in FEASIBLE_CASES.iter().chain([&TIGHT_CASE]) {
            let s = setup(case);
            let config = common::config(solver);
            let mut opt = optimizer(&s, config, SolverSettings::default());
            let r = opt.step(&s.x0, &s.warm, &s.scene, &s.polytope);
            assert!(r.status.is_solved(), "{}: {:?}", case.name, r.status);
            let plan = &r.plan;
            assert_eq!(plan.steps(), config.horizon);
            assert!((plan.state(0) - s.x0).amax() <= 1e-6, "{}: x_0 != x_t", case.name);
            let mut bounds = [StageBounds::default(); 51];
            let sides = PassingSides::of(&s.warm, 50, &s.scene, &s.model.vehicle);
            stage_bounds(&config, &s.model.vehicle, &s.warm, &s.scene, &sides, &mut bounds);
            for k in 0..config.horizon {
                let (xh, uh) = (s.warm.state(k), s.warm.input(k));
                let lin = s
                    .model
                    .linearize(&xh, &uh, s.scene.mu, s.scene.road.curvature_at(xh[idx::S]));
                let predicted = lin.a * (plan.state(k) - xh) + lin.b * (plan.input(k) - uh) + lin.next;
                let residual = (predicted - plan.state(k + 1)).amax();
                assert!(
                    residual <= 1e-5,
                    "{}: dynamics residual {residual} at step {k}",
                    case.name
                );
                // H u <= h to the feasibility tolerance (1e-6 of kN-scaled data: well below 0.1 N)
                let excess = s.polytope.violation(&plan.input(k)).worst();
                assert!(
                    excess <= 0.1,
                    "{}: input {k} is {excess} N outside U(mu)",
                    case.name
                );
            }
            for (k, b) in bounds.iter().enumerate() {
                let x = plan.state(k);
                for (family, (interval, value)) in [(b.s, x[idx::S]), (b.d, x[idx::D]), (b.vx, x[idx::VX])]
                    .into_iter()
                    .enumerate()
                {
                    let sigma = r.slack[family] + 1e-5;
                    assert!(
                        value >= interval[0] - sigma && value <= interval[1] + sigma,
                        "{}: bound {family} at step {k}: {value} outside {interval:?} by more than the slack",
                        case.name
                    );
                }
            }
        }
    }
}

#[test]
fn a_warm_start_that_violates_a_bound_is_absorbed_by_the_slack() {
    for solver in QpSolverKind::ALL {
        let s = setup(&TIGHT_CASE);
        let mut opt = optimizer(&s, common::config(solver), SolverSettings::default());
        let r = opt.step(&s.x0, &s.warm, &s.scene, &s.polytope);
        assert_eq!(r.status, QpStatus::Solved);
        // The warm start cannot clear an obstacle 15 m ahead on a wet road: it needs lateral slack ...
        assert!(r.warm_start_slack[1] > 0.5, "{:?}", r.warm_start_slack);
        // ... which the QP reduces, at a lower objective.
        assert!(r.slack[1] < r.warm_start_slack[1]);
        assert!(r.objective < r.warm_start_objective);
    }
}

#[test]
fn an_updated_solver_gives_the_same_solution_as_a_freshly_built_one() {
    for solver in QpSolverKind::ALL {
        let first = setup(&FEASIBLE_CASES[0]);
        // Same friction (same rows of U(mu)): an in-place update. Other friction: a new pattern.
        for next in [&FEASIBLE_CASES[3], &FEASIBLE_CASES[1]] {
            let second = setup(next);
            let mut updated = optimizer(&first, common::config(solver), tight());
            let r1 = updated.step(&first.x0, &first.warm, &first.scene, &first.polytope);
            assert!(r1.status.is_solved());
            let r2 = updated.step(&second.x0, &second.warm, &second.scene, &second.polytope);
            let rebuild = SolverSettings {
                refresh: QpRefresh::Rebuild,
                ..tight()
            };
            let mut fresh = optimizer(&second, common::config(solver), rebuild);
            let f = fresh.step(&second.x0, &second.warm, &second.scene, &second.polytope);
            assert_eq!(
                (r2.status, f.status),
                (QpStatus::Solved, QpStatus::Solved),
                "{}",
                next.name
            );
            let difference = max_scaled_difference(&r2.plan, &f.plan, 50);
            // The objectives must agree to the solver's tolerance (below). The plans agree to 1e-6 but on the
            // curve, where Clarabel's in-place update and its rebuild reach the optimum along a weakly curved
            // direction (the inputs' weights are 1e-8) from different first iterates: since results version 8
            // (an arc-length bound at the steps whose warm-start corner is past the obstacle band) they end
            // 1e-5 apart (scaled) at objectives equal to 2e-12 relative.
            assert!(
                difference <= 1e-5,
                "{} ({solver:?}): updated and fresh differ by {difference}",
                next.name
            );
            assert!((r2.objective - f.objective).abs() <= 1e-8 * (1.0 + f.objective.abs()));
            assert!((r2.slack[1] - f.slack[1]).abs() <= 1e-8);
        }
    }
}

#[test]
fn prepare_then_feedback_is_the_same_step() {
    for solver in QpSolverKind::ALL {
        let s = setup(&FEASIBLE_CASES[2]);
        let mut split = optimizer(&s, common::config(solver), SolverSettings::default());
        let mut whole = optimizer(&s, common::config(solver), SolverSettings::default());
        assert!(split.prepare(&s.warm, &s.scene, &s.polytope).is_ok());
        let a = split.feedback(&s.x0);
        let b = whole.step(&s.x0, &s.warm, &s.scene, &s.polytope);
        assert_eq!(a.plan, b.plan);
        assert_eq!(a.status, b.status);
        let t = a.timings;
        assert!(t.total_us >= t.linearize_us + t.build_us + t.solve_us, "{t:?}");
    }
}

#[test]
fn the_sss_mpc_objective_tracks_the_warm_start_and_differs_from_minimising_the_cost() {
    for solver in QpSolverKind::ALL {
        for case in &FEASIBLE_CASES {
            let s = setup(case);
            let tracking = OptimizerConfig {
                objective: Objective::TrackWarmStart,
                ..common::config(solver)
            };
            let mut sss = optimizer(&s, tracking, SolverSettings::default());
            let mut saa = optimizer(&s, common::config(solver), SolverSettings::default());
            let t = sss.step(&s.x0, &s.warm, &s.scene, &s.polytope);
            let m = saa.step(&s.x0, &s.warm, &s.scene, &s.polytope);
            assert!(t.status.is_solved() && m.status.is_solved(), "{}", case.name);
            // At the warm start's own initial state the tracking optimum is the warm start itself.
            let to_warm = max_scaled_difference(&t.plan, &s.warm, 50);
            assert!(
                to_warm <= 1e-2,
                "{}: tracking plan is {to_warm} from the warm start",
                case.name
            );
            assert!(
                t.objective <= 1e-3,
                "{}: tracking objective {}",
                case.name,
                t.objective
            );
            let to_saa = max_scaled_difference(&m.plan, &s.warm, 50);
            // (the Fx step limit keeps one QP within a quarter of the friction budget of the warm start)
            assert!(to_saa > 0.1, "{}: minimising J moved only {to_saa}", case.name);
            assert!(t.cost > m.cost, "{}", case.name);

            // From a state 0.3 m off the warm start, the tracking plan returns to it.
            let mut shifted = s.x0;
            shifted[idx::D] += 0.3;
            let back = sss.step(&shifted, &s.warm, &s.scene, &s.polytope);
            assert!(back.status.is_solved());
            let offset = |k: usize| (back.plan.states[k][idx::D] - s.warm.states[k][idx::D]).abs();
            assert!(
                offset(0) > 0.29 && offset(20) < 0.05 && offset(50) < 0.01,
                "{}",
                case.name
            );
        }
        // The objective can be switched on a built optimizer.
        let s = setup(&FEASIBLE_CASES[1]);
        let mut opt = optimizer(&s, common::config(solver), SolverSettings::default());
        opt.set_objective(Objective::TrackWarmStart);
        let r = opt.step(&s.x0, &s.warm, &s.scene, &s.polytope);
        assert!(max_scaled_difference(&r.plan, &s.warm, 50) <= 1e-2);
    }
}

#[test]
fn a_failed_solve_applies_the_warm_start_and_says_so() {
    for solver in QpSolverKind::ALL {
        let s = setup(&FEASIBLE_CASES[0]);
        let mut one_iteration = SolverSettings {
            max_iter: 1,
            ..SolverSettings::default()
        };
        one_iteration.riccati.max_iter = 1;
        let mut opt = optimizer(&s, common::config(solver), one_iteration);
        let r = opt.step(&s.x0, &s.warm, &s.scene, &s.polytope);
        assert_eq!(r.status, QpStatus::MaxIterations);
        assert!(r.applied_fallback);
        assert_eq!(r.input, s.warm.input(0));
        assert_eq!(r.plan, s.warm);
        assert_eq!(r.cost, r.warm_start_cost);
        assert_eq!(r.iterations, 1);
    }
}

#[test]
fn unusable_input_is_refused_with_the_warm_start_applied() {
    for solver in QpSolverKind::ALL {
        let s = setup(&FEASIBLE_CASES[0]);
        let mut opt = optimizer(&s, common::config(solver), SolverSettings::default());

        let mut x0 = s.x0;
        x0[idx::VY] = f64::NAN;
        let r = opt.step(&x0, &s.warm, &s.scene, &s.polytope);
        assert_eq!((r.status, r.applied_fallback), (QpStatus::InvalidInput, true));
        assert_eq!(r.input, s.warm.input(0));

        let mut short = s.warm;
        short.len = 49;
        let r = opt.step(&s.x0, &short, &s.scene, &s.polytope);
        assert_eq!(r.status, QpStatus::InvalidInput);
        assert_eq!(r.input, s.warm.input(0));

        let mut scene = s.scene;
        scene.obstacles[0].d = f64::INFINITY;
        assert_eq!(
            opt.step(&s.x0, &s.warm, &scene, &s.polytope).status,
            QpStatus::InvalidInput
        );

        let mut broken = s.warm;
        broken.inputs[0] = [f64::NAN, 0.0];
        let r = opt.step(&s.x0, &broken, &s.scene, &s.polytope);
        assert_eq!(r.status, QpStatus::InvalidInput);
        assert_eq!(
            r.input,
            Input::zeros(),
            "a non-finite warm start falls back to zero force"
        );

        // feedback without a prepare has nothing to solve
        let mut idle = optimizer(&s, common::config(solver), SolverSettings::default());
        assert_eq!(idle.feedback(&s.x0).status, QpStatus::InvalidInput);

        // and a good tick afterwards solves normally
        assert_eq!(
            opt.step(&s.x0, &s.warm, &s.scene, &s.polytope).status,
            QpStatus::Solved
        );
    }
}

/// The plan brakes harder than its warm start (the cost wants the car stopped soon), so it is beside the
/// obstacle at steps where the warm start has already passed it; the side bound covers those steps too, so
/// the plan's own footprint stays clear of the obstacle (exact footprint test). With the bound at the warm
/// start's steps only, the first case's plan overlapped it by 0.031 m. (The band is in `d` only, so a plan
/// that turns the footprint at the same `d` can still overlap an obstacle; these cases do not.)
#[test]
fn a_plan_that_brakes_harder_than_its_warm_start_stays_clear_of_the_obstacle() {
    for solver in QpSolverKind::ALL {
        let mut exercised = 0;
        for case in FEASIBLE_CASES.iter().filter(|c| c.obstacle.is_some()) {
            let s = setup(case);
            let mut opt = optimizer(&s, common::config(solver), SolverSettings::default());
            let r = opt.step(&s.x0, &s.warm, &s.scene, &s.polytope);
            assert_eq!(r.status, QpStatus::Solved, "{}", case.name);
            let n = r.plan.steps();
            let shorter = s.warm.state(n)[idx::S] - r.plan.state(n)[idx::S];
            exercised += usize::from(shorter > 1.0);
            let obstacle = s.scene.obstacles()[0];
            let worst = (0..=n)
                .map(|k| {
                    let x = r.plan.state(k);
                    let pose = model::Pose {
                        s: x[idx::S],
                        d: x[idx::D],
                        dpsi: x[idx::DPSI],
                    };
                    s.scene
                        .road
                        .obstacle_clearance(&s.model.vehicle, &pose, &obstacle)
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                worst >= -1e-3 - r.slack[1],
                "{}: the plan stops {shorter:.2} m shorter and overlaps the obstacle by {:.3} m",
                case.name,
                -worst
            );
        }
        assert!(
            exercised >= 2,
            "only {exercised} cases brake harder than the warm start"
        );
    }
}
