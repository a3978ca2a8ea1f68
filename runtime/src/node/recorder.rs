//! The recorder: an ordinary reader of the pipeline's services (in ipc mode a thread of the runner
//! subscribed like any other process, in-process a node polled after the stages) that assembles each tick's
//! [`TickRecord`] from what the stages published: the plant's state at the start of the tick and after it,
//! the scene, the checker's warm start, the optimizer's plan; and each tick's [`TickTiming`] from the
//! stages' telemetry. No control message carries anything for it.
//!
//! It also keeps every state, scene, warm start and plan as it arrived ([`Messages`]): the stages' inputs
//! and outputs exactly, for recordings a replay can check bit for bit.
//!
//! Completeness: a tick's record is complete when the plant's state after it is in. The recorder drains the
//! state service first and the others after, so every message a stage published before that state is
//! already queued; in lockstep the tick's plan therefore always precedes its outcome, and a missing one
//! means a reader queue overflowed, which ends the run with an error rather than losing a tick.

use std::collections::VecDeque;
use std::sync::Arc;

use model::{CostWeights, Input, Obstacle, Road, State, Trajectory, VehicleParams};
use msg::{CommandSource, PlanMsg, PlantStateMsg, SceneMsg, StageId, TelemetryMsg, Topic, WarmStartMsg};

use super::protocol::{Node, NodeError, Poll, Refusals, accept};
use crate::link::{Inlet, Link, LinkError};
use crate::progress::Progress;
use crate::record::{RecordSink, StreamingPercentiles, TickRecord, TickTiming, plan_margins};
use crate::scenario::{Scenario, Termination};
use crate::stages::{RunEnd, S_REF, run_end};

/// `solver_status` of a tick whose plan never arrived (realtime).
pub const NO_PLAN: u32 = 255;

pub struct RecorderPorts<L: Link> {
    pub states: L::Inlet<PlantStateMsg>,
    pub scenes: L::Inlet<SceneMsg>,
    pub warm_starts: L::Inlet<WarmStartMsg>,
    pub plans: L::Inlet<PlanMsg>,
    pub telemetry: L::Inlet<TelemetryMsg>,
}

/// Everything recorded of a run.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub records: Vec<TickRecord>,
    pub timings: Vec<TickTiming>,
    /// The plan of every tick (the optimizer's X*; zero length where none arrived), for pictures.
    pub plans: Vec<Trajectory>,
    /// One-way latency of every message the stages used, µs, by [`Topic::index`].
    pub hops_us: [Vec<f64>; 6],
    /// The last state of the run.
    pub final_state: Option<PlantStateMsg>,
    pub end: Option<RunEnd>,
    /// The messages themselves, as the stages published them.
    pub messages: Messages,
    /// A streaming recorder's (a soak's) cycle times, µs, in bounded memory: it keeps no timing rows or
    /// hop latencies, which grew by about 140 B a tick (8 MB over a 10-minute soak). `None` otherwise.
    pub streamed_cycle_us: Option<StreamingPercentiles>,
}

/// Every message of the control services the recorder read, in the order it read them (by tick on each
/// service): the plant's states (the final one included), the scenes, the warm starts and the plans. They
/// are copies of the payloads, bit for bit, so a replay can feed the stages exactly what they were given.
#[derive(Debug, Clone, Default)]
pub struct Messages {
    pub states: Vec<PlantStateMsg>,
    pub scenes: Vec<SceneMsg>,
    pub warm_starts: Vec<WarmStartMsg>,
    pub plans: Vec<PlanMsg>,
}

impl Messages {
    /// Ticks the vectors have room for from the start (a run of the paper's scenarios lasts under 100 ticks,
    /// one of the Ts = 0.01 s profile under 1000).
    pub const INITIAL_TICKS: usize = 1024;
}

impl Messages {
    /// Room for `ticks` ticks, at most [`Messages::INITIAL_TICKS`] (about 11 kB a tick; a run that lasts
    /// longer grows the vectors).
    fn with_capacity(ticks: usize) -> Self {
        let ticks = ticks.min(Self::INITIAL_TICKS);
        Self {
            states: Vec::with_capacity(ticks + 1),
            scenes: Vec::with_capacity(ticks + 1),
            warm_starts: Vec::with_capacity(ticks),
            plans: Vec::with_capacity(ticks),
        }
    }
}

/// The parts of a tick the recorder keeps until the tick's outcome is in.
struct Pending<T> {
    items: VecDeque<T>,
}

