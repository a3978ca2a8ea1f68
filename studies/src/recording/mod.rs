//! MCAP recordings of runs (`run.mcap`), for viewers such as Foxglove and for `saarti replay`.
//!
//! A file holds, per tick, JSON channels with JSON schemas for people and viewers ([`channels`]: the state
//! and the delivered forces, the command and mu_t, the warm start, the plan, the candidate counts, the
//! stage timings, and `foxglove.SceneUpdate`s of the road, obstacles, footprint, warm start and plan,
//! [`scene`]), and, for replay, lossless channels: the scenario as TOML and the raw payload bytes of every
//! state, scene, warm start and plan the recorder read (`#[repr(C)]` as in shared memory, [`msg::bytes`]).
//!
//! Times: the log time of a tick's messages is the simulated time of the tick (ns from the start of the
//! run); the publish time is the wall clock (ns since the Unix epoch) when the stage published the message
//! it comes from (its CLOCK_MONOTONIC stamp moved onto the wall clock). Chunks are not compressed (a run is
//! about 1 MB), so any MCAP reader opens the file without a codec.
//!
//! Writing happens after the run, from what the recorder kept, so it is on no tick's path.

pub mod channels;
pub mod read;
pub mod scene;

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use msg::{CommandSource, LAYOUT_VERSION, PlanMsg, PlantStateMsg, QpSolverCode, QpStatusCode, SceneMsg};
use runtime::node::Messages;
use runtime::record::{TickRecord, TickTiming};
use runtime::scenario::Scenario;
use runtime::{Clock, Mode, RunOptions, Strategy};
use serde_json::Value;

use crate::output::OutputError;
use channels::{
    CandidatesMessage, CommandMessage, PlanMessage, RAW_ENCODING, ScenarioMessage, StateMessage,
    TimingMessage, WarmStartMessage, topic,
};

/// How the recorded run was run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    pub strategy: Strategy,
    pub mode: Mode,
    pub clock: Clock,
    pub namespace: String,
    /// What writes the file: `saarti run` or `saarti record`.
    pub source: String,
}

impl RunInfo {
    /// A run of `saarti run` with `options`.
    pub fn of_run(options: &RunOptions) -> Self {
        Self {
            strategy: options.strategy,
            mode: options.mode,
            clock: options.clock,
            namespace: options.namespace.to_string(),
            source: "saarti run".into(),
        }
    }
}

/// What a recording is written from: a run's outcome or a live recorder's recording, and the scenario.
pub struct RunData<'a> {
    pub scenario: &'a Scenario,
    pub info: &'a RunInfo,
    pub records: &'a [TickRecord],
    pub timings: &'a [TickTiming],
    pub messages: &'a Messages,
}

/// The MCAP recording of a run, `dir/run.mcap` (written after the run, from what the recorder kept; whole,
/// then renamed into place).
pub fn write_run_mcap(
    dir: &Path,
    scenario: &Scenario,
    options: &RunOptions,
    outcome: &runtime::RunOutcome,
) -> Result<(), OutputError> {
    crate::output::ensure_dir(dir)?;
    let info = RunInfo::of_run(options);
    let path = dir.join("run.mcap");
    crate::output::write_atomically(&path, |tmp| {
        write_mcap(
            tmp,
            &RunData {
                scenario,
                info: &info,
                records: &outcome.records,
                timings: &outcome.timings,
                messages: &outcome.messages,
            },
        )
    })
}

/// Nanoseconds of `seconds` of simulated time (log times).
fn sim_ns(seconds: f64) -> u64 {
    if seconds.is_finite() && seconds > 0.0 {
        (seconds * 1e9).round() as u64
    } else {
        0
    }
}

/// Moves CLOCK_MONOTONIC stamps onto the wall clock: the offset between the two, taken once.
struct WallClock {
    offset_ns: i128,
}

impl WallClock {
    fn now() -> Self {
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i128);
        Self {
            offset_ns: wall - i128::from(transport::monotonic_ns()),
        }
    }

    /// The wall-clock time of a monotonic stamp (0 for a message that was never stamped).
    fn of(&self, monotonic_ns: u64) -> u64 {
        if monotonic_ns == 0 {
            return 0;
        }
        (i128::from(monotonic_ns) + self.offset_ns).clamp(0, i128::from(u64::MAX)) as u64
    }
}

