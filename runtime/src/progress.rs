//! What the recorder has seen of a run so far, shared with the supervisor that watches the stages: the
//! newest state of the plant and, per stage, the newest tick it reported work on and how many messages it
//! refused. All plain atomics, updated by the recorder's thread and read by the supervisor's.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};

use msg::StageId;
use transport::monotonic_ns;

const NONE: u64 = u64::MAX;

/// When a message was sent: its publication stamp, not when the recorder got to it (a recorder behind on a
/// loaded machine would make every stage look later than it was, and a stall longer); now if unstamped.
fn sent_at(published_ns: u64) -> u64 {
    let now = monotonic_ns();
    if published_ns == 0 {
        now
    } else {
        published_ns.min(now)
    }
}

/// One stage's progress.
#[derive(Debug)]
struct StageProgress {
    tick: AtomicU64,
    /// When the report of `tick` was sent, CLOCK_MONOTONIC ns.
    at_ns: AtomicU64,
    /// When the supervisor last restarted the stage, CLOCK_MONOTONIC ns (0: never).
    restarted_ns: AtomicU64,
    /// The count of refused messages in the stage's newest report (a restarted process counts from 0).
    refused: AtomicU32,
    /// Messages refused over the run, every process of the stage.
    refused_total: AtomicU64,
}

impl StageProgress {
    fn new() -> Self {
        Self {
            tick: AtomicU64::new(NONE),
            at_ns: AtomicU64::new(0),
            restarted_ns: AtomicU64::new(0),
            refused: AtomicU32::new(0),
            refused_total: AtomicU64::new(0),
        }
    }
}

#[derive(Debug)]
pub struct Progress {
    state_tick: AtomicU64,
    state_at_ns: AtomicU64,
    /// The recorder saw the run's final state (the stages are ending).
    run_over: AtomicBool,
    stages: [StageProgress; 5],
}

impl Default for Progress {
    fn default() -> Self {
        Self::new()
    }
}

impl Progress {
    pub fn new() -> Self {
        Self {
            state_tick: AtomicU64::new(NONE),
            state_at_ns: AtomicU64::new(0),
            run_over: AtomicBool::new(false),
            stages: std::array::from_fn(|_| StageProgress::new()),
        }
    }

    /// The recorder saw the plant's state of `tick`, published at `published_ns` (CLOCK_MONOTONIC, 0: unknown);
    /// `last`: the run's final state.
    pub fn state(&self, tick: u64, published_ns: u64, last: bool) {
        if self.newest_state().is_none_or(|t| tick > t) {
            self.state_at_ns.store(sent_at(published_ns), Ordering::Relaxed);
            self.state_tick.store(tick, Ordering::Release);
        }
        if last {
            self.run_over.store(true, Ordering::Release);
        }
    }

    /// Whether the run's final state is out: the stages end on it without working on it, so none is behind.
    pub fn run_over(&self) -> bool {
        self.run_over.load(Ordering::Acquire)
    }

    /// A stage reported its work on `tick` at `published_ns` (CLOCK_MONOTONIC, 0: unknown), having refused
    /// `refused` messages so far.
    pub fn stage(&self, stage: StageId, tick: u64, refused: u32, published_ns: u64) {
        let p = &self.stages[stage as usize];
        if p.tick.load(Ordering::Acquire) == NONE || tick > p.tick.load(Ordering::Acquire) {
            p.at_ns.store(sent_at(published_ns), Ordering::Relaxed);
            p.tick.store(tick, Ordering::Release);
        }
        // the stage counts its refusals from its start: a count below the last one is a new process's
        let before = p.refused.swap(refused, Ordering::Relaxed);
        let new = if refused >= before {
            refused - before
        } else {
            refused
        };
        p.refused_total.fetch_add(u64::from(new), Ordering::Relaxed);
    }

    /// The newest state tick seen, and when it was published (CLOCK_MONOTONIC ns).
    pub fn newest_state(&self) -> Option<u64> {
        let t = self.state_tick.load(Ordering::Acquire);
        (t != NONE).then_some(t)
    }

    pub fn newest_state_at_ns(&self) -> u64 {
        self.state_at_ns.load(Ordering::Relaxed)
    }

    /// The newest tick `stage` reported, and when it sent that report.
    pub fn stage_tick(&self, stage: StageId) -> Option<(u64, u64)> {
        let p = &self.stages[stage as usize];
        let t = p.tick.load(Ordering::Acquire);
        (t != NONE).then(|| (t, p.at_ns.load(Ordering::Relaxed)))
    }

    /// The later of `stage`'s newest report and its restart, CLOCK_MONOTONIC ns (0: neither yet): where its
    /// silence began.
    pub fn active_at_ns(&self, stage: StageId) -> u64 {
        let p = &self.stages[stage as usize];
        p.at_ns
            .load(Ordering::Relaxed)
            .max(p.restarted_ns.load(Ordering::Relaxed))
    }

    /// Whether `stage` reported a tick at or after `tick` since its last restart (a report the process before
    /// it had sent, read after the restart, does not count).
    pub fn reported_since_restart(&self, stage: StageId, tick: u64) -> bool {
        let p = &self.stages[stage as usize];
        self.stage_tick(stage)
            .is_some_and(|(t, at)| t >= tick && at >= p.restarted_ns.load(Ordering::Relaxed))
    }

    /// Messages the stages refused so far, all of them, restarted processes included.
    pub fn refused_total(&self) -> u64 {
        self.stages
            .iter()
            .map(|p| p.refused_total.load(Ordering::Relaxed))
            .sum()
    }

    /// The supervisor restarted `stage` now: its silence counts from here, and only the new process's
    /// reports show it back.
    pub fn restarted(&self, stage: StageId) {
        self.stages[stage as usize]
            .restarted_ns
            .store(monotonic_ns(), Ordering::Relaxed);
    }
}
