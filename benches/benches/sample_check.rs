//! Sample + check, one tick: prepare the sampler, generate every candidate (the default set: 1057 sampled,
//! the previous plan and its 6 perturbations, 1064 in all, N = 50; docs/CHOICES.md) and check them, serially
//! and on the rayon pool, on the R = 100 m curve at 15 m/s on the wet road (mu 0.55), the paper's first
//! scenario, in two scenes:
//!
//! - `tick_*` (the benchmark of issue 12, unchanged): the obstacle 15 m ahead on the line. No candidate is
//!   feasible (all but a few collide), so the checker's second pass (the least-violating candidate) runs.
//! - `tick_*_feasible`: the same curve with the obstacle 40 m ahead, where about a quarter of the
//!   candidates are feasible (the counts are printed at the end).
//!
//! The check is the fast path as the runtime runs it: the tick's candidates in 4 batches
//! (`BatchPlan::DEFAULT_BATCHES`), each screened as it comes, then `finish` over all of them, called from a
//! worker of the tick pool (`runtime::threads::on_tick_pool`) as the in-process loop calls them;
//! `tick_parallel_outside_pool*` is the same tick called from the benchmark's own thread, as the loop did
//! before (every parallel call wakes the pool and waits for it). The
//! reference full check (`check_full`) is measured beside it in the same run, so the two can be compared
//! on a machine whose load moves between runs.
//!
//! - `tick_*_grid_only`, `tick_*_feasible_grid_only`: the two ticks with version 6's candidate set (the
//!   DESIGN grid 21 x 4 x 12 and the previous plan, 1009), in the same run.
//!
//! Budgets (DESIGN section 11, issue 12): <= 0.5 ms median where candidates are feasible, <= 1 ms where
//! none is, on the 2-core machine. The parts are benchmarked too, to show where the time goes.

use std::hint::black_box;
use std::time::Duration;

use benches::sample_scene::setup;
use criterion::{Criterion, criterion_group, criterion_main};
use runtime::threads::on_tick_pool;
use sampler::SamplerConfig;

fn scene(c: &mut Criterion, suffix: &str, obstacle_ds: f64, config: &SamplerConfig, parts: bool) {
    let mut t = setup(obstacle_ds, config);
    let mut group = c.benchmark_group("sample_check");
    for (mode, parallel) in [("serial", false), ("parallel", true)] {
        // on a worker of the tick pool, as the runtime calls them (runtime::threads)
        group.bench_function(format!("tick_{mode}{suffix}"), |b| {
            on_tick_pool(|| {
                b.iter(|| {
                    t.prepare();
                    t.generate(parallel);
                    black_box(t.check(parallel))
                })
            })
        });
        if !parts {
            // the tick alone, for comparing candidate sets in one run
            continue;
        }
        group.bench_function(format!("tick_{mode}_full_check{suffix}"), |b| {
            on_tick_pool(|| {
                b.iter(|| {
                    t.prepare();
                    t.generate(parallel);
                    black_box(t.check_full(parallel))
                })
            })
        });
    }
    if !parts {
        group.finish();
        t.prepare();
        t.generate(true);
        eprintln!(
            "scene{suffix}: obstacle {obstacle_ds} m ahead, {} candidates, {} feasible",
            t.batch.len(),
            t.check(true).counts.feasible
        );
        return;
    }
    group.bench_function(format!("tick_parallel_overlapped{suffix}"), |b| {
        on_tick_pool(|| b.iter(|| black_box(t.tick_overlapped())))
    });
    // the same tick called from outside the pool, as the runtime did before: each of its nine parallel
    // calls queues a job, wakes a worker and blocks until it is done
    group.bench_function(format!("tick_parallel_outside_pool{suffix}"), |b| {
        b.iter(|| {
            t.prepare();
            t.generate(true);
            black_box(t.check(true))
        })
    });
    group.bench_function(format!("prepare{suffix}"), |b| b.iter(|| t.prepare()));
    t.prepare();
    for (mode, parallel) in [("serial", false), ("parallel", true)] {
        group.bench_function(format!("generate_{mode}{suffix}"), |b| {
            on_tick_pool(|| b.iter(|| t.generate(parallel)))
        });
        group.bench_function(format!("check_{mode}{suffix}"), |b| {
            on_tick_pool(|| b.iter(|| black_box(t.check(parallel))))
        });
        group.bench_function(format!("check_full_{mode}{suffix}"), |b| {
            on_tick_pool(|| b.iter(|| black_box(t.check_full(parallel))))
        });
    }
    group.finish();
    let overlapped = on_tick_pool(|| t.tick_overlapped());
    let (fast, full) = (t.check(true), t.check_full(true));
    assert_eq!(
        (overlapped.chosen(), overlapped.counts),
        (fast.chosen(), fast.counts),
        "overlapping the stages changes nothing"
    );
    assert_eq!(
        fast.chosen().map(|c| c.index),
        full.chosen().map(|c| c.index),
        "the fast path and the full check choose the same candidate"
    );
    eprintln!(
        "scene{suffix}: obstacle {obstacle_ds} m ahead, {} candidates, {} feasible; \
         first failures {:?}; every reason {:?}",
        t.batch.len(),
        fast.counts.feasible,
        fast.counts,
        full.counts
    );
}

fn sample_check(c: &mut Criterion) {
    let families = SamplerConfig::default();
    scene(c, "", 15.0, &families, true);
    scene(c, "_feasible", 40.0, &families, true);
    // Version 6's candidate set (the DESIGN grid 21 x 4 x 12 and the previous plan, 1009), measured in the
    // same run so that the load of the machine does not enter the comparison.
    let grid_only = SamplerConfig::grid_only();
    scene(c, "_grid_only", 15.0, &grid_only, false);
    scene(c, "_feasible_grid_only", 40.0, &grid_only, false);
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