/// The file being written: a channel id per topic and the sequence numbers.
struct Out<W: Write + Seek> {
    writer: ::mcap::Writer<W>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
}

fn mcap_err(path: &Path) -> impl Fn(::mcap::McapError) -> OutputError + '_ {
    move |e| OutputError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

impl<W: Write + Seek> Out<W> {
    fn json_channel(
        &mut self,
        topic: &'static str,
        schema_name: &str,
        schema: &Value,
    ) -> Result<(), ::mcap::McapError> {
        let text = serde_json::to_vec(schema).unwrap_or_default();
        let schema_id = self.writer.add_schema(schema_name, "jsonschema", &text)?;
        let id = self
            .writer
            .add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        self.channels.insert(topic, id);
        Ok(())
    }

    fn raw_channel<T: msg::Payload>(&mut self, topic: &'static str) -> Result<(), ::mcap::McapError> {
        // SAFETY: reading the type name is harmless; the unsafe of `type_name` is about implementing it.
        let type_name = unsafe { <T as msg::ZeroCopySend>::type_name() };
        let size = core::mem::size_of::<T>();
        let align = core::mem::align_of::<T>();
        let description = format!(
            "{type_name}: the #[repr(C)] payload of the saarti service {service} as it lies in shared memory, \
             {size} bytes, alignment {align}, {endian}-endian, layout version {LAYOUT_VERSION} (msg crate; \
             docs/RECORDINGS.md)",
            service = T::TOPIC.path(),
            endian = msg::bytes::NATIVE_ENDIAN,
        );
        let schema_id = self
            .writer
            .add_schema(type_name, RAW_ENCODING, description.as_bytes())?;
        let metadata = BTreeMap::from([
            ("type_name".to_string(), type_name.to_string()),
            ("size".to_string(), size.to_string()),
            ("align".to_string(), align.to_string()),
            ("endianness".to_string(), msg::bytes::NATIVE_ENDIAN.to_string()),
            ("layout_version".to_string(), LAYOUT_VERSION.to_string()),
            ("service".to_string(), T::TOPIC.path().to_string()),
        ]);
        let id = self
            .writer
            .add_channel(schema_id, topic, RAW_ENCODING, &metadata)?;
        self.channels.insert(topic, id);
        Ok(())
    }

    fn write(
        &mut self,
        topic: &str,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), ::mcap::McapError> {
        let channel_id = self.channels.get(topic).copied().unwrap_or(0);
        self.sequence += 1;
        self.writer.write_to_known_channel(
            &::mcap::records::MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time,
                publish_time,
            },
            data,
        )
    }

    fn json(
        &mut self,
        topic: &str,
        log_time: u64,
        publish_time: u64,
        value: &impl serde::Serialize,
    ) -> Result<(), ::mcap::McapError> {
        let data = serde_json::to_vec(value).map_err(|e| ::mcap::McapError::Io(std::io::Error::other(e)))?;
        self.write(topic, log_time, publish_time, &data)
    }
}

/// The message of `tick` on a service (each service's messages are in tick order, one per tick).
fn of_tick<T: msg::Payload>(messages: &[T], tick: u64) -> Option<&T> {
    let i = messages.partition_point(|m| m.header().tick < tick);
    messages.get(i).filter(|m| m.header().tick == tick)
}

/// The positions `(s, d)` of a trajectory's first `len + 1` states.
fn positions(t: &model::Trajectory) -> Vec<(f64, f64)> {
    let n = (t.len as usize).min(model::MAX_HORIZON);
    t.states[..=n].iter().map(|x| (x[0], x[1])).collect()
}

fn states_of(t: &model::Trajectory) -> Vec<[f64; 6]> {
    let n = (t.len as usize).min(model::MAX_HORIZON);
    t.states[..=n].to_vec()
}

fn inputs_of(t: &model::Trajectory) -> Vec<[f64; 2]> {
    let n = (t.len as usize).min(model::MAX_HORIZON);
    t.inputs[..n].to_vec()
}

fn plan_message(p: &PlanMsg) -> PlanMessage {
    PlanMessage {
        tick: p.header.tick,
        fyf: p.input[0],
        fx: p.input[1],
        mu_t: p.mu,
        solver_status: p.status,
        solver_status_name: QpStatusCode::from_code(p.status)
            .map_or("unknown", |s| s.name())
            .into(),
        qp_solver: p.qp_solver,
        qp_solver_name: QpSolverCode::from_code(p.qp_solver)
            .map_or("unknown", |s| s.name())
            .into(),
        solver_iterations: p.iterations,
        fallback: p.fallback == 1,
        plan_cost: p.cost,
        slack_s: p.slack[0],
        slack_d: p.slack[1],
        slack_vx: p.slack[2],
        states: states_of(&p.trajectory),
        inputs: inputs_of(&p.trajectory),
    }
}