impl<T> Pending<T> {
    fn new(capacity: usize) -> Self {
        Self {
            items: VecDeque::with_capacity(capacity),
        }
    }

    fn push(&mut self, item: T) {
        self.items.push_back(item);
    }

    /// Drop everything of ticks before `tick` and take the entry of `tick`, if any.
    fn take(&mut self, tick: u64, tick_of: impl Fn(&T) -> u64) -> Option<T> {
        while self.items.front().is_some_and(|i| tick_of(i) < tick) {
            self.items.pop_front();
        }
        if self.items.front().is_some_and(|i| tick_of(i) == tick) {
            self.items.pop_front()
        } else {
            None
        }
    }
}

/// What one poll read, before it is sorted into the recorder's queues (kept between polls for its
/// capacity).
#[derive(Default)]
struct Drained {
    states: Vec<PlantStateMsg>,
    scenes: Vec<(u64, f64)>,
    warms: Vec<WarmSummary>,
    plans: Vec<PlanMsg>,
    telemetry: Vec<TelemetryMsg>,
}

impl Drained {
    /// Room for `queue` messages of each service (the recorder's reader queues are this deep).
    fn with_capacity(queue: usize) -> Self {
        Self {
            states: Vec::with_capacity(queue),
            scenes: Vec::with_capacity(queue),
            warms: Vec::with_capacity(queue),
            plans: Vec::with_capacity(queue),
            telemetry: Vec::with_capacity(queue),
        }
    }
}

/// The fields of a warm start a record keeps (the candidate itself is not needed).
#[derive(Debug, Clone, Copy)]
struct WarmSummary {
    tick: u64,
    index: u32,
    origin: u32,
    feasible: bool,
    cost: f64,
    counts: model::CheckCounts,
}

pub struct Recorder<L: Link> {
    weights: CostWeights,
    vehicle: VehicleParams,
    road: Road,
    obstacles: Vec<Obstacle>,
    termination: Termination,
    /// The state at the start of the tick whose outcome is awaited.
    current: Option<PlantStateMsg>,
    /// States drained but not yet processed.
    states: VecDeque<PlantStateMsg>,
    scenes: Pending<(u64, f64)>,
    warms: Pending<WarmSummary>,
    plans: Pending<PlanMsg>,
    drained: Drained,
    recording: Recording,
    /// Where each complete record also goes.
    sink: Option<Box<dyn RecordSink>>,
    /// What the supervisor watches.
    progress: Option<Arc<Progress>>,
    refusals: Refusals,
    newest: [Option<u64>; 5],
    done: bool,
    /// Records completed (also those not kept).
    completed: usize,
    /// A soak: the episodes' draws (their obstacles), the episode under way and the tick it began at.
    episodes: Option<(crate::episodes::Episodes, u64, u64)>,
    _link: core::marker::PhantomData<fn() -> L>,
}

impl<L: Link> Recorder<L> {
    pub fn new(scenario: &Scenario) -> Self {
        let ticks = scenario.max_ticks();
        let queue = msg::Topic::Plan.qos().subscriber_max_buffer;
        Self {
            weights: scenario.cost,
            vehicle: scenario.vehicle,
            road: Road::new(&scenario.road),
            obstacles: scenario.obstacles(),
            termination: scenario.termination,
            current: None,
            states: VecDeque::with_capacity(queue),
            scenes: Pending::new(queue),
            warms: Pending::new(queue),
            plans: Pending::new(queue),
            drained: Drained::with_capacity(msg::RECORDER_BUFFER),
            recording: Recording {
                records: Vec::with_capacity(ticks),
                timings: Vec::with_capacity(ticks),
                plans: Vec::with_capacity(ticks),
                // a hop per message a stage used: at most one a tick per control topic, and one per batch
                hops_us: std::array::from_fn(|i| {
                    let per_tick = if i == Topic::Candidates.index() {
                        msg::MAX_BATCHES_PER_TICK
                    } else {
                        3
                    };
                    Vec::with_capacity(ticks * per_tick)
                }),
                final_state: None,
                end: None,
                messages: Messages::with_capacity(ticks),
                streamed_cycle_us: None,
            },
            sink: None,
            progress: None,
            refusals: Refusals::default(),
            newest: [None; 5],
            done: false,
            completed: 0,
            episodes: None,
            _link: core::marker::PhantomData,
        }
    }

