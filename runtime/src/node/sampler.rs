//! The sampler's node: when the state and the scene of a new tick are in (and, in lockstep, the plan of the
//! tick before, which becomes a candidate), the tick's candidates in batches.

use std::time::Instant;

use msg::{CandidateBatchHeader, MsgHeader, PlanMsg, PlantStateMsg, SceneMsg, StageId, TelemetryMsg, Topic};

use super::protocol::{Measured, Node, NodeError, Poll, Refusals, Slot, ns_since};
use crate::fault::CorruptTicks;
use crate::link::{BatchOutlet, Link, LinkError};
use crate::options::Clock;
use crate::stages::{BatchPlan, SamplerBatch, SamplerStage, Stage};

pub struct SamplerPorts<L: Link> {
    pub states: L::Inlet<PlantStateMsg>,
    pub scenes: L::Inlet<SceneMsg>,
    pub plans: L::Inlet<PlanMsg>,
    pub candidates: L::BatchOutlet,
    pub telemetry: L::Outlet<TelemetryMsg>,
}

pub struct SamplerNode<L: Link> {
    stage: SamplerStage,
    clock: Clock,
    /// Candidates per batch on the candidate service.
    max_batch: usize,
    state: Slot<L, PlantStateMsg>,
    scene: Slot<L, SceneMsg>,
    plan: Slot<L, PlanMsg>,
    next_tick: u64,
    last_plan_tick: Option<u64>,
    refusals: Refusals,
    corrupt: CorruptTicks,
    done: bool,
}

impl<L: Link> SamplerNode<L> {
    /// `batches` is the split of the scenario's candidates ([`BatchPlan::of`]).
    pub fn new(stage: SamplerStage, clock: Clock, batches: BatchPlan) -> Self {
        Self {
            stage,
            clock,
            max_batch: batches.per_batch,
            state: Slot::new(),
            scene: Slot::new(),
            plan: Slot::new(),
            next_tick: 0,
            last_plan_tick: None,
            refusals: Refusals::default(),
            corrupt: CorruptTicks::default(),
            done: false,
        }
    }

    /// Send one corrupt batch before the real ones of each of `ticks` (fault injection).
    pub fn with_corruption_at(mut self, ticks: CorruptTicks) -> Self {
        self.corrupt = ticks;
        self
    }
}

impl<L: Link> Node<L> for SamplerNode<L> {
    type Ports = SamplerPorts<L>;
    const NAME: &'static str = StageId::Sampler.name();

    /// The candidate writer is opened for the node's batch length.
    fn open(&self, link: &L) -> Result<SamplerPorts<L>, LinkError> {
        Ok(SamplerPorts {
            states: link.inlet()?,
            scenes: link.inlet()?,
            plans: link.inlet()?,
            candidates: link.batch_outlet(self.max_batch)?,
            telemetry: link.outlet()?,
        })
    }

    fn poll(&mut self, ports: &SamplerPorts<L>) -> Result<Poll, NodeError> {
        if self.done {
            return Ok(Poll::Done);
        }
        self.state.drain(&ports.states, "sampler", &mut self.refusals)?;
        self.scene.drain(&ports.scenes, "sampler", &mut self.refusals)?;
        self.plan.drain(&ports.plans, "sampler", &mut self.refusals)?;
        let plan_hop_ns = self.plan.hop_ns();
        if let Some(p) = self.plan.get() {
            if self.last_plan_tick.is_none_or(|t| p.header.tick > t) {
                self.stage.remember_plan(p);
                self.last_plan_tick = Some(p.header.tick);
            }
            self.plan.release();
        }
        let over = |h: &MsgHeader| h.run_over();
        if self.scene.get().is_some_and(|s| over(&s.header))
            || self.state.get().is_some_and(|s| over(&s.header))
        {
            self.done = true;
            return Ok(Poll::Done);
        }
        let idle = Ok(Poll::Idle { wake_at: None });
        let (Some(t), Some(scene_tick)) = (self.state.tick(), self.scene.tick()) else {
            return idle;
        };
        if t != scene_tick || t < self.next_tick {
            return idle;
        }
        // lockstep: the plan of the previous tick must be in before this tick's candidates are made
        if self.clock == Clock::Lockstep && t > 0 && self.last_plan_tick != Some(t - 1) {
            return idle;
        }
        let (Some(state), Some(scene)) = (self.state.get(), self.scene.get()) else {
            return idle;
        };
        let compute = Instant::now();
        let total = self.stage.prepare(state, scene)?;
        let layout = BatchPlan {
            total,
            per_batch: self.max_batch,
        };
        let mut compute_ns = ns_since(compute);
        if self.corrupt.due(t) {
            ports
                .candidates
                .publish(layout.per_batch.min(total), |header, candidates| {
                    header.header.tick = t;
                    crate::fault::corrupt_batch(header, candidates);
                })?;
        }
        let stage = &mut self.stage;
        for b in 0..layout.count() {
            let range = layout.range(b);
            let batch_start = Instant::now();
            ports
                .candidates
                .publish(range.len(), |header, candidates| -> Result<(), NodeError> {
                    stage.step(SamplerBatch { first: range.start }, candidates)?;
                    compute_ns += ns_since(batch_start);
                    *header = CandidateBatchHeader {
                        header: MsgHeader {
                            compute_time_ns: compute_ns,
                            ..MsgHeader::new(t)
                        },
                        batch: b as u32,
                        batch_count: layout.count() as u32,
                        first_index: range.start as u32,
                        total_candidates: total as u32,
                    };
                    Ok(())
                })??;
        }
        let mut measured = Measured::new();
        measured.compute_ns = compute_ns;
        measured.hop(Topic::PlantState, self.state.hop_ns());
        measured.hop(Topic::Scene, self.scene.hop_ns());
        measured.hop(Topic::Plan, plan_hop_ns);
        measured.refused = self.refusals.count();
        measured.publish(&ports.telemetry, StageId::Sampler, t)?;
        self.next_tick = t + 1;
        self.state.release();
        self.scene.release();
        Ok(Poll::Busy)
    }
}
