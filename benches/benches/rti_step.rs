//! One RTI step of the optimizer at N = 50 on the scene of the paper's first experiment: a curve of radius
//! 100 m at 15 m/s on a wet road (mu = 0.55), an obstacle 15 m ahead on the reference line, and a warm start
//! that brakes at 0.5 mu m g while steering to d = 2.2 m (it cannot clear the obstacle that early, so the
//! QP runs with an active lateral slack, the harder case). Benchmarks:
//!
//! - `rti_step/step`: linearise + write/update + solve, the whole tick of the optimizer;
//! - `rti_step/phase/{linearize,build,solve}`: the phases of that step, timed inside it;
//! - `rti_step/refresh/{update,rebuild}`: the step with the data updated in place and with a fresh solver,
//!   and `rti_step/phase/build_rebuild`, the build phase of the latter;
//! - `rti_step/variant/8_facets`: the same step with an 8-facet friction polygon (7 essential rows per stage
//!   instead of 13), to show what the KKT's size costs; not the configuration the project runs.
//!
//! Run: `cargo bench -p benches --bench rti_step` (about a minute).

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use model::{
    ActuatorLimits, ControllerModel, CostWeights, InputPolytope, Scene, State, Trajectory, VehicleParams,
};
use optimizer::fixtures::{Evasion, scene, steady_state_cornering};
use optimizer::{Optimizer, OptimizerConfig, QpRefresh, QpSolverKind, SolverSettings, StepTimings};

struct Bench {
    model: ControllerModel,
    polytope: InputPolytope,
    scene: Scene,
    x0: State,
    warm: Trajectory,
}

fn bench_scene() -> Bench {
    bench_scene_with_facets(16)
}

fn bench_scene_with_facets(facets: usize) -> Bench {
    let model = ControllerModel::new(VehicleParams::default(), 0.1);
    let (kappa, mu) = (0.01, 0.55);
    let polytope = InputPolytope::new(&model.vehicle, &ActuatorLimits::default(), mu, facets);
    let scene = scene(kappa, mu, Some((15.0, 0.0)));
    let (x0, _) = steady_state_cornering(&model, mu, kappa, 15.0);
    let warm = Evasion::new(2.2, 0.5).roll_out(&model, &scene, &polytope, &x0, 50);
    Bench {
        model,
        polytope,
        scene,
        x0,
        warm,
    }
}

fn optimizer(b: &Bench, refresh: QpRefresh) -> Optimizer {
    optimizer_with(b, refresh, QpSolverKind::Clarabel, 50)
}

fn optimizer_with(b: &Bench, refresh: QpRefresh, solver: QpSolverKind, horizon: usize) -> Optimizer {
    let settings = SolverSettings {
        refresh,
        ..SolverSettings::default()
    };
    let mut opt = Optimizer::new(
        OptimizerConfig {
            qp_solver: solver,
            horizon,
            ..OptimizerConfig::default()
        },
        settings,
        b.model,
        ActuatorLimits::default(),
        CostWeights::default(),
    )
    .expect("default configuration");
    // The first tick lays out the pattern for this friction's rows of U(mu); benchmark the ticks after it.
    let first = opt.step(&b.x0, &b.warm, &b.scene, &b.polytope);
    assert!(first.status.is_solved(), "{:?}", first.status);
    opt
}

/// Time one phase of the step as the optimizer measures it.
fn phase(c: &mut Criterion, name: &str, refresh: QpRefresh, pick: fn(&StepTimings) -> f64) {
    let b = bench_scene();
    let mut opt = optimizer(&b, refresh);
    c.bench_function(name, |bencher| {
        bencher.iter_custom(|iterations| {
            let mut total = Duration::ZERO;
            for _ in 0..iterations {
                let r = opt.step(black_box(&b.x0), &b.warm, &b.scene, &b.polytope);
                total += Duration::from_secs_f64(pick(&r.timings) * 1e-6);
            }
            total
        })
    });
}

