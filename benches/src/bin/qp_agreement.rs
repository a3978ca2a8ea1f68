//! The agreement study behind `optimizer/tests/agreement.rs`, with settings from the command line: the
//! Riccati interior point against Clarabel at tight tolerances on the closed-loop QP fixtures, with the
//! iteration counts and the worst differences (objective, states, inputs, `u*_0`, slacks).
//!
//! Run: `cargo run --release -p benches --bin qp_agreement -- [key=value ...]` with Riccati settings
//! `tol_gap_abs`, `tol_gap_rel`, `tol_feas`, `initial_mu`, `initial_slack_floor`, `max_iter` and `verbose=1`
//! (one line per QP).

use model::{ActuatorLimits, InputPolytope, VehicleParams};
use optimizer::fixtures::QpFixture;
use optimizer::{Objective, Optimizer, QpSolverKind, RiccatiSettings, SolverSettings};

fn optimizer(solver: QpSolverKind, objective: Objective, settings: SolverSettings) -> Optimizer {
    optimizer::fixtures::default_optimizer(solver, objective, settings)
}

fn main() {
    let mut riccati = RiccatiSettings::default();
    let mut verbose = false;
    let mut clarabel_refine = true;
    let (mut c_gap, mut c_feas, mut c_reg, mut c_eq) = (1e-9, 1e-10, 1e-8, true);
    let mut only: Option<usize> = None;
    for arg in std::env::args().skip(1) {
        let Some((key, value)) = arg.split_once('=') else {
            panic!("expected key=value, got {arg}");
        };
        let v: f64 = value.parse().expect("a number");
        match key {
            "tol_gap_abs" => riccati.tol_gap_abs = v,
            "tol_gap_rel" => riccati.tol_gap_rel = v,
            "tol_feas" => riccati.tol_feas = v,
            "initial_mu" => riccati.initial_mu = v,
            "initial_slack_floor" => riccati.initial_slack_floor = v,
            "max_iter" => riccati.max_iter = v as u32,
            "max_step_fraction" => riccati.max_step_fraction = v,
            "polish" => riccati.polish = v != 0.0,
            "verbose" => verbose = v != 0.0,
            "clarabel_refine" => clarabel_refine = v != 0.0,
            "clarabel_gap" => c_gap = v,
            "clarabel_feas" => c_feas = v,
            "clarabel_reg" => c_reg = v,
            "clarabel_equilibrate" => c_eq = v != 0.0,
            "only" => only = Some(v as usize),
            _ => panic!("unknown key {key}"),
        }
    }
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../optimizer/tests/data/qp_fixtures.bin"
    );
    let fixtures = QpFixture::decode(&std::fs::read(path).expect("fixture file")).expect("fixtures");
    let vehicle = VehicleParams::default();
    let limits = ActuatorLimits::default();
    let tight = SolverSettings {
        tol_gap_abs: c_gap,
        tol_gap_rel: c_gap,
        tol_feas: c_feas,
        static_regularization_constant: c_reg,
        equilibrate: c_eq,
        iterative_refinement: clarabel_refine,
        max_iter: 200,
        ..SolverSettings::default()
    };
    let ours = SolverSettings {
        riccati,
        ..SolverSettings::default()
    };
    let (mut w_obj, mut w_x, mut w_u, mut w_u0, mut w_s) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    let mut iterations = Vec::new();
    let mut time = 0.0;
    let mut mismatched = 0;
    for (n, f) in fixtures.iter().enumerate() {
        if only.is_some_and(|o| o != n) {
            continue;
        }
        let scene = f.scene();
        let polytope = InputPolytope::new(&vehicle, &limits, scene.mu, 16);
        let x0 = model::State::from(f.x0);
        let mut reference = optimizer(QpSolverKind::Clarabel, f.objective, tight.clone());
        let mut ric = optimizer(QpSolverKind::Riccati, f.objective, ours.clone());
        let c = reference.step(&x0, &f.warm, &scene, &polytope);
        let r = ric.step(&x0, &f.warm, &scene, &polytope);
        if !c.status.is_solved() || !r.status.is_solved() {
            if c.status != r.status {
                mismatched += 1;
            }
            println!(
                "QP {n}: Clarabel {:?}, Riccati {:?} ({} it)",
                c.status, r.status, r.iterations
            );
            continue;
        }
        iterations.push(r.iterations);
        time += r.timings.solve_us;
        let d_obj = (r.objective - c.objective).abs();
        let scale = c.objective.abs().max(c.warm_start_objective.abs()).max(1e-2);
        let (mut dx, mut du) = (0.0_f64, 0.0_f64);
        for k in 0..=50 {
            for i in 0..6 {
                dx = dx.max((r.plan.states[k][i] - c.plan.states[k][i]).abs());
            }
            if k < 50 {
                for j in 0..2 {
                    du = du.max((r.plan.inputs[k][j] - c.plan.inputs[k][j]).abs() / 1000.0);
                }
            }
        }
        let ds = (0..3)
            .map(|i| (r.slack[i] - c.slack[i]).abs())
            .fold(0.0, f64::max);
        let du0 = (r.input - c.input).amax();
        if verbose {
            println!(
                "QP {n:3} ic {} mu {:.2} strat {} tick {:3}: it {:2} (clarabel {:2}) obj {:.3e} rel, dx {:.1e} du {:.1e} kN du0 {:.2e} N ds {:.1e}; J {:.6e} {:?} {:?}",
                f.initial_condition,
                f.mu_act,
                f.strategy,
                f.tick,
                r.iterations,
                c.iterations,
                d_obj / scale,
                dx,
                du,
                du0,
                ds,
                c.objective,
                c.status,
                r.status
            );
        }
        w_obj = w_obj.max(d_obj / scale);
        w_x = w_x.max(dx);
        w_u = w_u.max(du);
        w_u0 = w_u0.max(du0);
        w_s = w_s.max(ds);
    }
    iterations.sort_unstable();
    let mean = iterations.iter().map(|&i| f64::from(i)).sum::<f64>() / iterations.len() as f64;
    println!(
        "{} QPs ({} solved by both, {mismatched} with different outcomes): objective {w_obj:.1e} rel, states {w_x:.1e}, inputs {w_u:.1e} kN, \
         u0 {w_u0:.2e} N, slacks {w_s:.1e}; Riccati iterations median {} mean {mean:.2} max {}; solve time mean {:.1} us",
        fixtures.len(),
        iterations.len(),
        iterations[iterations.len() / 2],
        iterations[iterations.len() - 1],
        time / iterations.len() as f64,
    );
}
