//! The plant's node: publish the state of the tick, wait for its plan (lockstep: until it comes; realtime:
//! until the tick's deadline, then the newest plan's next input), apply it for one tick.

use std::time::{Duration, Instant};

use msg::{PlanMsg, PlantStateMsg, StageId, TelemetryMsg, Topic};
use transport::monotonic_ns;

use super::protocol::{Measured, Node, NodeError, Poll, Refusals, accept, ns_since};
use crate::fault::CorruptTicks;
use crate::link::{Inlet, Link, LinkError, Outlet};
use crate::options::Clock;
use crate::stages::{Command, DegradedPolicy, PlantStage, RunEnd, Stage};

/// How long the lockstep plant waits for the plan of one tick before it gives up with an error.
pub const LOCKSTEP_STALL: Duration = Duration::from_secs(30);

pub struct PlantPorts<L: Link> {
    pub states: L::Outlet<PlantStateMsg>,
    pub plans: L::Inlet<PlanMsg>,
    pub telemetry: L::Outlet<TelemetryMsg>,
}

pub struct PlantNode {
    stage: PlantStage,
    /// What to apply when the tick's plan is not in by its deadline.
    degraded: DegradedPolicy,
    clock: Clock,
    /// Tick length, s.
    ts: f64,
    /// The state of the current tick (published or to publish).
    state: PlantStateMsg,
    /// When the current state was published: monotonic ns, and the instant for the stall timeout.
    published: Option<(u64, Instant)>,
    /// The newest plan received so far, even one that came too late for its own tick.
    newest: Option<PlanMsg>,
    /// Realtime: the wall-clock start of tick 0.
    started: Option<Instant>,
    deadline_misses: u64,
    refusals: Refusals,
    corrupt: CorruptTicks,
    done: bool,
}

impl PlantNode {
    pub fn new(stage: PlantStage, degraded: DegradedPolicy, clock: Clock, ts: f64) -> Self {
        let state = stage.initial_state();
        Self {
            stage,
            degraded,
            clock,
            ts,
            state,
            published: None,
            newest: None,
            started: None,
            deadline_misses: 0,
            refusals: Refusals::default(),
            corrupt: CorruptTicks::default(),
            done: false,
        }
    }

    /// Send one corrupt state before the real one of each of `ticks` (fault injection).
    pub fn with_corruption_at(mut self, ticks: CorruptTicks) -> Self {
        self.corrupt = ticks;
        self
    }

    /// Ticks whose plan had not arrived by their deadline (realtime).
    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// How the run ended, once it has.
    pub fn end(&self) -> Option<RunEnd> {
        self.stage.end()
    }

    /// The state of the current tick (after the end: the final state).
    pub fn state(&self) -> &PlantStateMsg {
        &self.state
    }

    fn tick_start(&self, tick: u64) -> Option<Instant> {
        self.started
            .map(|s| s + Duration::from_secs_f64(self.ts * tick as f64))
    }

    fn apply<L: Link>(
        &mut self,
        ports: &PlantPorts<L>,
        command: Command,
        plan_hop_ns: u64,
        cycle_ns: u64,
    ) -> Result<(), NodeError> {
        let tick = self.state.header.tick;
        let compute = Instant::now();
        let mut next = self.state;
        self.stage.step(command, &mut next)?;
        let mut measured = Measured::new();
        measured.compute_ns = ns_since(compute);
        measured.cycle_ns = cycle_ns;
        measured.hop(Topic::Plan, plan_hop_ns);
        measured.refused = self.refusals.count();
        measured.publish(&ports.telemetry, StageId::Plant, tick)?;
        self.state = next;
        self.published = None;
        Ok(())
    }
}

impl<L: Link> Node<L> for PlantNode {
    type Ports = PlantPorts<L>;
    const NAME: &'static str = StageId::Plant.name();

    fn open(&self, link: &L) -> Result<PlantPorts<L>, LinkError> {
        Ok(PlantPorts {
            states: link.outlet()?,
            plans: link.inlet()?,
            telemetry: link.outlet()?,
        })
    }