/// `rti_step/{riccati,clarabel}` at N = 50 on the same scene and warm start, and
/// `rti_step/scaling/{riccati,clarabel}/N{30,50,64}`.
fn solvers(c: &mut Criterion) {
    let b = bench_scene();
    for solver in QpSolverKind::ALL {
        let mut opt = optimizer_with(&b, QpRefresh::Update, solver, 50);
        let r = opt.step(&b.x0, &b.warm, &b.scene, &b.polytope);
        eprintln!(
            "rti_step/{}: {:?} in {} iterations, J* = {:.6}, split linearise {:.1} build {:.1} solve {:.1} (factor {:.1}, kkt solves {:.1}, residuals {:.1}) us",
            solver.name(),
            r.status,
            r.iterations,
            r.cost,
            r.timings.linearize_us,
            r.timings.build_us,
            r.timings.solve_us,
            r.timings.factor_us,
            r.timings.kkt_solve_us,
            r.timings.residuals_us,
        );
        c.bench_function(&format!("rti_step/{}", solver.name()), |bencher| {
            bencher.iter(|| opt.step(black_box(&b.x0), black_box(&b.warm), &b.scene, &b.polytope))
        });
    }
    for solver in QpSolverKind::ALL {
        for horizon in [30, 50, 64] {
            let warm = Evasion::new(2.2, 0.5).roll_out(&b.model, &b.scene, &b.polytope, &b.x0, horizon);
            let scaled = Bench {
                warm,
                ..bench_scene()
            };
            let mut opt = optimizer_with(&scaled, QpRefresh::Update, solver, horizon);
            c.bench_function(
                &format!("rti_step/scaling/{}/N{horizon}", solver.name()),
                |bencher| {
                    bencher.iter(|| {
                        opt.step(
                            black_box(&scaled.x0),
                            black_box(&scaled.warm),
                            &scaled.scene,
                            &scaled.polytope,
                        )
                    })
                },
            );
        }
    }
}

fn rti_step(c: &mut Criterion) {
    let b = bench_scene();
    let mut opt = optimizer(&b, QpRefresh::Update);
    let r = opt.step(&b.x0, &b.warm, &b.scene, &b.polytope);
    eprintln!(
        "rti_step: N = 50, {:?} in {} iterations, J* = {:.3} (warm start {:.3}), slack_d = {:.3} m, KKT {:?}",
        r.status,
        r.iterations,
        r.cost,
        r.warm_start_cost,
        r.slack[1],
        opt.linear_solver_info().map(|i| (i.nnzA, i.nnzL)),
    );
    c.bench_function("rti_step/step", |bencher| {
        bencher.iter(|| opt.step(black_box(&b.x0), black_box(&b.warm), &b.scene, &b.polytope))
    });

    // The model's linearisation alone, as the step does it.
    c.bench_function("rti_step/phase/linearize", |bencher| {
        bencher.iter_custom(|iterations| {
            let started = Instant::now();
            for _ in 0..iterations {
                for k in 0..b.warm.steps() {
                    let x = b.warm.state(k);
                    let kappa = b.scene.road.curvature_at(x[0]);
                    black_box(b.model.linearize(&x, &b.warm.input(k), b.scene.mu, kappa));
                }
            }
            started.elapsed()
        })
    });
    phase(c, "rti_step/phase/build", QpRefresh::Update, |t| t.build_us);
    phase(c, "rti_step/phase/solve", QpRefresh::Update, |t| t.solve_us);
    phase(c, "rti_step/phase/build_rebuild", QpRefresh::Rebuild, |t| {
        t.build_us
    });

    for (name, refresh) in [
        ("rti_step/refresh/update", QpRefresh::Update),
        ("rti_step/refresh/rebuild", QpRefresh::Rebuild),
    ] {
        let mut opt = optimizer(&b, refresh);
        c.bench_function(name, |bencher| {
            bencher.iter(|| opt.step(black_box(&b.x0), black_box(&b.warm), &b.scene, &b.polytope))
        });
    }

    let eight = bench_scene_with_facets(8);
    let mut opt = optimizer(&eight, QpRefresh::Update);
    c.bench_function("rti_step/variant/8_facets", |bencher| {
        bencher.iter(|| {
            opt.step(
                black_box(&eight.x0),
                black_box(&eight.warm),
                &eight.scene,
                &eight.polytope,
            )
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(40)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4));
    targets = solvers, rti_step
}
criterion_main!(benches);
