//! The checker's node: the batches of the tick whose scene is in, checked in place in arrival order; when
//! all of a tick's batches are checked, the warm start.

use std::time::Instant;

use msg::{MAX_BATCHES_PER_TICK, SceneMsg, StageId, TelemetryMsg, Topic, WarmStartMsg};

use super::protocol::{MAX_TICK_JUMP, Measured, Node, NodeError, Poll, Refusals, Slot, ns_since};
use super::recent::Recent;
use crate::fault::CorruptTicks;
use crate::link::{BatchInlet, HeldBatch, Link, LinkError, Outlet, Received};
use crate::stages::{CheckerBatch, CheckerStage, Stage};

pub struct CheckerPorts<L: Link> {
    pub scenes: L::Inlet<SceneMsg>,
    pub candidates: L::BatchInlet,
    pub warm_starts: L::Outlet<WarmStartMsg>,
    pub telemetry: L::Outlet<TelemetryMsg>,
}

type HeldBatchOf<L> = <<L as Link>::BatchInlet as BatchInlet>::Held;

pub struct CheckerNode<L: Link> {
    stage: CheckerStage,
    scene: Slot<L, SceneMsg>,
    /// The last scenes by tick: a batch is checked against its own tick's scene.
    scenes: Recent<SceneMsg>,
    /// Batches received and not yet checked (their scene is not in yet), held in place.
    pending: Vec<Received<HeldBatchOf<L>>>,
    /// The current tick's batches already checked, held in place until the tick is finished: when none of
    /// its candidates is feasible, the second pass reads them all again.
    checked: Vec<HeldBatchOf<L>>,
    /// The tick being checked, with what was measured so far.
    current: Option<(u64, Measured)>,
    /// The scene the current tick's batches are checked against, fixed at its first batch: both passes
    /// must see the same one (pass 2 relies on pass 1's tests), even if the tick's scene is sent again.
    tick_scene: SceneMsg,
    /// The best candidate so far of the current tick.
    best: WarmStartMsg,
    refusals: Refusals,
    corrupt: CorruptTicks,
    done: bool,
}

impl<L: Link> CheckerNode<L> {
    pub fn new(stage: CheckerStage) -> Self {
        Self {
            stage,
            scene: Slot::new(),
            scenes: Recent::new(),
            pending: Vec::with_capacity(MAX_BATCHES_PER_TICK),
            checked: Vec::with_capacity(MAX_BATCHES_PER_TICK),
            current: None,
            tick_scene: <SceneMsg as msg::Payload>::zeroed(),
            best: <WarmStartMsg as msg::Payload>::zeroed(),
            refusals: Refusals::default(),
            corrupt: CorruptTicks::default(),
            done: false,
        }
    }

    /// Send one corrupt warm start before the real one of each of `ticks` (fault injection).
    pub fn with_corruption_at(mut self, ticks: CorruptTicks) -> Self {
        self.corrupt = ticks;
        self
    }
}

impl<L: Link> Node<L> for CheckerNode<L> {
    type Ports = CheckerPorts<L>;
    const NAME: &'static str = StageId::Checker.name();

    fn open(&self, link: &L) -> Result<CheckerPorts<L>, LinkError> {
        Ok(CheckerPorts {
            scenes: link.inlet()?,
            candidates: link.batch_inlet()?,
            warm_starts: link.outlet()?,
            telemetry: link.outlet()?,
        })
    }

    fn poll(&mut self, ports: &CheckerPorts<L>) -> Result<Poll, NodeError> {
        if self.done {
            return Ok(Poll::Done);
        }
        let scenes = &mut self.scenes;
        self.scene
            .drain_each(&ports.scenes, "checker", &mut self.refusals, |m| scenes.push(m))?;
        if self.scene.get().is_some_and(|s| s.header.run_over()) {
            self.done = true;
            return Ok(Poll::Done);
        }
        // every batch held counts against the reader's borrow limit: when a slow checker has that many, the
        // oldest waiting one goes (its tick cannot be completed in time anyway)
        while !self.pending.is_empty() && self.pending.len() + self.checked.len() >= MAX_BATCHES_PER_TICK {
            self.pending.remove(0);
        }
        if self.checked.len() >= MAX_BATCHES_PER_TICK {
            self.checked.clear();
            self.current = None;
        }
        while self.pending.len() + self.checked.len() < MAX_BATCHES_PER_TICK
            && let Some(batch) = ports.candidates.try_receive()?
        {
            let header = batch.message.header();
            let newest = self.scene.newest_tick();
            if let Err(e) = header.validate(batch.message.len()) {
                self.refusals.note("checker", &e);
            } else if newest.is_some_and(|n| header.header.tick > n.saturating_add(MAX_TICK_JUMP)) {
                self.refusals.note(
                    "checker",
                    &format!("a batch of the implausible tick {}", header.header.tick),
                );
            } else {
                self.pending.push(batch);
            }
        }
        let idle = Ok(Poll::Idle { wake_at: None });
        let mut i = 0;
        while i < self.pending.len() {
            let header = *self.pending[i].message.header();
            let tick = header.header.tick;
            // a stale batch (realtime): older than the tick in progress, or its scene is gone
            if self.current.as_ref().is_some_and(|(t, _)| tick < *t)
                || self.scenes.oldest().is_some_and(|oldest| tick < oldest)
            {
                self.pending.remove(i);
                continue;
            }
            let Some(scene) = self.scenes.get(tick) else {
                i += 1; // its scene is not in yet
                continue;
            };
            // a new tick, or the same tick sent again from its first batch (a restarted sampler)
            if self.current.as_ref().is_none_or(|(t, _)| *t != tick) || header.batch == 0 {
                self.stage.begin(tick);
                self.tick_scene = *scene;
                self.checked.clear();
                let mut measured = Measured::new();
                measured.hop(Topic::Scene, self.scene.hop_ns());
                self.current = Some((tick, measured));
            }
            let batch = self.pending.remove(i);
            let scene = &self.tick_scene;
            let started = Instant::now();
            self.stage.step(
                CheckerBatch {
                    scene,
                    candidates: &batch.message,
                },
                &mut self.best,
            )?;
            let Some((_, measured)) = self.current.as_mut() else {
                unreachable!("the current tick was set above")
            };
            measured.compute_ns += ns_since(started);
            let n = measured.batches as usize;
            if n < MAX_BATCHES_PER_TICK {
                measured.batch_hops_ns[n] = batch.hop_ns;
            }
            measured.batches += 1;
            self.checked.push(batch.message);
            if measured.batches < header.batch_count {
                continue;
            }
            if self.stage.seen() != header.total_candidates as usize {
                return Err(NodeError::LostBatch {
                    tick,
                    seen: self.stage.seen(),
                    total: header.total_candidates as usize,
                });
            }
            let finish = Instant::now();
            let checked = self.checked.iter().map(|b| &b[..]);
            self.stage.finish(checked, scene, &mut self.best)?;
            self.checked.clear();
            measured.refused = self.refusals.count();
            if self.corrupt.due(tick) {
                ports
                    .warm_starts
                    .publish(|w| *w = crate::fault::corrupted(tick))?;
            }
            measured.compute_ns += ns_since(finish);
            self.best.header.compute_time_ns = measured.compute_ns;
            let best = &self.best;
            ports.warm_starts.publish(|out| *out = *best)?;
            measured.publish(&ports.telemetry, StageId::Checker, tick)?;
            self.current = None;
            self.scene.release();
            return Ok(Poll::Busy);
        }
        idle
    }
}
