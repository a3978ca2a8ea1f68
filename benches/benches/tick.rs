//! The whole in-process tick of Algorithm 1 (scene, sample in 4 batches, check, select, one RTI step, plant
//! step, and the recorder's share) at N = 50 with ~1009 candidates, through the same nodes and in-memory
//! link as `saarti run`, and the selection step on its own.
//!
//! - `tick/first`: tick 0 of the default scenario (R = 100 m curve at 15 m/s, wet road, obstacle 15 m ahead):
//!   the friction estimate has not converged, the QP starts from a fresh solver state;
//! - `tick/mid_run`: tick 5 of the same run (adaptive U(mu), a previous plan among the candidates), with the
//!   Riccati QP (the default); `tick/mid_run_clarabel` the same tick with Clarabel, the reference;
//! - every tick runs on a worker of the tick pool, as `saarti run` runs its loop (`runtime::threads`);
//! - `select/merge_4_batches`: folding the selections of four checked batches into the tick's and copying the
//!   chosen candidate out, what the checker does after checking.
//!
//! Budget (DESIGN section 11): the whole tick <= 3 ms p99. Criterion reports the median; the p99 of a whole
//! closed-loop run is in the run's JSON `timing.cycle_us` (docs/PERFORMANCE.md has both).
//! Run: `cargo bench -p benches --bench tick`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use runtime::inproc::InprocPipeline;
use runtime::scenario::Scenario;
use runtime::{RunOptions, Strategy};

fn at_tick(ticks: usize) -> InprocPipeline {
    at_tick_with(ticks, optimizer::QpSolverKind::Riccati)
}

fn at_tick_with(ticks: usize, qp_solver: optimizer::QpSolverKind) -> InprocPipeline {
    let mut scenario = Scenario::default();
    scenario.optimizer.qp_solver = qp_solver;
    let mut lp = InprocPipeline::new(&scenario, &RunOptions::inproc(Strategy::SaaRti))
        .expect("the default scenario is valid");
    for _ in 0..ticks {
        lp.tick().expect("the default scenario runs");
    }
    lp
}

fn bench_tick(c: &mut Criterion) {
    let mut group = c.benchmark_group("tick");
    group.sample_size(40).measurement_time(Duration::from_secs(4));
    // on a worker of the tick pool, where `saarti run` runs its loop (`InprocPipeline::run`)
    group.bench_function("first", |b| {
        runtime::threads::on_tick_pool(|| {
            b.iter_batched(
                || at_tick(0),
                |mut lp| black_box(lp.tick().map(|()| lp.state().header.tick)),
                BatchSize::PerIteration,
            )
        })
    });
    group.bench_function("mid_run", |b| {
        runtime::threads::on_tick_pool(|| {
            b.iter_batched(
                || at_tick(5),
                |mut lp| black_box(lp.tick().map(|()| lp.state().header.tick)),
                BatchSize::PerIteration,
            )
        })
    });
    // the reference QP solver beside the default one
    group.bench_function("mid_run_clarabel", |b| {
        runtime::threads::on_tick_pool(|| {
            b.iter_batched(
                || at_tick_with(5, optimizer::QpSolverKind::Clarabel),
                |mut lp| black_box(lp.tick().map(|()| lp.state().header.tick)),
                BatchSize::PerIteration,
            )
        })
    });
    group.finish();
}

fn bench_select(c: &mut Criterion) {
    use model::Candidate;
    use sampler::Selection;
    // four checked batches of the tick's candidates
    let scenario = Scenario::default();
    let vehicle = scenario.vehicle;
    let trim = plant::steady_cornering(&vehicle, 15.0, 0.01, 0.55).expect("trim");
    let scene = model::Scene::new(model::Road::new(&scenario.road), &scenario.obstacles(), 0.55, 0.0);
    let polytope = model::InputPolytope::new(&vehicle, &scenario.limits, 0.55, 16);
    let mut s = sampler::Sampler::new(&scenario.sampler, vehicle, scenario.discretization).expect("sampler");
    s.prepare(&trim.state, &trim.command, &scene, None)
        .expect("prepare");
    let mut candidates = vec![Candidate::zeroed(); s.candidate_count()];
    s.generate(0, &mut candidates).expect("generate");
    let checker = scenario.build_checker().expect("checker");
    let quarter = candidates.len().div_ceil(4);
    let parts: Vec<Selection> = candidates
        .chunks(quarter)
        .map(|batch| {
            let mut sel = Selection::new();
            checker.check_serial(batch, &scene, &polytope, &mut sel);
            sel
        })
        .collect();
    c.bench_function("select/merge_4_batches", |b| {
        b.iter(|| {
            let mut tick = Selection::new();
            let mut chosen = Candidate::zeroed();
            for (part, batch) in parts.iter().zip(candidates.chunks(quarter)) {
                tick.merge(part);
                if let Some(c) = tick.chosen_in(batch) {
                    chosen = *c;
                }
            }
            black_box((tick, chosen.index))
        })
    });
}

criterion_group!(benches, bench_tick, bench_select);
criterion_main!(benches);