    fn poll(&mut self, ports: &PlantPorts<L>) -> Result<Poll, NodeError> {
        if self.done {
            return Ok(Poll::Done);
        }
        if self.published.is_none() {
            return self.publish(ports);
        }
        match self.apply_plan(ports)? {
            // Lockstep: the next state goes out at once; realtime: at the next tick's start.
            Poll::Busy => match self.publish(ports)? {
                Poll::Idle { .. } => Ok(Poll::Busy),
                done_or_busy => Ok(done_or_busy),
            },
            waiting => Ok(waiting),
        }
    }
}

impl PlantNode {
    /// Publish the current state (realtime: not before its tick's start).
    fn publish<L: Link>(&mut self, ports: &PlantPorts<L>) -> Result<Poll, NodeError> {
        let tick = self.state.header.tick;
        if self.clock == Clock::Realtime {
            let start = *self.started.get_or_insert_with(Instant::now);
            let tick_start = start + Duration::from_secs_f64(self.ts * tick as f64);
            if Instant::now() < tick_start {
                return Ok(Poll::Idle {
                    wake_at: Some(tick_start),
                });
            }
        }
        if self.corrupt.due(tick) {
            ports.states.publish(|out| *out = crate::fault::corrupted(tick))?;
        }
        let now_ns = monotonic_ns();
        ports.states.publish(|out| *out = self.state)?;
        self.published = Some((now_ns, Instant::now()));
        if self.state.header.run_over() {
            self.done = true;
            return Ok(Poll::Done);
        }
        Ok(Poll::Busy)
    }

    /// Apply the current tick's plan if it is in (realtime: the late command once its deadline has passed).
    fn apply_plan<L: Link>(&mut self, ports: &PlantPorts<L>) -> Result<Poll, NodeError> {
        let Some((published_ns, published_at)) = self.published else {
            return Ok(Poll::Idle { wake_at: None });
        };
        let tick = self.state.header.tick;
        let mut plan_hop_ns = 0;
        while let Some(received) = ports.plans.try_receive()? {
            let newest_tick = self.newest.as_ref().map(|p| p.header.tick);
            if !accept(&*received.message, newest_tick, "plant", &mut self.refusals) {
                continue;
            }
            if received.message.header.tick > tick {
                // a plan for a tick the plant has not reached cannot exist
                self.refusals.note(
                    "plant",
                    &format!("a plan of tick {} at tick {tick}", received.message.header.tick),
                );
                continue;
            }
            if newest_tick.is_none_or(|t| received.message.header.tick > t) {
                self.newest = Some(*received.message);
                plan_hop_ns = received.hop_ns;
            }
        }
        if let Some(plan) = self.newest.filter(|p| p.header.tick == tick) {
            // the tick ends when its plan was published
            let cycle_ns = plan.header.publish_time_ns.saturating_sub(published_ns);
            self.apply(ports, Command::of_plan(&plan), plan_hop_ns, cycle_ns)?;
            return Ok(Poll::Busy);
        }
        match self.clock {
            Clock::Realtime => {
                let deadline = self
                    .tick_start(tick + 1)
                    .unwrap_or_else(|| published_at + Duration::from_secs_f64(self.ts));
                if Instant::now() >= deadline {
                    self.deadline_misses += 1;
                    let command = self.degraded.command(self.newest.as_ref(), &self.state);
                    let cycle_ns = monotonic_ns().saturating_sub(published_ns);
                    self.apply(ports, command, 0, cycle_ns)?;
                    return Ok(Poll::Busy);
                }
                Ok(Poll::Idle {
                    wake_at: Some(deadline),
                })
            }
            Clock::Lockstep => {
                if published_at.elapsed() > LOCKSTEP_STALL {
                    return Err(NodeError::NoPlan {
                        tick,
                        seconds: LOCKSTEP_STALL.as_secs(),
                        newest: self
                            .newest
                            .as_ref()
                            .map_or("none".into(), |p| format!("tick {}", p.header.tick)),
                    });
                }
                Ok(Poll::Idle {
                    wake_at: Some(published_at + LOCKSTEP_STALL),
                })
            }
        }
    }
}
