//! The thin process wrappers of `--mode ipc`: each binary (`plant`, `publisher`, `sampler`, `checker`,
//! `optimizer`) opens its iceoryx2 ports, waits for its inputs of a tick, calls the same stage code as
//! `--mode inproc` on the messages in shared memory, publishes, and at the end writes a report (compute
//! times and hop latencies; the plant also the per-tick records) for the runner.
//!
//! Start-up: a stage first waits until every service it writes has all its readers and every service it
//! reads has its writer, then prints `ready` on stdout. The plant in addition waits for a `go` line on
//! stdin, which the runner sends once all five are ready, so no message is sent before all are connected.
//!
//! Pairing of messages by tick: each input keeps the newest message received; a tick is processed when all
//! inputs carry the same tick. In lockstep the inputs of a tick always line up; in realtime an input that
//! falls behind is overtaken by newer ones, so a stage always works on the newest complete set.

use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use clap::Args;
use serde::{Deserialize, Serialize};

use model::ipc::{
    BatchConfig, Inbox, IpcError, Message, Namespace, Outbox, Received, ReceivedBatch, Stage, Topic,
    WaitMode, Wake, monotonic_ns, shutdown_requested,
};
use model::msg::{CandidateBatchHeader, MsgHeader, PlanMsg, PlantStateMsg, SceneMsg, WarmStartMsg};

use crate::record::{TickRecord, TickTiming, tick_record};
use crate::run::Clock;
use crate::scenario::Scenario;
use crate::stages::{
    BatchPlan, CheckerStage, OptimizerStage, PlantStage, PublisherStage, RunEnd, SamplerStage,
};
use crate::strategy::Strategy;

/// `header.flags` of the last scene of a run: the checker and everyone downstream stop.
pub const FLAG_RUN_OVER: u32 = 1;

/// How long the lockstep plant waits for the plan of one tick before it gives up with an error.
pub const LOCKSTEP_STALL: Duration = Duration::from_secs(30);

/// How long a stage waits for its connections at start-up.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);

/// Flags every stage process takes (the runner passes them).
#[derive(Args, Debug, Clone)]
pub struct ProcessArgs {
    /// The resolved scenario, as TOML (the runner writes it).
    #[arg(long)]
    pub scenario: PathBuf,
    #[arg(long, default_value = "saa-rti")]
    pub strategy: String,
    #[arg(long, default_value = "saarti")]
    pub namespace: String,
    #[arg(long, default_value = "lockstep")]
    pub clock: String,
    #[arg(long)]
    pub spin: bool,
    /// Extra readers of `optimizer/plan` (observers such as the Python example) to wait for before starting.
    #[arg(long, default_value_t = 0)]
    pub observers: usize,
    /// Where to write the stage's report (JSON) at the end.
    #[arg(long)]
    pub report: PathBuf,
}

/// What a stage process knows after parsing its flags.
pub struct ProcessSettings {
    pub scenario: Scenario,
    pub strategy: Strategy,
    pub namespace: Namespace,
    pub clock: Clock,
    pub wait_mode: WaitMode,
    pub observers: usize,
    pub report: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("{0}")]
    Stage(String),
}

impl ProcessArgs {
    pub fn settings(&self) -> Result<ProcessSettings, ProcessError> {
        let text = std::fs::read_to_string(&self.scenario)
            .map_err(|e| ProcessError::Usage(format!("cannot read {}: {e}", self.scenario.display())))?;
        let scenario = Scenario::from_toml(&text).map_err(|e| ProcessError::Usage(e.to_string()))?;
        let strategy = Strategy::from_name(&self.strategy)
            .ok_or_else(|| ProcessError::Usage(format!("unknown strategy `{}`", self.strategy)))?;
        let clock = match self.clock.as_str() {
            "lockstep" => Clock::Lockstep,
            "realtime" => Clock::Realtime,
            other => return Err(ProcessError::Usage(format!("unknown clock `{other}`"))),
        };
        Ok(ProcessSettings {
            scenario,
            strategy,
            namespace: Namespace::new(&self.namespace)?,
            clock,
            wait_mode: if self.spin {
                WaitMode::Spin
            } else {
                WaitMode::Event
            },
            observers: self.observers,
            report: self.report.clone(),
        })
    }
}

