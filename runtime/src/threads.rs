//! The worker threads of the tick path: which rayon pool the sampler and the checker fan out on, and how
//! many threads it has in each mode (issue 12; measured in docs/PERFORMANCE.md, "Threads").
//!
//! - **In process** ([`on_tick_pool`]): the whole loop (every node's poll) runs *on a worker of one pool
//!   sized to the machine*. A parallel call from a pool worker pushes its halves onto that worker's own
//!   deque and starts on the first at once, while the other workers steal the rest; from a thread outside
//!   the pool (how the loop ran before) every call queued its job in the pool's injector, woke a sleeping
//!   worker, and blocked the caller on a condition variable until the job was done, so each of the nine
//!   parallel calls of a tick (four batches generated, four screened, the finish) paid two thread wake-ups
//!   (40-70 us each on an idle VM) with neither core working in between. Inside the pool the calls of one
//!   tick follow each other closely enough that the second worker is still spinning (rayon sleeps a worker
//!   only after about 32 rounds of yielding), so a tick pays at most one wake-up, at its start, and the
//!   caller works meanwhile.
//! - **Stage processes** ([`stage_threads`]): five processes share the machine, and in ipc mode the
//!   sampler and the checker already run at the same time (the checker screens batch `i` while the
//!   sampler fills batch `i + 1`); each with a pool of all cores would put four busy threads on two cores.
//!   Each runs its loop on a worker of its own pool (as in process), with the thread counts of
//!   [`stage_threads`].

use std::sync::OnceLock;

use msg::StageId;

/// Cores this process may run on (its affinity mask; 1 when unknown).
pub fn machine_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A pool of `threads` workers named `{name}-{i}`.
pub fn build_pool(
    name: &'static str,
    threads: usize,
) -> Result<rayon::ThreadPool, rayon::ThreadPoolBuildError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .thread_name(move |i| format!("{name}-{i}"))
        .build()
}

/// The in-process tick pool: one per process, as many workers as cores, built on first use.
pub fn tick_pool() -> &'static rayon::ThreadPool {
    static POOL: OnceLock<rayon::ThreadPool> = OnceLock::new();
    POOL.get_or_init(|| {
        // Building a pool fails only when the OS refuses threads; nothing on the tick path can go on then.
        build_pool("tick", machine_cores()).expect("the OS refused the tick pool's threads")
    })
}

/// Run `op` on a worker of the tick pool, so the parallel calls inside it start on the calling worker;
/// on the current thread when it is a worker of some rayon pool already (a Monte Carlo worker, whose pool
/// is the machine's).
pub fn on_tick_pool<R: Send>(op: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() {
        op()
    } else {
        tick_pool().install(op)
    }
}

/// Worker threads of stage `stage`'s pool in ipc mode on a machine with `cores` cores: the sampler all
/// of them, the checker half of them (at least one), every other stage one (it makes no parallel calls).
///
/// Why (docs/PERFORMANCE.md, "Threads"): the roll-out is about three quarters of the sample-and-check work
/// and the sampler is the only stage busy before the first batch is out, so it gets every core; the
/// checker's share of a batch is a quarter of the sampler's, it overlaps the sampler's next batch, and with
/// all cores it put a third busy thread on a 2-core machine, stretching the sampler's batches by as much as
/// it saved.
pub fn stage_threads(stage: StageId, cores: usize) -> usize {
    match stage {
        StageId::Sampler => cores.max(1),
        StageId::Checker => (cores / 2).max(1),
        _ => 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loop_runs_on_a_tick_pool_worker_and_nested_calls_stay_there() {
        let outer = on_tick_pool(|| {
            let here = rayon::current_thread_index();
            let nested = on_tick_pool(rayon::current_thread_index);
            (here, nested, rayon::current_num_threads())
        });
        assert!(outer.0.is_some(), "the loop runs on a worker");
        assert_eq!(outer.0, outer.1, "a nested call does not hop to another pool");
        assert_eq!(outer.2, machine_cores());
    }

    #[test]
    fn stage_pools_never_exceed_the_machine() {
        for cores in [1, 2, 4, 8] {
            let busy = stage_threads(StageId::Sampler, cores) + stage_threads(StageId::Checker, cores);
            assert!(busy <= cores + cores / 2 + 1, "{cores} cores: {busy} threads");
            assert!(stage_threads(StageId::Checker, cores) >= 1);
        }
        assert_eq!(stage_threads(StageId::Optimizer, 8), 1);
    }
}