    /// Hand the records to the sink only and keep no records, plans, messages, timing rows or hop
    /// latencies: only the cycle times' percentiles ([`Recording::streamed_cycle_us`]), so that memory stays
    /// flat however long the run.
    pub fn streaming(mut self) -> Self {
        let kept = &mut self.recording;
        kept.records = Vec::new();
        kept.timings = Vec::new();
        kept.plans = Vec::new();
        kept.hops_us = Default::default();
        kept.messages = Messages::default();
        kept.streamed_cycle_us = Some(StreamingPercentiles::new());
        self
    }

    /// Whether it keeps nothing but the cycle percentiles ([`Recorder::streaming`]).
    fn is_streaming(&self) -> bool {
        self.recording.streamed_cycle_us.is_some()
    }

    /// Follow the episodes of a soak: each tick's plan margins against its own episode's obstacles.
    pub fn with_episodes(mut self, episodes: crate::episodes::Episodes) -> Self {
        self.obstacles = episodes.obstacles(0);
        self.episodes = Some((episodes, 0, 0));
        self
    }

    /// Move on to the next episode when `state` begins it.
    fn follow_episode(&mut self, state: &PlantStateMsg) {
        if let Some((episodes, episode, start_tick)) = &mut self.episodes {
            let start = crate::episodes::episode_start(state, episodes.ts());
            if start > *start_tick {
                *episode += 1;
                *start_tick = start;
                self.obstacles = episodes.obstacles(*episode);
            }
        }
    }

    /// Also hand every complete record to `sink` (in tick order).
    pub fn with_sink(mut self, sink: Box<dyn RecordSink>) -> Self {
        self.sink = Some(sink);
        self
    }

    /// Report what it sees to `progress` (the supervisor's view of the run).
    pub fn with_progress(mut self, progress: Arc<Progress>) -> Self {
        self.progress = Some(progress);
        self
    }

    /// Messages the recorder refused (invalid content).
    pub fn refused(&self) -> u32 {
        self.refusals.count()
    }

    /// After the run (the stages are done): the telemetry still queued, and one timing row per record.
    pub fn finish(&mut self, ports: &RecorderPorts<L>) -> Result<(), NodeError> {
        while let Some(r) = ports.telemetry.try_receive()? {
            self.telemetry(&r.message);
        }
        if let Some(sink) = &mut self.sink {
            sink.finish().map_err(|e| NodeError::Sink(e.to_string()))?;
        }
        if self.is_streaming() {
            return Ok(());
        }
        let records = self.completed;
        let timings = &mut self.recording.timings;
        timings.truncate(records);
        while timings.len() < records {
            timings.push(TickTiming::unmeasured(timings.len() as u64));
        }
        Ok(())
    }

    /// What was recorded so far (all of it once [`Poll::Done`] and [`Recorder::finish`]).
    pub fn recording(&self) -> &Recording {
        &self.recording
    }

    pub fn into_recording(self) -> Recording {
        self.recording
    }

    fn telemetry(&mut self, t: &TelemetryMsg) {
        if let (Some(progress), Some(stage)) = (&self.progress, StageId::from_code(t.stage)) {
            progress.stage(stage, t.header.tick, t.refused, t.header.publish_time_ns);
        }
        if let Some(cycles) = &mut self.recording.streamed_cycle_us {
            if StageId::from_code(t.stage) == Some(StageId::Plant) {
                cycles.add(t.cycle_ns as f64 * 1e-3);
            }
            return;
        }
        let tick = t.header.tick as usize;
        let timings = &mut self.recording.timings;
        while timings.len() <= tick {
            timings.push(TickTiming::unmeasured(timings.len() as u64));
        }
        let us = t.header.compute_time_ns as f64 * 1e-3;
        let row = &mut timings[tick];
        match StageId::from_code(t.stage) {
            Some(StageId::Plant) => row.cycle_us = t.cycle_ns as f64 * 1e-3,
            Some(StageId::Publisher) => row.publisher_us = us,
            Some(StageId::Sampler) => row.sampler_us = us,
            Some(StageId::Checker) => row.checker_us = us,
            Some(StageId::Optimizer) => row.optimizer_us = us,
            None => return,
        }
        for topic in Topic::CONTROL {
            let hop = t.hops_ns[topic.index()];
            if hop > 0 {
                self.recording.hops_us[topic.index()].push(hop as f64 * 1e-3);
            }
        }
        let batches = (t.batches as usize).min(t.batch_hops_ns.len());
        for &hop in &t.batch_hops_ns[..batches] {
            self.recording.hops_us[Topic::Candidates.index()].push(hop as f64 * 1e-3);
        }
    }