/// What a stage process reports at the end.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct StageReport {
    pub stage: String,
    /// Compute time per tick, µs.
    pub compute_us: Vec<f64>,
    /// One-way latency of every message received, µs, by service path (`plant/state`, ...).
    pub hops_us: BTreeMap<String, Vec<f64>>,
    /// The plant's account of the run.
    pub plant: Option<PlantReport>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlantReport {
    pub records: Vec<TickRecord>,
    pub timings: Vec<TickTiming>,
    pub end: RunEnd,
    pub final_s: f64,
    pub final_time: f64,
    /// Ticks whose plan had not arrived within the tick (realtime clock).
    pub deadline_misses: u64,
}

impl StageReport {
    fn write(&self, path: &Path) -> Result<(), ProcessError> {
        let text = serde_json::to_string(self).map_err(|e| ProcessError::Stage(e.to_string()))?;
        std::fs::write(path, text)
            .map_err(|e| ProcessError::Stage(format!("cannot write {}: {e}", path.display())))
    }
}

/// What a stage measures while it runs, in buffers sized for the whole run in advance, so recording a tick's
/// compute time or a message's hop never allocates in the loop.
struct Recorder {
    stage: &'static str,
    compute_us: Vec<f64>,
    /// Hop latencies by [`Topic`], µs.
    hops_us: [Vec<f64>; Topic::ALL.len()],
}

impl Recorder {
    /// Room for `ticks` ticks (and a whole tick's batches per tick).
    fn new(stage: &'static str, ticks: usize) -> Self {
        let per_topic = ticks * model::ipc::MAX_BATCHES_PER_TICK;
        Self {
            stage,
            compute_us: Vec::with_capacity(ticks),
            hops_us: std::array::from_fn(|_| Vec::with_capacity(per_topic)),
        }
    }

    fn hop(&mut self, topic: Topic, hop_ns: u64) {
        self.hops_us[topic as usize].push(hop_ns as f64 * 1e-3);
    }

    fn compute(&mut self, us: f64) {
        self.compute_us.push(us);
    }

    fn finish(self, plant: Option<PlantReport>) -> StageReport {
        let hops_us = Topic::ALL
            .iter()
            .zip(self.hops_us)
            .filter(|(_, samples)| !samples.is_empty())
            .map(|(topic, samples)| (topic.path().to_string(), samples))
            .collect();
        StageReport {
            stage: self.stage.to_string(),
            compute_us: self.compute_us,
            hops_us,
            plant,
        }
    }
}

/// Ticks a run of the scenario can last (the recorders' capacity).
fn run_ticks(scenario: &Scenario) -> usize {
    (scenario.termination.max_time / scenario.discretization.ts).ceil() as usize + 2
}

fn us_since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e6
}

