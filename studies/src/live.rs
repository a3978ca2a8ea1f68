//! `saarti record`: a recorder beside a live pipeline, in a process of its own. It is an ordinary iceoryx2
//! reader of the pipeline's services (the runtime's [`Recorder`] over [`IpcLink`], as the runner's own
//! recorder is) and assembles the same records and keeps the same messages, which `saarti record` writes
//! as the same MCAP channels as `saarti run --out`.
//!
//! It waits for the services to appear (it never creates one: the runner refuses a namespace whose services
//! exist), opens its readers with the plan's last, so that a pipeline started with `--observers 1` waits for
//! it before the first tick and it sees every tick, and records until the final state (`FLAG_RUN_OVER`).
//! A service of another payload layout, services that do not appear, writers that leave before the end of
//! the run, or a pipeline whose scene does not match the scenario it was given are errors.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use model::Road;
use msg::Topic;
use runtime::link::LinkError;
use runtime::link::ipc::IpcLink;
use runtime::node::{Node, NodeError, Poll, Recorder, Recording};
use runtime::scenario::Scenario;
use transport::{IpcError, Namespace, WaitMode, Wake, list_services};

/// The services the recorder reads, in the order it opens them.
pub const RECORDED: [Topic; 5] = [
    Topic::PlantState,
    Topic::Scene,
    Topic::WarmStart,
    Topic::Telemetry,
    Topic::Plan,
];

/// The recorder's iceoryx2 node is `<namespace>/<NODE_NAME>`.
pub const NODE_NAME: &str = "mcap-recorder";

/// How long the recorder waits for the stages' telemetry after the final state.
const TELEMETRY_GRACE: Duration = Duration::from_secs(2);

/// Why a live recording failed.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error(
        "no pipeline in namespace `{namespace}`: {missing} did not appear within {seconds} s (start `saarti run \
         --mode ipc --namespace {namespace} --observers 1`, or give --timeout)"
    )]
    Missing {
        namespace: String,
        missing: String,
        seconds: u64,
    },
    #[error(
        "{service} had no writer within {seconds} s of the services appearing: the pipeline did not start"
    )]
    NoWriter { service: String, seconds: u64 },
    #[error("the pipeline's writers left after {ticks} recorded ticks, before the end of the run")]
    PipelineGone { ticks: usize },
    #[error(
        "the pipeline does not run the scenario given ({0}): give `saarti record` the scenario flags of the run"
    )]
    ScenarioMismatch(String),
    #[error("stopped by a signal after {ticks} recorded ticks")]
    Interrupted { ticks: usize },
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error(transparent)]
    Node(#[from] NodeError),
}

impl LiveError {
    /// Whether the user's flags are at fault (exit code 2) rather than the pipeline.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, LiveError::ScenarioMismatch(_))
    }
}

/// Wait until every service the recorder reads exists in `namespace`.
fn wait_for_services(namespace: &Namespace, timeout: Duration) -> Result<(), LiveError> {
    let started = Instant::now();
    loop {
        let present: BTreeSet<String> = list_services(namespace)?
            .into_iter()
            .filter(|s| s.pattern == "publish_subscribe")
            .map(|s| s.name)
            .collect();
        let missing: Vec<String> = RECORDED
            .iter()
            .map(|t| namespace.service_name(*t))
            .filter(|name| !present.contains(name))
            .collect();
        if missing.is_empty() {
            return Ok(());
        }
        if transport::shutdown_requested() {
            return Err(LiveError::Interrupted { ticks: 0 });
        }
        if started.elapsed() >= timeout {
            return Err(LiveError::Missing {
                namespace: namespace.to_string(),
                missing: missing.join(", "),
                seconds: timeout.as_secs(),
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The scene the pipeline publishes must be the scenario's: its road and obstacles; the first state's true
/// friction must be the scenario's at that place.
fn check_scenario(scenario: &Scenario, recording: &Recording) -> Result<(), LiveError> {
    let messages = &recording.messages;
    if let Some(scene) = messages.scenes.first() {
        let s = &scene.scene;
        if s.road != Road::new(&scenario.road) {
            return Err(LiveError::ScenarioMismatch("another road".into()));
        }
        let obstacles = &s.obstacles[..(s.obstacle_count as usize).min(model::MAX_OBSTACLES)];
        if obstacles != scenario.obstacles().as_slice() {
            return Err(LiveError::ScenarioMismatch(format!(
                "obstacles {obstacles:?}, the scenario has {:?}",
                scenario.obstacles()
            )));
        }
    }
    if let Some(state) = messages.states.first() {
        let expected = scenario.friction.at(state.state[0]);
        if state.mu_act.to_bits() != expected.to_bits() {
            return Err(LiveError::ScenarioMismatch(format!(
                "true friction {} at the start, the scenario has {expected}",
                state.mu_act
            )));
        }
    }
    Ok(())
}

/// Record the run of the pipeline in `namespace` from its start to its final state. `timeout` bounds the
/// wait for the services and for their writers.
pub fn record_live(
    scenario: &Scenario,
    namespace: &Namespace,
    timeout: Duration,
) -> Result<Recording, LiveError> {
    wait_for_services(namespace, timeout)?;
    // an observer: it opens what the pipeline's runner created, and never creates a service itself
    let link = IpcLink::open_observer(namespace, NODE_NAME, WaitMode::Event)?;
    let mut recorder = Recorder::<IpcLink>::new(scenario);
    let ports = recorder.open(&link)?;
    tracing::info!(%namespace, "subscribed to the pipeline's services; recording");
    let waiter = link.endpoint().waiter()?;
    let attached = waiter.attach(&[&ports.states as &dyn transport::Waitable, &ports.plans])?;
    let opened = Instant::now();
    let mut writer_seen = false;
    let mut checked = false;
    loop {
        let poll = recorder.poll(&ports)?;
        let ticks = recorder.recording().records.len();
        if !checked && !recorder.recording().messages.scenes.is_empty() {
            check_scenario(scenario, recorder.recording())?;
            checked = true;
        }
        match poll {
            Poll::Busy => continue,
            Poll::Done => break,
            Poll::Idle { .. } => {}
        }
        let writers = ports.states.publisher_count();
        writer_seen |= writers > 0;
        if writers == 0 {
            if writer_seen {
                // the plant left; whatever it sent is queued: one more poll, then it is a failure
                if recorder.poll(&ports)? == Poll::Done {
                    break;
                }
                return Err(LiveError::PipelineGone {
                    ticks: recorder.recording().records.len(),
                });
            }
            if opened.elapsed() >= timeout {
                return Err(LiveError::NoWriter {
                    service: namespace.service_name(Topic::PlantState),
                    seconds: timeout.as_secs(),
                });
            }
        }
        if attached.wait(Duration::from_millis(100))? == Wake::Shutdown {
            return Err(LiveError::Interrupted { ticks });
        }
    }
    if !checked {
        check_scenario(scenario, recorder.recording())?;
    }
    // the stages publish their last telemetry around the final state: wait for them to leave
    let grace = Instant::now();
    while ports.telemetry.publisher_count() > 0 && grace.elapsed() < TELEMETRY_GRACE {
        std::thread::sleep(Duration::from_millis(10));
    }
    recorder.finish(&ports)?;
    Ok(recorder.into_recording())
}
