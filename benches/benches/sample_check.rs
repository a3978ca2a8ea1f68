//! Sample + check, one tick: prepare the sampler, generate every candidate (1008 sampled and the previous
//! plan, N = 50) and check them all, serially and on the rayon pool, in the scene of the paper's first
//! scenario: the R = 100 m curve at 15 m/s on the wet road (mu 0.55) with an obstacle 15 m ahead.
//!
//! Budget (DESIGN section 11): 1 ms median per tick on the 2-core machine. The parts are benchmarked too,
//! to show where the time goes.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use model::{
    ActuatorLimits, Candidate, CostWeights, Discretization, InputPolytope, Obstacle, Road, RoadConfig, Scene,
    Trajectory, VehicleParams,
};
use sampler::{Checker, CheckerConfig, Sampler, SamplerConfig, Selection};

const MU: f64 = 0.55;
const CURVATURE: f64 = 0.01;
const SPEED: f64 = 15.0;

struct Tick {
    sampler: Sampler,
    checker: Checker,
    scene: Scene,
    polytope: InputPolytope,
    state: model::State,
    last_input: model::Input,
    previous: Trajectory,
    batch: Vec<Candidate>,
}

fn setup() -> Tick {
    let vehicle = VehicleParams::default();
    let trim =
        plant::steady_cornering(&vehicle, SPEED, CURVATURE, MU).expect("the curve can be held at 15 m/s");
    let road = Road::new(&RoadConfig::constant_curvature(CURVATURE));
    let obstacle = Obstacle {
        s: 15.0,
        d: 0.0,
        radius: 1.0,
    };
    let scene = Scene::new(road, &[obstacle], MU, 0.0);
    let mut sampler =
        Sampler::new(&SamplerConfig::default(), vehicle, Discretization::default()).expect("default sampler");
    let checker =
        Checker::new(&CheckerConfig::default(), vehicle, CostWeights::default()).expect("default checker");
    let polytope = InputPolytope::new(&vehicle, &ActuatorLimits::default(), MU, 16);
    // A first tick without a previous plan; its warm start plays the optimizer's previous plan after.
    sampler.prepare(&trim.state, &trim.command, &scene, None).unwrap();
    let mut batch = vec![Candidate::zeroed(); sampler.candidate_count() + 1];
    let n = sampler.candidate_count();
    sampler.generate(0, &mut batch[..n]).unwrap();
    let mut selection = Selection::new();
    checker.check(&batch[..n], &scene, &polytope, &mut selection);
    let previous = selection.chosen_in(&batch[..n]).expect("a warm start").trajectory;
    Tick {
        sampler,
        checker,
        scene,
        polytope,
        state: trim.state,
        last_input: trim.command,
        previous,
        batch,
    }
}

fn sample_check(c: &mut Criterion) {
    let mut t = setup();
    let mut group = c.benchmark_group("sample_check");
    group.bench_function("tick_serial", |b| {
        b.iter(|| {
            t.sampler
                .prepare(&t.state, &t.last_input, &t.scene, Some(&t.previous))
                .unwrap();
            t.sampler.generate(0, &mut t.batch).unwrap();
            let mut selection = Selection::new();
            t.checker
                .check_serial(&t.batch, &t.scene, &t.polytope, &mut selection);
            black_box(selection)
        })
    });
    group.bench_function("tick_parallel", |b| {
        b.iter(|| {
            t.sampler
                .prepare(&t.state, &t.last_input, &t.scene, Some(&t.previous))
                .unwrap();
            t.sampler.generate_parallel(0, &mut t.batch).unwrap();
            let mut selection = Selection::new();
            t.checker.check(&t.batch, &t.scene, &t.polytope, &mut selection);
            black_box(selection)
        })
    });
    group.bench_function("prepare", |b| {
        b.iter(|| {
            t.sampler
                .prepare(&t.state, &t.last_input, &t.scene, Some(&t.previous))
                .unwrap()
        })
    });
    t.sampler
        .prepare(&t.state, &t.last_input, &t.scene, Some(&t.previous))
        .unwrap();
    group.bench_function("generate_serial", |b| {
        b.iter(|| t.sampler.generate(0, &mut t.batch).unwrap())
    });
    group.bench_function("generate_parallel", |b| {
        b.iter(|| t.sampler.generate_parallel(0, &mut t.batch).unwrap())
    });
    group.bench_function("check_serial", |b| {
        b.iter(|| {
            let mut selection = Selection::new();
            t.checker
                .check_serial(&t.batch, &t.scene, &t.polytope, &mut selection);
            black_box(selection)
        })
    });
    group.bench_function("check_parallel", |b| {
        b.iter(|| {
            let mut selection = Selection::new();
            t.checker.check(&t.batch, &t.scene, &t.polytope, &mut selection);
            black_box(selection)
        })
    });
    group.finish();
    let mut selection = Selection::new();
    t.checker.check(&t.batch, &t.scene, &t.polytope, &mut selection);
    eprintln!(
        "candidates per tick: {}; counts: {:?}",
        t.batch.len(),
        selection.counts
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3))
        .sample_size(30);
    targets = sample_check
}
criterion_main!(benches);