/// Wait until `ready()` holds, polling; an error names what did not connect.
fn wait_for_connections(
    stage: &str,
    mut ready: impl FnMut() -> Result<Option<String>, ProcessError>,
) -> Result<(), ProcessError> {
    let started = Instant::now();
    loop {
        match ready()? {
            None => break,
            Some(missing) => {
                if shutdown_requested() {
                    return Err(ProcessError::Stage(format!(
                        "{stage}: stopped while waiting for {missing}"
                    )));
                }
                if started.elapsed() > CONNECT_TIMEOUT {
                    return Err(ProcessError::Stage(format!(
                        "{stage}: {missing} did not connect within {} s",
                        CONNECT_TIMEOUT.as_secs()
                    )));
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
    }
    println!("ready");
    std::io::stdout()
        .flush()
        .map_err(|e| ProcessError::Stage(e.to_string()))?;
    Ok(())
}

fn need_readers<T: Message>(outbox: &Outbox<T>, n: usize) -> Result<Option<String>, ProcessError> {
    outbox.update_connections()?;
    Ok((outbox.subscriber_count() < n).then(|| format!("{} readers of {}", n, outbox.service())))
}

fn need_writer<T: Message>(inbox: &Inbox<T>) -> Option<String> {
    (inbox.publisher_count() < 1).then(|| format!("the writer of {}", inbox.service()))
}

/// The newest message of an input, held in place in shared memory.
struct Slot<T: Message> {
    held: Option<Received<T>>,
    topic: Topic,
}

impl<T: Message> Slot<T> {
    fn new(topic: Topic) -> Self {
        Self { held: None, topic }
    }

    /// Take everything queued, keeping the newest; record each hop.
    fn drain(&mut self, inbox: &Inbox<T>, report: &mut Recorder) -> Result<(), ProcessError> {
        while let Some(message) = inbox.try_receive()? {
            report.hop(self.topic, message.hop_ns());
            if self
                .held
                .as_ref()
                .is_none_or(|h| message.header().tick >= h.header().tick)
            {
                self.held = Some(message);
            }
        }
        Ok(())
    }

    fn tick(&self) -> Option<u64> {
        self.held.as_ref().map(|m| m.header().tick)
    }

    fn get(&self) -> Option<&T> {
        self.held.as_deref()
    }

    fn release(&mut self) {
        self.held = None;
    }
}

/// Wait on the attached inboxes; `false` when the process should stop.
fn wait(attached: &model::ipc::Attached, timeout: Duration) -> Result<bool, ProcessError> {
    Ok(!matches!(attached.wait(timeout)?, Wake::Shutdown))
}

fn quiet_iceoryx2() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}

/// The `plant` process.
pub fn plant_main(settings: ProcessSettings) -> Result<(), ProcessError> {
    quiet_iceoryx2();
    let scenario = &settings.scenario;
    let mut plant = PlantStage::new(scenario).map_err(|e| ProcessError::Stage(e.to_string()))?;
    let (stage, _) = Stage::open(&settings.namespace, "plant", settings.wait_mode)?;
    let states = stage.outbox::<PlantStateMsg>()?;
    let plans = stage.inbox::<PlanMsg>()?;
    let waiter = stage.waiter()?;
    let attached = waiter.attach(&[&plans])?;
    // plant/state is read by the publisher, the sampler and the optimizer
    wait_for_connections("plant", || {
        Ok(need_readers(&states, 3)?.or_else(|| need_writer(&plans)))
    })?;
    let mut go = String::new();
    std::io::stdin()
        .lock()
        .read_line(&mut go)
        .map_err(|e| ProcessError::Stage(format!("plant: reading the start signal: {e}")))?;
    if go.trim() != "go" {
        return Err(ProcessError::Stage("plant: the runner did not say go".into()));
    }

    let mut report = Recorder::new("plant", run_ticks(&settings.scenario));
    let ts = scenario.discretization.ts;
    let max_ticks = (scenario.termination.max_time / ts).ceil() as usize + 1;
    let mut records = Vec::with_capacity(max_ticks);
    let mut timings = Vec::with_capacity(max_ticks);
    let mut state = plant.initial_state();
    let mut previous_plan: Option<PlanMsg> = None;
    let mut deadline_misses = 0;
    let mut slot = Slot::<PlanMsg>::new(Topic::Plan);
    let started = Instant::now();
    let end = loop {
        let tick = state.header.tick;
        let published_ns = monotonic_ns();
        states.send_copy(&state)?;
        let tick_start = started + Duration::from_secs_f64(ts * tick as f64);
        let deadline = tick_start + Duration::from_secs_f64(ts);
        // Wait for the plan of this tick (lockstep: until it comes, or fail after LOCKSTEP_STALL; realtime:
        // until the tick is over).
        let waiting_since = Instant::now();
        let plan: PlanMsg = loop {
            slot.drain(&plans, &mut report)?;
            if let Some(received) = slot.get() {
                // the newest plan so far, even one that came too late for its own tick
                if previous_plan
                    .as_ref()
                    .is_none_or(|p| received.header.tick > p.header.tick)
                {
                    previous_plan = Some(*received);
                }
            }
            if slot.tick() == Some(tick) {
                break *slot.get().expect("slot holds the plan it reported");
            }
            let timeout = match settings.clock {
                Clock::Lockstep => Duration::from_millis(100),
                Clock::Realtime => deadline.saturating_duration_since(Instant::now()),
            };
            if settings.clock == Clock::Realtime && timeout.is_zero() {
                deadline_misses += 1;
                break late_plan(previous_plan.as_ref(), &state, scenario.estimator.mu_asm);
            }
            if settings.clock == Clock::Lockstep && waiting_since.elapsed() > LOCKSTEP_STALL {
                return Err(ProcessError::Stage(format!(
                    "plant: no plan for tick {tick} within {} s (newest plan: {})",
                    LOCKSTEP_STALL.as_secs(),
                    previous_plan
                        .as_ref()
                        .map_or("none".to_string(), |p| format!("tick {}", p.header.tick))
                )));
            }
            if !wait(&attached, timeout)? {
                return Err(ProcessError::Stage("plant: stopped by a signal".into()));
            }
        };
        let cycle_us = (monotonic_ns().saturating_sub(published_ns)) as f64 * 1e-3;
        slot.release();
        let compute = Instant::now();
        let margins = plant.plan_margins(&plan);
        let (cost, next, end) = plant.apply(&plan);
        records.push(tick_record(&state, &plan, &next, cost, margins));
        report.compute(us_since(compute));
        let [publisher_ns, sampler_ns, checker_ns] = plan.upstream_compute_ns;
        timings.push(TickTiming {
            tick,
            publisher_us: publisher_ns as f64 * 1e-3,
            sampler_us: sampler_ns as f64 * 1e-3,
            checker_us: checker_ns as f64 * 1e-3,
            optimizer_us: plan.header.compute_time_ns as f64 * 1e-3,
            cycle_us,
        });
        state = next;
        if settings.clock == Clock::Realtime {
            std::thread::sleep(deadline.saturating_duration_since(Instant::now()));
        }
        if let Some(end) = end {
            // the final state tells the stages to stop
            states.send_copy(&state)?;
            break end;
        }
    };
    let plant_report = Some(PlantReport {
        records,
        timings,
        end,
        final_s: state.state[0],
        final_time: state.time,
        deadline_misses,
    });
    report.finish(plant_report).write(&settings.report)
}

/// The input when the plan of a tick is late (realtime): the newest plan's input for this tick (its step
/// `tick - plan tick`, the last one past its horizon), at the friction it assumed; with no plan yet, the
/// command held so far, inverted at the assumed friction `mu_asm`.
fn late_plan(newest: Option<&PlanMsg>, state: &PlantStateMsg, mu_asm: f64) -> PlanMsg {
    match newest {
        Some(p) => {
            let mut late = *p;
            late.header = MsgHeader::new(state.header.tick);
            let steps = (p.trajectory.len as usize).clamp(1, model::MAX_HORIZON);
            let ahead = state.header.tick.saturating_sub(p.header.tick) as usize;
            late.input = p.trajectory.inputs[ahead.min(steps - 1)];
            late.slack = [0.0; 3];
            late.fallback = 1;
            late
        }
        None => {
            let mut held = crate::run::empty_plan();
            held.header = MsgHeader::new(state.header.tick);
            held.input = state.last_command;
            held.mu = mu_asm;
            held.fallback = 1;
            held
        }
    }
}

/// The `publisher` process.
pub fn publisher_main(settings: ProcessSettings) -> Result<(), ProcessError> {
    quiet_iceoryx2();
    let mut publisher = PublisherStage::new(&settings.scenario, settings.strategy);
    let (stage, _) = Stage::open(&settings.namespace, "publisher", settings.wait_mode)?;
    let states = stage.inbox::<PlantStateMsg>()?;
    let scenes = stage.outbox::<SceneMsg>()?;
    let waiter = stage.waiter()?;
    let attached = waiter.attach(&[&states])?;
    // scene is read by the sampler, the checker and the optimizer
    wait_for_connections("publisher", || {
        Ok(need_readers(&scenes, 3)?.or_else(|| need_writer(&states)))
    })?;
    let mut report = Recorder::new("publisher", run_ticks(&settings.scenario));
    let mut slot = Slot::<PlantStateMsg>::new(Topic::PlantState);
    let mut last_tick: Option<u64> = None;
    while wait(&attached, Duration::from_millis(100))? {
        slot.drain(&states, &mut report)?;
        let Some(state) = slot.get() else { continue };
        if last_tick.is_some_and(|t| state.header.tick <= t) {
            continue;
        }
        last_tick = Some(state.header.tick);
        let compute = Instant::now();
        let mut loan = scenes.loan()?;
        if state.run_over != 0 {
            loan.header = MsgHeader::new(state.header.tick);
            loan.header.flags = FLAG_RUN_OVER;
            loan.send()?;
            break;
        }
        publisher.process(state, &mut loan);
        let elapsed = compute.elapsed();
        loan.header.compute_time_ns = elapsed.as_nanos() as u64;
        loan.send()?;
        report.compute(elapsed.as_secs_f64() * 1e6);
        slot.release();
    }
    report.finish(None).write(&settings.report)
}

/// Candidates per batch on the candidate service for this scenario.
pub fn batch_config(scenario: &Scenario) -> BatchConfig {
    let total = scenario.sampler.grid_size() + 1;
    BatchConfig::split(total, BatchPlan::DEFAULT_BATCHES)
}

/// The `sampler` process.
pub fn sampler_main(settings: ProcessSettings) -> Result<(), ProcessError> {
    quiet_iceoryx2();
    let scenario = &settings.scenario;
    let mut sampler = SamplerStage::new(scenario).map_err(|e| ProcessError::Stage(e.to_string()))?;
    let (stage, _) = Stage::open(&settings.namespace, "sampler", settings.wait_mode)?;
    let states = stage.inbox::<PlantStateMsg>()?;
    let scenes = stage.inbox::<SceneMsg>()?;
    let plans = stage.inbox::<PlanMsg>()?;
    let config = batch_config(scenario);
    let batches = stage.batch_outbox(config)?;
    let waiter = stage.waiter()?;
    let attached = waiter.attach(&[&states, &scenes, &plans])?;
    wait_for_connections("sampler", || {
        Ok((batches.subscriber_count() < 1)
            .then(|| format!("the reader of {}", batches.service()))
            .or_else(|| need_writer(&states))
            .or_else(|| need_writer(&scenes))
            .or_else(|| need_writer(&plans)))
    })?;
    let mut report = Recorder::new("sampler", run_ticks(&settings.scenario));
    let (mut state, mut scene, mut plan) = (
        Slot::new(Topic::PlantState),
        Slot::<SceneMsg>::new(Topic::Scene),
        Slot::new(Topic::Plan),
    );
    let mut next_tick = 0u64;
    let mut last_plan_tick: Option<u64> = None;
    while wait(&attached, Duration::from_millis(100))? {
        state.drain(&states, &mut report)?;
        scene.drain(&scenes, &mut report)?;
        plan.drain(&plans, &mut report)?;
        if let Some(p) = plan.get() {
            if last_plan_tick.is_none_or(|t| p.header.tick > t) {
                sampler.remember_plan(p);
                last_plan_tick = Some(p.header.tick);
            }
            plan.release();
        }
        if scene.get().is_some_and(|s| s.header.flags & FLAG_RUN_OVER != 0)
            || state.get().is_some_and(|s| s.run_over != 0)
        {
            break;
        }
        let (Some(t), Some(ts)) = (state.tick(), scene.tick()) else {
            continue;
        };
        if t != ts || t < next_tick {
            continue;
        }
        // lockstep: the plan of the previous tick must be in before this tick's candidates are made
        if settings.clock == Clock::Lockstep && t > 0 && last_plan_tick != Some(t - 1) {
            continue;
        }
        let compute = Instant::now();
        let (st, sc) = (state.get().expect("checked"), scene.get().expect("checked"));
        let total = sampler
            .prepare(st, sc)
            .map_err(|e| ProcessError::Stage(format!("sampler: {e}")))?;
        let layout = BatchPlan::new(total, BatchPlan::DEFAULT_BATCHES);
        let mut compute_ns = compute.elapsed().as_nanos() as u64;
        for b in 0..layout.count() {
            let batch_start = Instant::now();
            let range = layout.range(b);
            let loan = batches.loan_uninit(range.len())?;
            // SAFETY: the publisher's segment is zeroed when it is created and afterwards only ever holds
            // candidates this loop wrote, and every bit pattern of Candidate's plain u32/f64 fields is valid, so
            // every slot is initialised; `fill` then overwrites each candidate's in-horizon data. This spares
            // the 4 KB memset per candidate that a zeroed loan costs.
            let mut loan = unsafe { loan.assume_init() };
            sampler
                .fill(range.start, &mut loan)
                .map_err(|e| ProcessError::Stage(format!("sampler: {e}")))?;
            let elapsed = batch_start.elapsed().as_nanos() as u64;
            compute_ns += elapsed;
            *loan.header_mut() = CandidateBatchHeader {
                header: MsgHeader {
                    compute_time_ns: compute_ns,
                    ..MsgHeader::new(t)
                },
                batch: b as u32,
                batch_count: layout.count() as u32,
                first_index: range.start as u32,
                total_candidates: total as u32,
            };
            loan.send()?;
        }
        report.compute(compute_ns as f64 * 1e-3);
        next_tick = t + 1;
        state.release();
        scene.release();
    }
    report.finish(None).write(&settings.report)
}

/// The `checker` process.
pub fn checker_main(settings: ProcessSettings) -> Result<(), ProcessError> {
    quiet_iceoryx2();
    let scenario = &settings.scenario;
    let mut checker = CheckerStage::new(scenario).map_err(|e| ProcessError::Stage(e.to_string()))?;
    let (stage, _) = Stage::open(&settings.namespace, "checker", settings.wait_mode)?;
    let scenes = stage.inbox::<SceneMsg>()?;
    let batches = stage.batch_inbox()?;
    let warm_starts = stage.outbox::<WarmStartMsg>()?;
    let waiter = stage.waiter()?;
    let attached = waiter.attach(&[&scenes, &batches])?;
    wait_for_connections("checker", || {
        Ok(need_readers(&warm_starts, 1)?
            .or_else(|| need_writer(&scenes))
            .or_else(|| {
                (batches.publisher_count() < 1).then(|| format!("the writer of {}", batches.service()))
            }))
    })?;
    let mut report = Recorder::new("checker", run_ticks(&settings.scenario));
    let mut scene = Slot::<SceneMsg>::new(Topic::Scene);
    let mut pending: Vec<ReceivedBatch> = Vec::with_capacity(model::ipc::MAX_BATCHES_PER_TICK);
    let mut current: Option<(u64, u32, Instant, u64)> = None; // tick, batches seen, start, upstream ns
    let mut compute_ns = 0u64;
    'run: while wait(&attached, Duration::from_millis(100))? {
        scene.drain(&scenes, &mut report)?;
        if scene.get().is_some_and(|s| s.header.flags & FLAG_RUN_OVER != 0) {
            break;
        }
        while let Some(batch) = batches.try_receive()? {
            report.hop(Topic::Candidates, batch.hop_ns());
            pending.push(batch);
        }
        // check the batches whose scene is in, in arrival order, in place
        let Some(scene_msg) = scene.get() else { continue };
        let scene_tick = scene_msg.header.tick;
        let mut i = 0;
        while i < pending.len() {
            let header: CandidateBatchHeader = *pending[i].header();
            let tick = header.header.tick;
            if tick < scene_tick {
                pending.remove(i); // a stale batch (realtime): its tick was overtaken
                continue;
            }
            if tick > scene_tick {
                i += 1;
                continue;
            }
            if current.is_none_or(|(t, ..)| t != tick) {
                checker.begin(tick, scene_msg);
                current = Some((tick, 0, Instant::now(), 0));
                compute_ns = 0;
            }
            let started = Instant::now();
            checker.check(scene_msg, &pending[i][..]);
            compute_ns += started.elapsed().as_nanos() as u64;
            let batch = pending.remove(i);
            let Some((t, seen, begun, _)) = current else {
                unreachable!()
            };
            let seen = seen + 1;
            current = Some((t, seen, begun, header.header.compute_time_ns));
            drop(batch);
            if seen == header.batch_count {
                if checker.seen() != header.total_candidates as usize {
                    return Err(ProcessError::Stage(format!(
                        "checker: tick {t}: checked {} of {} candidates (a batch was lost)",
                        checker.seen(),
                        header.total_candidates
                    )));
                }
                let finish = Instant::now();
                let mut loan = warm_starts.loan()?;
                if checker.finish(&mut loan).is_none() {
                    return Err(ProcessError::Stage(format!("checker: tick {t}: no candidate")));
                }
                compute_ns += finish.elapsed().as_nanos() as u64;
                loan.header.compute_time_ns = compute_ns;
                loan.upstream_compute_ns = [scene_msg.header.compute_time_ns, header.header.compute_time_ns];
                loan.send()?;
                report.compute(compute_ns as f64 * 1e-3);
                current = None;
                scene.release();
                continue 'run;
            }
        }
    }
    report.finish(None).write(&settings.report)
}

/// The `optimizer` process.
pub fn optimizer_main(settings: ProcessSettings) -> Result<(), ProcessError> {
    quiet_iceoryx2();
    let scenario = &settings.scenario;
    let mut optimizer =
        OptimizerStage::new(scenario, settings.strategy).map_err(|e| ProcessError::Stage(e.to_string()))?;
    let (stage, _) = Stage::open(&settings.namespace, "optimizer", settings.wait_mode)?;
    let states = stage.inbox::<PlantStateMsg>()?;
    let scenes = stage.inbox::<SceneMsg>()?;
    let warm_starts = stage.inbox::<WarmStartMsg>()?;
    let plans = stage.outbox::<PlanMsg>()?;
    let waiter = stage.waiter()?;
    let attached = waiter.attach(&[&states, &scenes, &warm_starts])?;
    // optimizer/plan is read by the plant, the sampler and any observers the runner was told about
    let readers = 2 + settings.observers;
    wait_for_connections("optimizer", || {
        Ok(need_readers(&plans, readers)?
            .or_else(|| need_writer(&states))
            .or_else(|| need_writer(&scenes))
            .or_else(|| need_writer(&warm_starts)))
    })?;
    let mut report = Recorder::new("optimizer", run_ticks(&settings.scenario));
    let (mut state, mut scene, mut warm) = (
        Slot::new(Topic::PlantState),
        Slot::<SceneMsg>::new(Topic::Scene),
        Slot::new(Topic::WarmStart),
    );
    while wait(&attached, Duration::from_millis(100))? {
        state.drain(&states, &mut report)?;
        scene.drain(&scenes, &mut report)?;
        warm.drain(&warm_starts, &mut report)?;
        if state.get().is_some_and(|s| s.run_over != 0) {
            break;
        }
        let (Some(a), Some(b), Some(c)) = (state.tick(), scene.tick(), warm.tick()) else {
            continue;
        };
        if a != b || b != c {
            continue;
        }
        let compute = Instant::now();
        let mut loan = plans.loan()?;
        let warm_msg: &WarmStartMsg = warm.get().expect("checked");
        optimizer.process(
            state.get().expect("checked"),
            scene.get().expect("checked"),
            warm_msg,
            &mut loan,
        );
        let elapsed = compute.elapsed();
        loan.header.compute_time_ns = elapsed.as_nanos() as u64;
        loan.upstream_compute_ns = [
            warm_msg.upstream_compute_ns[0],
            warm_msg.upstream_compute_ns[1],
            warm_msg.header.compute_time_ns,
        ];
        loan.send()?;
        report.compute(elapsed.as_secs_f64() * 1e6);
        state.release();
        scene.release();
        warm.release();
    }
    report.finish(None).write(&settings.report)
}

/// `main` of a stage binary: parse the flags, run, map errors to exit codes (2 for bad flags or scenario).
pub fn stage_main(
    name: &str,
    body: fn(ProcessSettings) -> Result<(), ProcessError>,
) -> std::process::ExitCode {
    use clap::Parser;
    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: ProcessArgs,
    }
    crate::init_logging();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return std::process::ExitCode::from(2);
        }
    };
    let outcome = cli.args.settings().and_then(body);
    match outcome {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e @ ProcessError::Usage(_)) => {
            eprintln!("{name}: {e}");
            std::process::ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("{name}: {e}");
            std::process::ExitCode::from(1)
        }
    }
}
