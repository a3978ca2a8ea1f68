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
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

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

/// A pool of `threads` workers named `{name}-{i}`, each made real-time ([`make_realtime`]) on core
/// `(first_core + i) % cores` when `rt`.
pub fn build_pool_rt(
    name: &'static str,
    threads: usize,
    rt: Option<(usize, i32)>,
) -> Result<rayon::ThreadPool, rayon::ThreadPoolBuildError> {
    let builder = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .thread_name(move |i| format!("{name}-{i}"));
    match rt {
        None => builder.build(),
        Some((first_core, priority)) => builder
            .start_handler(move |i| {
                make_realtime(name, (first_core + i) % machine_cores(), priority);
            })
            .build(),
    }
}

/// Whether the tick pool's workers are made real-time when it is built ([`set_tick_pool_realtime`]).
static TICK_POOL_RT: AtomicBool = AtomicBool::new(false);

/// Make the tick pool's workers real-time (`saarti run --rt` in process): worker `i` pinned to core `i`,
/// SCHED_FIFO at [`PRIORITY`]. Call it before the first run; a pool built already stays as it is (false
/// is returned then).
pub fn set_tick_pool_realtime() -> bool {
    TICK_POOL_RT.store(true, Ordering::SeqCst);
    TICK_POOL.get().is_none()
}

static TICK_POOL: OnceLock<rayon::ThreadPool> = OnceLock::new();

/// The in-process tick pool: one per process, as many workers as cores, built on first use.
pub fn tick_pool() -> &'static rayon::ThreadPool {
    TICK_POOL.get_or_init(|| {
        let rt = TICK_POOL_RT.load(Ordering::SeqCst).then_some((0, PRIORITY));
        // Building a pool fails only when the OS refuses threads; nothing on the tick path can go on then.
        build_pool_rt("tick", machine_cores(), rt).expect("the OS refused the tick pool's threads")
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
/// Why (docs/PERFORMANCE.md, "Threads", all four choices measured on 2 cores): the roll-out is about three
/// quarters of the sample-and-check work and the sampler is the only stage busy before the first batch is
/// out, so it gets every core (one thread: a slower cycle); the checker's share of a batch is a quarter of
/// the sampler's and it overlaps the sampler's next batch, so a second checker thread gave the same cycle
/// with twice to three times the context switches.
pub fn stage_threads(stage: StageId, cores: usize) -> usize {
    match stage {
        StageId::Sampler => cores.max(1),
        StageId::Checker => (cores / 2).max(1),
        _ => 1,
    }
}

/// SCHED_FIFO priority of every stage thread under `--rt` (1..=99; the plant, which keeps the clock, one
/// above). One level for the rest: a stage runs until it blocks, so no stage preempts another in the middle
/// of a batch, and the kernel's own threads (priority 50 and above for interrupts) still preempt them.
pub const PRIORITY: i32 = 40;

/// How long a stage under `--rt` polls its inputs before it blocks on a wake-up: longer than the gaps
/// between the messages of one tick (a batch every 0.1-0.3 ms), so a busy pipeline never waits for the
/// 40-70 us wake-up of an idle VM, and short against the tick (10 ms at Ts = 0.01 s), so an idle stage
/// gives its core back.
pub const SPIN_BEFORE_BLOCK: Duration = Duration::from_micros(200);

/// The spin of `--rt`: [`SPIN_BEFORE_BLOCK`], or `SAARTI_RT_SPIN_US` microseconds when set (to measure other
/// choices; 0 blocks at once). `None` when the variable is not a number.
pub fn spin_before_block() -> Option<Duration> {
    match std::env::var("SAARTI_RT_SPIN_US") {
        Err(_) => Some(SPIN_BEFORE_BLOCK),
        Ok(text) => text.parse::<u64>().ok().map(Duration::from_micros),
    }
}

/// Core and priority of stage `stage`'s (first) thread under `--rt` on `cores` cores: the plant and the
/// publisher on core 0, the checker and the optimizer on the last core, the sampler's workers from core 0
/// up (its pool has every core), so the checker's one worker shares a core with the sampler's last one
/// and the two overlap on different cores for the rest.
pub fn rt_placement(stage: StageId, cores: usize) -> (usize, i32) {
    let last = cores.max(1) - 1;
    match stage {
        StageId::Plant => (0, PRIORITY + 1),
        StageId::Publisher | StageId::Sampler => (0, PRIORITY),
        StageId::Checker | StageId::Optimizer => (last, PRIORITY),
    }
}

/// Pin the calling thread to `core` and give it SCHED_FIFO `priority`, where the OS permits: each refusal
/// is a warning naming what to grant (CAP_SYS_NICE, an `rtprio` limit, a cpuset with the core), not a
/// failure; the thread then runs as before. Returns whether both took effect.
pub fn make_realtime(label: &str, core: usize, priority: i32) -> bool {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET write within it for core < CPU_SETSIZE.
    let pinned = unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        libc::CPU_SET(core % libc::CPU_SETSIZE as usize, &mut set);
        // pid 0: the calling thread
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    };
    if !pinned {
        tracing::warn!(
            thread = label,
            core,
            error = %std::io::Error::last_os_error(),
            "--rt: cannot pin to the core (not in this process's cpuset?); running unpinned"
        );
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self is always valid for the calling thread; param outlives the call.
    let fifo = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if fifo != 0 {
        tracing::warn!(
            thread = label,
            priority,
            error = %std::io::Error::from_raw_os_error(fifo),
            "--rt: SCHED_FIFO not permitted (grant CAP_SYS_NICE or an rtprio limit); running at normal priority"
        );
    }
    pinned && fifo == 0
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
