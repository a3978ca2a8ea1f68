//! The optimizer's node: when the state, the scene and the warm start of a tick are in, one RTI step.

use std::time::Instant;

use msg::{PlanMsg, PlantStateMsg, SceneMsg, StageId, TelemetryMsg, Topic, WarmStartMsg};

use super::protocol::{Measured, Node, NodeError, Poll, Refusals, Slot, ns_since};
use super::recent::Recent;
use crate::fault::CorruptTicks;
use crate::link::{Link, LinkError, Outlet};
use crate::stages::{OptimizerInput, OptimizerStage, Stage};

pub struct OptimizerPorts<L: Link> {
    pub states: L::Inlet<PlantStateMsg>,
    pub scenes: L::Inlet<SceneMsg>,
    pub warm_starts: L::Inlet<WarmStartMsg>,
    pub plans: L::Outlet<PlanMsg>,
    pub telemetry: L::Outlet<TelemetryMsg>,
}

pub struct OptimizerNode<L: Link> {
    stage: OptimizerStage,
    state: Slot<L, PlantStateMsg>,
    scene: Slot<L, SceneMsg>,
    warm: Slot<L, WarmStartMsg>,
    /// The last states and scenes by tick: a warm start pairs with those of its own tick.
    states: Recent<PlantStateMsg>,
    scenes: Recent<SceneMsg>,
    refusals: Refusals,
    corrupt: CorruptTicks,
    done: bool,
}

impl<L: Link> OptimizerNode<L> {
    pub fn new(stage: OptimizerStage) -> Self {
        Self {
            stage,
            state: Slot::new(),
            scene: Slot::new(),
            warm: Slot::new(),
            states: Recent::new(),
            scenes: Recent::new(),
            refusals: Refusals::default(),
            corrupt: CorruptTicks::default(),
            done: false,
        }
    }

    /// Send one corrupt plan before the real one of each of `ticks` (fault injection).
    pub fn with_corruption_at(mut self, ticks: CorruptTicks) -> Self {
        self.corrupt = ticks;
        self
    }
}

impl<L: Link> Node<L> for OptimizerNode<L> {
    type Ports = OptimizerPorts<L>;
    const NAME: &'static str = StageId::Optimizer.name();

    fn open(&self, link: &L) -> Result<OptimizerPorts<L>, LinkError> {
        Ok(OptimizerPorts {
            states: link.inlet()?,
            scenes: link.inlet()?,
            warm_starts: link.inlet()?,
            plans: link.outlet()?,
            telemetry: link.outlet()?,
        })
    }

    fn poll(&mut self, ports: &OptimizerPorts<L>) -> Result<Poll, NodeError> {
        if self.done {
            return Ok(Poll::Done);
        }
        let (states, scenes) = (&mut self.states, &mut self.scenes);
        self.state
            .drain_each(&ports.states, "optimizer", &mut self.refusals, |m| states.push(m))?;
        self.scene
            .drain_each(&ports.scenes, "optimizer", &mut self.refusals, |m| scenes.push(m))?;
        self.warm
            .drain(&ports.warm_starts, "optimizer", &mut self.refusals)?;
        if self.state.get().is_some_and(|s| s.header.run_over()) {
            self.done = true;
            return Ok(Poll::Done);
        }
        let idle = Ok(Poll::Idle { wake_at: None });
        // the warm start's tick, with the state and the scene of that tick
        let Some(a) = self.warm.tick() else {
            return idle;
        };
        let (Some(state), Some(scene), Some(warm_start)) =
            (self.states.get(a), self.scenes.get(a), self.warm.get())
        else {
            return idle;
        };
        if self.corrupt.due(a) {
            ports.plans.publish(|plan| *plan = crate::fault::corrupted(a))?;
        }
        let compute = Instant::now();
        let mut measured = Measured::new();
        measured.refused = self.refusals.count();
        measured.hop(Topic::PlantState, self.state.hop_ns());
        measured.hop(Topic::Scene, self.scene.hop_ns());
        measured.hop(Topic::WarmStart, self.warm.hop_ns());
        let stage = &mut self.stage;
        ports.plans.publish(|plan| -> Result<(), NodeError> {
            stage.step(
                OptimizerInput {
                    state,
                    scene,
                    warm_start,
                },
                plan,
            )?;
            measured.compute_ns = ns_since(compute);
            plan.header.compute_time_ns = measured.compute_ns;
            Ok(())
        })??;
        measured.publish(&ports.telemetry, StageId::Optimizer, a)?;
        self.state.release();
        self.scene.release();
        self.warm.release();
        Ok(Poll::Busy)
    }
}
