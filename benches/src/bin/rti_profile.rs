//! A small driver for profilers (callgrind, perf): `REPS` RTI steps of one solver on the `rti_step`
//! benchmark scene (N = 50, R = 100 m curve at 15 m/s, mu = 0.55, obstacle 15 m ahead, active lateral
//! slack), after one step that lays the solver out.
//!
//! Run: `cargo run --release -p benches --bin rti_profile -- riccati 200`, or under
//! `valgrind --tool=callgrind --dump-instr=yes target/release/rti_profile riccati 20`.

use std::time::Instant;

use model::{ActuatorLimits, ControllerModel, CostWeights, InputPolytope, VehicleParams};
use optimizer::fixtures::{Evasion, scene, steady_state_cornering};
use optimizer::{Optimizer, OptimizerConfig, QpSolverKind, SolverSettings};

fn main() {
    let mut args = std::env::args().skip(1);
    let solver = args
        .next()
        .and_then(|s| QpSolverKind::from_name(&s))
        .unwrap_or(QpSolverKind::Riccati);
    let reps: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(200);
    let horizon: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(50);
    let model = ControllerModel::new(VehicleParams::default(), 0.1);
    let (kappa, mu) = (0.01, 0.55);
    let polytope = InputPolytope::new(&model.vehicle, &ActuatorLimits::default(), mu, 16);
    let scene = scene(kappa, mu, Some((15.0, 0.0)));
    let (x0, _) = steady_state_cornering(&model, mu, kappa, 15.0);
    let warm = Evasion::new(2.2, 0.5).roll_out(&model, &scene, &polytope, &x0, horizon);
    let mut opt = Optimizer::new(
        OptimizerConfig {
            qp_solver: solver,
            horizon,
            ..OptimizerConfig::default()
        },
        SolverSettings::default(),
        model,
        ActuatorLimits::default(),
        CostWeights::default(),
    )
    .expect("default configuration");
    let first = opt.step(&x0, &warm, &scene, &polytope);
    assert!(first.status.is_solved(), "{:?}", first.status);
    let mut times = Vec::with_capacity(reps);
    let mut split = [0.0_f64; 4];
    let mut last = first;
    for _ in 0..reps {
        let started = Instant::now();
        last = opt.step(std::hint::black_box(&x0), &warm, &scene, &polytope);
        times.push(started.elapsed().as_secs_f64() * 1e6);
        let t = &last.timings;
        split[0] += t.factor_us;
        split[1] += t.kkt_solve_us;
        split[2] += t.residuals_us;
        split[3] += t.solve_us;
    }
    times.sort_by(f64::total_cmp);
    let r = reps.max(1) as f64;
    println!(
        "{}: N = {horizon}, {:?} in {} iterations, J* = {:.9}, u0 = [{:.3}, {:.3}]; step median {:.1} us, min {:.1} us; \
         per step solve {:.1} = factor {:.1} + kkt solves {:.1} + residuals {:.1} us",
        solver.name(),
        last.status,
        last.iterations,
        last.cost,
        last.input[0],
        last.input[1],
        times[times.len() / 2],
        times[0],
        split[3] / r,
        split[0] / r,
        split[1] / r,
        split[2] / r,
    );
}