    /// The record of the tick that starts with `state` and ends with `outcome`.
    fn complete(&mut self, state: &PlantStateMsg, outcome: &PlantStateMsg) -> Result<(), NodeError> {
        let tick = state.header.tick;
        let source = outcome.command_source().unwrap_or(CommandSource::Held);
        let plan = self.plans.take(tick, |p| p.header.tick);
        let warm = self.warms.take(tick, |w| w.tick);
        let scene_mu = self.scenes.take(tick, |s| s.0).map(|s| s.1);
        if source == CommandSource::Plan && (plan.is_none() || warm.is_none()) {
            return Err(NodeError::Recording(format!(
                "the plan or warm start of tick {tick} is missing although the plant applied that plan: a \
                 reader queue overflowed (the recorder fell more than {} ticks behind)",
                Topic::Plan.qos().subscriber_max_buffer
            )));
        }
        let x = state.state;
        let u = Input::from(outcome.last_command);
        let slack = match (&plan, source) {
            (Some(p), CommandSource::Plan) => p.slack,
            _ => [0.0; 3],
        };
        let slack_cost = self.weights.slack_penalty(&slack);
        let stage_cost = self.weights.stage(&State::from(x), &u, S_REF) + slack_cost;
        let plan_margins = plan.as_ref().map_or((f64::NAN, f64::NAN), |p| {
            plan_margins(&self.vehicle, &self.road, &self.obstacles, &p.trajectory)
        });
        let counts = warm.map(|w| w.counts).unwrap_or_default();
        let nan = f64::NAN;
        let record = TickRecord {
            tick,
            time: state.time,
            s: x[0],
            d: x[1],
            dpsi: x[2],
            psidot: x[3],
            vx: x[4],
            vy: x[5],
            mu_t: plan.as_ref().map(|p| p.mu).or(scene_mu).unwrap_or(nan),
            mu_act: state.mu_act,
            fyf_cmd: outcome.last_command[0],
            fx_cmd: outcome.last_command[1],
            fyf_act: outcome.actual_forces[0],
            fyr_act: outcome.actual_forces[1],
            fxf_act: outcome.actual_forces[2],
            fxr_act: outcome.actual_forces[3],
            steer: outcome.steer,
            sideslip: x[5].atan2(x[4].max(1.0)),
            candidates: counts.total,
            feasible: counts.feasible,
            pruned_friction: counts.friction,
            pruned_actuator: counts.actuator,
            pruned_off_road: counts.off_road,
            pruned_collision: counts.collision,
            pruned_reverse: counts.negative_speed,
            warm_start_index: warm.map_or(0, |w| w.index),
            warm_start_previous_plan: warm.is_some_and(|w| w.origin == 1),
            warm_start_feasible: warm.is_some_and(|w| w.feasible),
            warm_start_cost: warm.map_or(nan, |w| w.cost),
            command_source: source as u32,
            degraded: source.degraded(),
            solver_status: plan.as_ref().map_or(NO_PLAN, |p| p.status),
            qp_solver: plan.as_ref().map_or(NO_PLAN, |p| p.qp_solver),
            solver_iterations: plan.as_ref().map_or(0, |p| p.iterations),
            fallback: plan.as_ref().is_some_and(|p| p.fallback == 1),
            plan_cost: plan.as_ref().map_or(nan, |p| p.cost),
            slack_s: slack[0],
            slack_d: slack[1],
            slack_vx: slack[2],
            stage_cost,
            slack_cost,
            road_margin: outcome.min_road_margin,
            obstacle_clearance: outcome.min_obstacle_clearance,
            plan_road_margin: plan_margins.0,
            plan_obstacle_clearance: plan_margins.1,
            collision: outcome.accident & 1 != 0,
            off_road: outcome.accident & 2 != 0,
        };
        if let Some(sink) = &mut self.sink {
            sink.record(&record).map_err(|e| NodeError::Sink(e.to_string()))?;
        }
        self.completed += 1;
        if !self.is_streaming() {
            self.recording.records.push(record);
            self.recording
                .plans
                .push(plan.map_or(Trajectory::zeroed(), |p| p.trajectory));
        }
        Ok(())
    }
}

/// A message the recorder checks before it keeps it (any payload).
trait ValidMessage {
    fn accept(&self, newest: Option<u64>, refusals: &mut Refusals) -> bool;
    fn tick(&self) -> u64;
}

impl<T: msg::Payload> ValidMessage for T {
    fn accept(&self, newest: Option<u64>, refusals: &mut Refusals) -> bool {
        accept(self, newest, "recorder", refusals)
    }

    fn tick(&self) -> u64 {
        self.header().tick
    }
}