fn command_name(code: u32) -> &'static str {
    match CommandSource::from_code(code) {
        Some(CommandSource::Plan) => "plan",
        Some(CommandSource::PreviousPlan) => "previous-plan",
        Some(CommandSource::Held) => "held",
        Some(CommandSource::ControlledStop) => "controlled-stop",
        None => "unknown",
    }
}

/// Write the recording of a run to `path`.
pub fn write_mcap(path: &Path, run: &RunData<'_>) -> Result<(), OutputError> {
    let file = std::fs::File::create(path).map_err(|e| OutputError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    let err = mcap_err(path);
    let writer = ::mcap::WriteOptions::new()
        .compression(None)
        .library(format!("saarti {}", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(&err)?;
    let mut out = Out {
        writer,
        channels: BTreeMap::new(),
        sequence: 0,
    };
    write_all(&mut out, run).map_err(&err)?;
    out.writer.finish().map_err(&err)?;
    out.writer.into_inner().flush().map_err(|e| OutputError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

fn write_all<W: Write + Seek>(out: &mut Out<W>, run: &RunData<'_>) -> Result<(), ::mcap::McapError> {
    let scenario = run.scenario;
    let info = run.info;
    let messages = run.messages;
    let wall = WallClock::now();

    out.json_channel(
        topic::SCENARIO,
        ScenarioMessage::SCHEMA_NAME,
        &ScenarioMessage::schema(),
    )?;
    out.json_channel(topic::STATE, StateMessage::SCHEMA_NAME, &StateMessage::schema())?;
    out.json_channel(
        topic::COMMAND,
        CommandMessage::SCHEMA_NAME,
        &CommandMessage::schema(),
    )?;
    out.json_channel(
        topic::WARM_START,
        WarmStartMessage::SCHEMA_NAME,
        &WarmStartMessage::schema(),
    )?;
    out.json_channel(topic::PLAN, PlanMessage::SCHEMA_NAME, &PlanMessage::schema())?;
    out.json_channel(
        topic::CANDIDATES,
        CandidatesMessage::SCHEMA_NAME,
        &CandidatesMessage::schema(),
    )?;
    out.json_channel(
        topic::TIMING,
        TimingMessage::SCHEMA_NAME,
        &TimingMessage::schema(),
    )?;
    out.json_channel(topic::ROAD, scene::SCHEMA_NAME, &scene::scene_update_schema())?;
    out.json_channel(topic::SCENE, scene::SCHEMA_NAME, &scene::scene_update_schema())?;
    out.raw_channel::<PlantStateMsg>(topic::RAW_STATE)?;
    out.raw_channel::<SceneMsg>(topic::RAW_SCENE)?;
    out.raw_channel::<msg::WarmStartMsg>(topic::RAW_WARM_START)?;
    out.raw_channel::<PlanMsg>(topic::RAW_PLAN)?;

    let version = env!("CARGO_PKG_VERSION");
    let scenario_toml =
        toml::to_string(scenario).map_err(|e| ::mcap::McapError::Io(std::io::Error::other(e)))?;
    out.writer.write_metadata(&::mcap::records::Metadata {
        name: "saarti".into(),
        metadata: BTreeMap::from([
            ("scenario".to_string(), scenario.name.clone()),
            ("strategy".to_string(), info.strategy.name().to_string()),
            ("mode".to_string(), info.mode.name().to_string()),
            ("clock".to_string(), info.clock.name().to_string()),
            ("namespace".to_string(), info.namespace.clone()),
            ("source".to_string(), info.source.clone()),
            ("layout_version".to_string(), LAYOUT_VERSION.to_string()),
            ("saarti_version".to_string(), version.to_string()),
        ]),
    })?;
    let first_publish = messages
        .states
        .first()
        .map_or(0, |s| wall.of(s.header.publish_time_ns));
    out.json(
        topic::SCENARIO,
        0,
        first_publish,
        &ScenarioMessage {
            scenario_toml,
            strategy: info.strategy.name().into(),
            mode: info.mode.name().into(),
            clock: info.clock.name().into(),
            namespace: info.namespace.clone(),
            source: info.source.clone(),
            layout_version: LAYOUT_VERSION,
            saarti_version: version.into(),
        },
    )?;

    // the simulated time of each tick, from the plant's states (a tick the plant never reached: tick x Ts)
    let ts = scenario.discretization.ts;
    let times: BTreeMap<u64, f64> = messages.states.iter().map(|s| (s.header.tick, s.time)).collect();
    let time_of = |tick: u64| sim_ns(times.get(&tick).copied().unwrap_or(tick as f64 * ts));

    let road = model::Road::new(&scenario.road);
    let driven: Vec<(f64, f64, f64)> = run.records.iter().map(|r| (r.s, r.d, r.dpsi)).collect();
    let plan_s_max = messages
        .plans
        .iter()
        .flat_map(|p| positions(&p.trajectory))
        .map(|(s, _)| s)
        .fold(f64::NEG_INFINITY, f64::max);
    let obstacle_s_max = scenario
        .obstacles()
        .iter()
        .map(|o| o.s + o.radius)
        .fold(f64::NEG_INFINITY, f64::max);
    let s_lo = driven.iter().map(|p| p.0).fold(0.0, f64::min) - 10.0;
    let s_hi = driven
        .iter()
        .map(|p| p.0)
        .fold(plan_s_max.max(obstacle_s_max), f64::max)
        .max(s_lo + 20.0)
        + 15.0;

    out.json(
        topic::ROAD,
        0,
        first_publish,
        &scene::road_update(&road, (s_lo, s_hi)),
    )?;

    let mut raw = RawQueue::new(messages);
    for (i, r) in run.records.iter().enumerate() {
        let t = r.tick;
        let log = time_of(t);
        // the raw messages of the tick first (and of any tick before it not yet written)
        raw.write_through(out, t, &time_of, &wall)?;
        let state = of_tick(&messages.states, t);
        let outcome = of_tick(&messages.states, t + 1);
        let scene_msg = of_tick(&messages.scenes, t);
        let warm = of_tick(&messages.warm_starts, t);
        let plan = of_tick(&messages.plans, t);
        let state_publish = state.map_or(0, |s| wall.of(s.header.publish_time_ns));
        let outcome_publish = outcome.map_or(state_publish, |s| wall.of(s.header.publish_time_ns));
        let warm_publish = warm.map_or(state_publish, |w| wall.of(w.header.publish_time_ns));
        let plan_publish = plan.map_or(state_publish, |p| wall.of(p.header.publish_time_ns));

        out.json(
            topic::STATE,
            log,
            state_publish,
            &StateMessage {
                tick: t,
                time: r.time,
                s: r.s,
                d: r.d,
                dpsi: r.dpsi,
                psidot: r.psidot,
                vx: r.vx,
                vy: r.vy,
                sideslip: r.sideslip,
                mu_act: r.mu_act,
                fyf_act: r.fyf_act,
                fyr_act: r.fyr_act,
                fxf_act: r.fxf_act,
                fxr_act: r.fxr_act,
                steer: r.steer,
                road_margin: r.road_margin,
                obstacle_clearance: r.obstacle_clearance,
                collision: r.collision,
                off_road: r.off_road,
            },
        )?;
        out.json(
            topic::COMMAND,
            log,
            outcome_publish,
            &CommandMessage {
                tick: t,
                fyf_cmd: r.fyf_cmd,
                fx_cmd: r.fx_cmd,
                mu_t: r.mu_t,
                command_source: r.command_source,
                command_source_name: command_name(r.command_source).into(),
                degraded: r.degraded,
            },
        )?;
        let empty = model::Trajectory::zeroed();
        let warm_trajectory = warm.map_or(&empty, |w| &w.candidate.trajectory);
        out.json(
            topic::WARM_START,
            log,
            warm_publish,
            &WarmStartMessage {
                tick: t,
                warm_start_index: r.warm_start_index,
                warm_start_previous_plan: r.warm_start_previous_plan,
                warm_start_feasible: r.warm_start_feasible,
                warm_start_cost: r.warm_start_cost,
                lateral_target: warm.map_or(f64::NAN, |w| w.candidate.lateral_target),
                duration: warm.map_or(f64::NAN, |w| w.candidate.duration),
                acceleration: warm.map_or(f64::NAN, |w| w.candidate.acceleration),
                min_clearance: warm.map_or(f64::NAN, |w| w.min_clearance),
                states: if warm.is_some() {
                    states_of(warm_trajectory)
                } else {
                    Vec::new()
                },
                inputs: inputs_of(warm_trajectory),
            },
        )?;
        if let Some(p) = plan {
            out.json(topic::PLAN, log, plan_publish, &plan_message(p))?;
        }
        out.json(
            topic::CANDIDATES,
            log,
            warm_publish,
            &CandidatesMessage {
                tick: t,
                candidates: r.candidates,
                feasible: r.feasible,
                pruned_friction: r.pruned_friction,
                pruned_actuator: r.pruned_actuator,
                pruned_off_road: r.pruned_off_road,
                pruned_collision: r.pruned_collision,
                pruned_reverse: r.pruned_reverse,
            },
        )?;
        let timing = run
            .timings
            .iter()
            .find(|x| x.tick == t)
            .copied()
            .unwrap_or(TickTiming::unmeasured(t));
        out.json(
            topic::TIMING,
            log,
            plan_publish,
            &TimingMessage {
                tick: t,
                publisher_us: timing.publisher_us,
                sampler_us: timing.sampler_us,
                checker_us: timing.checker_us,
                optimizer_us: timing.optimizer_us,
                cycle_us: timing.cycle_us,
            },
        )?;
        let obstacles: Vec<model::Obstacle> = match scene_msg {
            Some(s) => {
                s.scene.obstacles[..(s.scene.obstacle_count as usize).min(model::MAX_OBSTACLES)].to_vec()
            }
            None => scenario.obstacles(),
        };
        let view = scene::TickView {
            tick: t,
            time_ns: log,
            pose: (r.s, r.d, r.dpsi),
            driven: &driven[..=i],
            warm_start: warm
                .map(|w| positions(&w.candidate.trajectory))
                .unwrap_or_default(),
            plan: plan.map(|p| positions(&p.trajectory)).unwrap_or_default(),
            obstacles: &obstacles,
            label: format!(
                "tick {t}  t = {:.1} s  vx = {:.1} m/s  mu_t = {:.2}",
                r.time, r.vx, r.mu_t
            ),
        };
        out.json(
            topic::SCENE,
            log,
            plan_publish,
            &scene::scene_update(&road, &scenario.vehicle, &view),
        )?;
    }
    raw.write_through(out, u64::MAX, &time_of, &wall)?;
    Ok(())
}

/// The raw messages in tick order per service, written up to a tick at a time so the file runs in time.
struct RawQueue<'a> {
    messages: &'a Messages,
    next: [usize; 4],
}

impl<'a> RawQueue<'a> {
    fn new(messages: &'a Messages) -> Self {
        Self {
            messages,
            next: [0; 4],
        }
    }

    fn write_through<W: Write + Seek>(
        &mut self,
        out: &mut Out<W>,
        tick: u64,
        time_of: &impl Fn(u64) -> u64,
        wall: &WallClock,
    ) -> Result<(), ::mcap::McapError> {
        let m = self.messages;
        fn drain<W: Write + Seek, T: msg::Payload>(
            out: &mut Out<W>,
            topic: &str,
            items: &[T],
            next: &mut usize,
            tick: u64,
            time_of: &impl Fn(u64) -> u64,
            wall: &WallClock,
        ) -> Result<(), ::mcap::McapError> {
            while let Some(item) = items.get(*next) {
                let header = item.header();
                if header.tick > tick {
                    break;
                }
                out.write(
                    topic,
                    time_of(header.tick),
                    wall.of(header.publish_time_ns),
                    msg::bytes::as_bytes(item),
                )?;
                *next += 1;
            }
            Ok(())
        }
        drain(
            out,
            topic::RAW_STATE,
            &m.states,
            &mut self.next[0],
            tick,
            time_of,
            wall,
        )?;
        drain(
            out,
            topic::RAW_SCENE,
            &m.scenes,
            &mut self.next[1],
            tick,
            time_of,
            wall,
        )?;
        drain(
            out,
            topic::RAW_WARM_START,
            &m.warm_starts,
            &mut self.next[2],
            tick,
            time_of,
            wall,
        )?;
        drain(
            out,
            topic::RAW_PLAN,
            &m.plans,
            &mut self.next[3],
            tick,
            time_of,
            wall,
        )?;
        Ok(())
    }
}
