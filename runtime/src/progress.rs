//! What the recorder has seen of a run so far, shared with the supervisor that watches the stages: the
//! newest state of the plant and, per stage, the newest tick it reported work on and how many messages it
//! refused. All plain atomics, updated by the recorder's thread and read by the supervisor's.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

use msg::StageId;
use transport::monotonic_ns;

const NONE: u64 = u64::MAX;

/// One stage's progress.
#[derive(Debug)]
struct StageProgress {
    tick: AtomicU64,
    at_ns: AtomicU64,
    refused: AtomicU32,
}

impl StageProgress {
    fn new() -> Self {
        Self {
            tick: AtomicU64::new(NONE),
            at_ns: AtomicU64::new(0),
            refused: AtomicU32::new(0),
        }
    }
}

#[derive(Debug)]
pub struct Progress {
    state_tick: AtomicU64,
    state_at_ns: AtomicU64,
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
            stages: std::array::from_fn(|_| StageProgress::new()),
        }
    }

    /// The recorder saw the plant's state of `tick`.
    pub fn state(&self, tick: u64) {
        if self.newest_state().is_none_or(|t| tick > t) {
            self.state_at_ns.store(monotonic_ns(), Ordering::Relaxed);
            self.state_tick.store(tick, Ordering::Release);
        }
    }

    /// A stage reported its work on `tick`, having refused `refused` messages so far.
    pub fn stage(&self, stage: StageId, tick: u64, refused: u32) {
        let p = &self.stages[stage as usize];
        if p.tick.load(Ordering::Acquire) == NONE || tick > p.tick.load(Ordering::Acquire) {
            p.at_ns.store(monotonic_ns(), Ordering::Relaxed);
            p.tick.store(tick, Ordering::Release);
        }
        p.refused.fetch_max(refused, Ordering::Relaxed);
    }

    /// The newest state tick seen, and when it was first seen (CLOCK_MONOTONIC ns).
    pub fn newest_state(&self) -> Option<u64> {
        let t = self.state_tick.load(Ordering::Acquire);
        (t != NONE).then_some(t)
    }

    pub fn newest_state_at_ns(&self) -> u64 {
        self.state_at_ns.load(Ordering::Relaxed)
    }

    /// The newest tick `stage` reported, and when.
    pub fn stage_tick(&self, stage: StageId) -> Option<(u64, u64)> {
        let p = &self.stages[stage as usize];
        let t = p.tick.load(Ordering::Acquire);
        (t != NONE).then(|| (t, p.at_ns.load(Ordering::Relaxed)))
    }

    /// Messages `stage` refused so far.
    pub fn refused(&self, stage: StageId) -> u32 {
        self.stages[stage as usize].refused.load(Ordering::Relaxed)
    }

    /// A restarted stage starts reporting from scratch; keep its newest tick, reset nothing else.
    pub fn restarted(&self, stage: StageId) {
        self.stages[stage as usize]
            .at_ns
            .store(monotonic_ns(), Ordering::Relaxed);
    }
}