impl<L: Link> Node<L> for Recorder<L> {
    type Ports = RecorderPorts<L>;
    const NAME: &'static str = "recorder";

    /// The plan's reader is opened last: a recorder beside a live pipeline is one of the observers the
    /// optimizer waits for (`--observers`), so once the plan has that reader, every other reader of the
    /// recorder is in place before the first tick.
    fn open(&self, link: &L) -> Result<RecorderPorts<L>, LinkError> {
        let states = link.deep_inlet()?;
        let scenes = link.deep_inlet()?;
        let warm_starts = link.deep_inlet()?;
        let telemetry = link.deep_inlet()?;
        let plans = link.deep_inlet()?;
        Ok(RecorderPorts {
            states,
            scenes,
            warm_starts,
            plans,
            telemetry,
        })
    }

    fn poll(&mut self, ports: &RecorderPorts<L>) -> Result<Poll, NodeError> {
        if self.done {
            return Ok(Poll::Done);
        }
        // The states first: whatever a stage published before a state is queued by the time it is read.
        let mut busy = false;
        let (refusals, newest) = (&mut self.refusals, &mut self.newest);
        let mut valid = |topic: usize, message: &dyn ValidMessage| -> bool {
            let ok = message.accept(newest[topic], refusals);
            if ok {
                newest[topic] = Some(newest[topic].map_or(message.tick(), |n| n.max(message.tick())));
            }
            ok
        };
        // every valid message read is also kept whole, for the lossless recording (`saarti replay`)
        let kept = &mut self.recording.messages;
        // this poll's messages, in buffers kept from poll to poll (the tick path allocates nothing)
        let mut drained = core::mem::take(&mut self.drained);
        let Drained {
            states,
            scenes,
            warms,
            plans,
            telemetry,
        } = &mut drained;
        while let Some(r) = ports.states.try_receive()? {
            if valid(0, &*r.message) {
                states.push(*r.message);
                kept.states.push(*r.message);
            }
        }
        while let Some(r) = ports.scenes.try_receive()? {
            if valid(1, &*r.message) {
                scenes.push((r.message.header.tick, r.message.scene.mu));
                kept.scenes.push(*r.message);
            }
        }
        while let Some(r) = ports.warm_starts.try_receive()? {
            if !valid(2, &*r.message) {
                continue;
            }
            let w = &*r.message;
            kept.warm_starts.push(*w);
            warms.push(WarmSummary {
                tick: w.header.tick,
                index: w.candidate.index,
                origin: w.candidate.origin,
                feasible: w.feasible == 1,
                cost: w.cost,
                counts: w.counts,
            });
        }
        while let Some(r) = ports.plans.try_receive()? {
            if valid(3, &*r.message) {
                plans.push(*r.message);
                kept.plans.push(*r.message);
            }
        }
        while let Some(r) = ports.telemetry.try_receive()? {
            if valid(4, &*r.message) {
                telemetry.push(*r.message);
            }
        }
        for state in states.drain(..) {
            if let Some(progress) = &self.progress {
                progress.state(
                    state.header.tick,
                    state.header.publish_time_ns,
                    state.header.run_over(),
                );
            }
            self.states.push_back(state);
            busy = true;
        }
        scenes.drain(..).for_each(|s| self.scenes.push(s));
        warms.drain(..).for_each(|w| self.warms.push(w));
        plans.drain(..).for_each(|p| self.plans.push(p));
        for t in telemetry.drain(..) {
            self.telemetry(&t);
        }
        self.drained = drained;
        while let Some(state) = self.states.pop_front() {
            match self.current.take() {
                None => {}
                Some(previous) if state.header.tick == previous.header.tick + 1 => {
                    self.complete(&previous, &state)?;
                }
                Some(previous) => {
                    return Err(NodeError::Recording(format!(
                        "the state of tick {} followed that of tick {}: a reader queue overflowed",
                        state.header.tick, previous.header.tick
                    )));
                }
            }
            if state.header.run_over() {
                self.recording.end = run_end(&state, &self.termination);
                self.recording.final_state = Some(state);
                self.done = true;
                return Ok(Poll::Done);
            }
            self.follow_episode(&state);
            self.current = Some(state);
        }
        if self.is_streaming() {
            let kept = &mut self.recording.messages;
            kept.states.clear();
            kept.scenes.clear();
            kept.warm_starts.clear();
            kept.plans.clear();
        }
        Ok(if busy {
            Poll::Busy
        } else {
            Poll::Idle { wake_at: None }
        })
    }
}
