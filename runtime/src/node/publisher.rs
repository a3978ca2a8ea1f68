//! The publisher's node: the scene of each new state.

use std::time::Instant;

use msg::{FLAG_RUN_OVER, MsgHeader, PlantStateMsg, SceneMsg, StageId, TelemetryMsg, Topic};

use super::protocol::{Measured, Node, NodeError, Poll, Refusals, Slot, ns_since};
use crate::fault::CorruptTicks;
use crate::link::{Link, LinkError, Outlet};
use crate::stages::{PublisherStage, Stage};

pub struct PublisherPorts<L: Link> {
    pub states: L::Inlet<PlantStateMsg>,
    pub scenes: L::Outlet<SceneMsg>,
    pub telemetry: L::Outlet<TelemetryMsg>,
}

pub struct PublisherNode<L: Link> {
    stage: PublisherStage,
    state: Slot<L, PlantStateMsg>,
    last_tick: Option<u64>,
    /// The newest state whose position the friction estimate has seen.
    observed_tick: Option<u64>,
    refusals: Refusals,
    corrupt: CorruptTicks,
    done: bool,
}

impl<L: Link> PublisherNode<L> {
    pub fn new(stage: PublisherStage) -> Self {
        Self {
            stage,
            state: Slot::new(),
            last_tick: None,
            observed_tick: None,
            refusals: Refusals::default(),
            corrupt: CorruptTicks::default(),
            done: false,
        }
    }

    /// Send one corrupt scene before the real one of each of `ticks` (fault injection).
    pub fn with_corruption_at(mut self, ticks: CorruptTicks) -> Self {
        self.corrupt = ticks;
        self
    }
}

impl<L: Link> Node<L> for PublisherNode<L> {
    type Ports = PublisherPorts<L>;
    const NAME: &'static str = StageId::Publisher.name();

    fn open(&self, link: &L) -> Result<PublisherPorts<L>, LinkError> {
        Ok(PublisherPorts {
            // deep: a restarted publisher takes the states its friction delay needs from the history
            states: link.deep_inlet()?,
            scenes: link.outlet()?,
            telemetry: link.outlet()?,
        })
    }

    fn poll(&mut self, ports: &PublisherPorts<L>) -> Result<Poll, NodeError> {
        if self.done {
            return Ok(Poll::Done);
        }
        // Every state's position goes into the friction estimate's delay line, also those a realtime publisher
        // skips and the history a restarted one is handed on connecting; only the newest gets a scene.
        let stage = &mut self.stage;
        let observed = &mut self.observed_tick;
        self.state
            .drain_each(&ports.states, "publisher", &mut self.refusals, |state| {
                if observed.is_none_or(|t| state.header.tick > t) {
                    stage.observe(state);
                    *observed = Some(state.header.tick);
                }
            })?;
        let Some(state) = self.state.get() else {
            return Ok(Poll::Idle { wake_at: None });
        };
        let tick = state.header.tick;
        if self.last_tick.is_some_and(|t| tick <= t) {
            return Ok(Poll::Idle { wake_at: None });
        }
        self.last_tick = Some(tick);
        if state.header.run_over() {
            ports.scenes.publish(|scene| {
                scene.header = MsgHeader::new(tick);
                scene.header.flags = FLAG_RUN_OVER;
            })?;
            self.done = true;
            return Ok(Poll::Done);
        }
        if self.corrupt.due(tick) {
            ports
                .scenes
                .publish(|scene| *scene = crate::fault::corrupted(tick))?;
        }
        let compute = Instant::now();
        let mut measured = Measured::new();
        measured.hop(Topic::PlantState, self.state.hop_ns());
        measured.refused = self.refusals.count();
        let stage = &mut self.stage;
        ports.scenes.publish(|scene| -> Result<(), NodeError> {
            stage.step(state, scene)?;
            measured.compute_ns = ns_since(compute);
            scene.header.compute_time_ns = measured.compute_ns;
            Ok(())
        })??;
        measured.publish(&ports.telemetry, StageId::Publisher, tick)?;
        self.state.release();
        Ok(Poll::Busy)
    }
}
