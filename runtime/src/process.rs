//! `--mode ipc`, one stage per process: open the node's ports on iceoryx2, wait until every service the
//! stage writes has its readers and every service it reads has its writer, print `ready`, then poll the
//! node whenever the transport wakes it. The binaries (`plant`, `publisher`, `sampler`, `checker`,
//! `optimizer`) are thin wrappers around [`run_stage`].
//!
//! Start-up: the plant in addition waits for a `go` line on stdin, which the runner sends once all five
//! stages and its recorder are connected, so no message is sent before every reader is there.

use std::io::{BufRead, Write};
use std::time::{Duration, Instant};

use msg::{Payload, StageId};
use transport::{Inbox, IpcError, Namespace, Outbox, Waitable, Wake, shutdown_requested};

use crate::link::LinkError;
use crate::link::ipc::IpcLink;
use crate::node::{
    CheckerNode, Node, NodeError, OptimizerNode, PlantNode, Poll, PublisherNode, Recorder, SamplerNode,
};
use crate::options::{Clock, Strategy, Waiting};
use crate::scenario::Scenario;
use crate::stages::{
    BatchPlan, CheckerStage, OptimizerStage, PlantStage, PublisherStage, SamplerStage, StageError,
};

/// How long a stage waits for its connections at start-up.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);

/// Longest sleep of an idle stage between checks of its queues and of the shutdown flag.
const IDLE_WAIT: Duration = Duration::from_millis(100);

/// What a stage process is told by its runner.
#[derive(Debug, Clone)]
pub struct StageSettings {
    pub scenario: Scenario,
    pub strategy: Strategy,
    pub namespace: Namespace,
    pub clock: Clock,
    pub waiting: Waiting,
    /// Extra readers of `optimizer/plan` (observers such as the Python example) to wait for.
    pub observers: usize,
}

/// Why a stage process ended with an error.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error(transparent)]
    Node(#[from] NodeError),
    #[error(transparent)]
    Stage(#[from] StageError),
    #[error("{missing} did not connect within {} s", CONNECT_TIMEOUT.as_secs())]
    ConnectTimeout { missing: String },
    #[error("stopped by a signal while waiting for {missing}")]
    StoppedWhileConnecting { missing: String },
    #[error("stopped by a signal")]
    Stopped,
    #[error("the runner did not say go ({0})")]
    NoGo(String),
}

/// Readers a node's services must have, and writers its inputs must have, before it starts.
trait Connected {
    /// The inputs the transport wakes the node for.
    fn waitables(&self) -> Vec<&dyn Waitable>;
    /// What is still missing, if anything.
    fn missing(&self, observers: usize) -> Result<Option<String>, IpcError>;
}

fn need_readers<T: Payload>(outbox: &Outbox<T>, n: usize) -> Result<Option<String>, IpcError> {
    outbox.update_connections()?;
    Ok((outbox.subscriber_count() < n).then(|| format!("{n} readers of {}", outbox.service())))
}

fn need_writer<T: Payload>(inbox: &Inbox<T>) -> Option<String> {
    (inbox.publisher_count() < 1).then(|| format!("the writer of {}", inbox.service()))
}

/// Telemetry goes to the runner's recorder.
fn need_recorder(telemetry: &Outbox<msg::TelemetryMsg>) -> Result<Option<String>, IpcError> {
    need_readers(telemetry, 1)
}

impl Connected for crate::node::PlantPorts<IpcLink> {
    fn waitables(&self) -> Vec<&dyn Waitable> {
        vec![&self.plans]
    }
    fn missing(&self, _: usize) -> Result<Option<String>, IpcError> {
        // plant/state: publisher, sampler, optimizer, recorder
        Ok(need_readers(&self.states, 4)?
            .or(need_recorder(&self.telemetry)?)
            .or_else(|| need_writer(&self.plans)))
    }
}

impl Connected for crate::node::PublisherPorts<IpcLink> {
    fn waitables(&self) -> Vec<&dyn Waitable> {
        vec![&self.states]
    }
    fn missing(&self, _: usize) -> Result<Option<String>, IpcError> {
        // scene: sampler, checker, optimizer, recorder
        Ok(need_readers(&self.scenes, 4)?
            .or(need_recorder(&self.telemetry)?)
            .or_else(|| need_writer(&self.states)))
    }
}

impl Connected for crate::node::SamplerPorts<IpcLink> {
    fn waitables(&self) -> Vec<&dyn Waitable> {
        vec![&self.states, &self.scenes, &self.plans]
    }
    fn missing(&self, _: usize) -> Result<Option<String>, IpcError> {
        let candidates = (self.candidates.subscriber_count() < 1)
            .then(|| format!("the reader of {}", self.candidates.service()));
        Ok(candidates
            .or(need_recorder(&self.telemetry)?)
            .or_else(|| need_writer(&self.states))
            .or_else(|| need_writer(&self.scenes))
            .or_else(|| need_writer(&self.plans)))
    }
}

impl Connected for crate::node::CheckerPorts<IpcLink> {
    fn waitables(&self) -> Vec<&dyn Waitable> {
        vec![&self.scenes, &self.candidates]
    }
    fn missing(&self, _: usize) -> Result<Option<String>, IpcError> {
        let candidates = (self.candidates.publisher_count() < 1)
            .then(|| format!("the writer of {}", self.candidates.service()));
        // checker/warm_start: optimizer, recorder
        Ok(need_readers(&self.warm_starts, 2)?
            .or(need_recorder(&self.telemetry)?)
            .or_else(|| need_writer(&self.scenes))
            .or(candidates))
    }
}

impl Connected for crate::node::OptimizerPorts<IpcLink> {
    fn waitables(&self) -> Vec<&dyn Waitable> {
        vec![&self.states, &self.scenes, &self.warm_starts]
    }
    fn missing(&self, observers: usize) -> Result<Option<String>, IpcError> {
        // optimizer/plan: plant, sampler, recorder and the observers the runner was told about
        Ok(need_readers(&self.plans, 3 + observers)?
            .or(need_recorder(&self.telemetry)?)
            .or_else(|| need_writer(&self.states))
            .or_else(|| need_writer(&self.scenes))
            .or_else(|| need_writer(&self.warm_starts)))
    }
}

impl Connected for crate::node::RecorderPorts<IpcLink> {
    fn waitables(&self) -> Vec<&dyn Waitable> {
        // a tick ends with the plant's state; the plan wakes the recorder for the last tick's parts
        vec![&self.states]
    }
    fn missing(&self, _: usize) -> Result<Option<String>, IpcError> {
        Ok(None)
    }
}

/// Wait until nothing is missing, polling; an error names what did not connect.
fn wait_for_connections(ports: &impl Connected, observers: usize) -> Result<(), ProcessError> {
    let started = Instant::now();
    while let Some(missing) = ports.missing(observers)? {
        if shutdown_requested() {
            return Err(ProcessError::StoppedWhileConnecting { missing });
        }
        if started.elapsed() > CONNECT_TIMEOUT {
            return Err(ProcessError::ConnectTimeout { missing });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// Poll `node` whenever one of its inputs has something, or its deadline comes, until it is done.
fn drive<N: Node<IpcLink>>(
    node: &mut N,
    ports: &N::Ports,
    link: &IpcLink,
    stop: impl Fn() -> bool,
) -> Result<(), ProcessError>
where
    N::Ports: Connected,
{
    let waiter = link.endpoint().waiter()?;
    let attached = waiter.attach(&ports.waitables())?;
    loop {
        match node.poll(ports)? {
            Poll::Busy => continue,
            Poll::Done => return Ok(()),
            Poll::Idle { wake_at } => {
                if stop() {
                    return Err(ProcessError::Stopped);
                }
                let timeout = wake_at
                    .map_or(IDLE_WAIT, |at| at.saturating_duration_since(Instant::now()))
                    .min(IDLE_WAIT);
                if attached.wait(timeout)? == Wake::Shutdown {
                    return Err(ProcessError::Stopped);
                }
            }
        }
    }
}

fn announce_ready() -> Result<(), ProcessError> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready")
        .and_then(|()| out.flush())
        .map_err(|e| ProcessError::NoGo(format!("cannot tell the runner: {e}")))
}

fn open_and_drive<N: Node<IpcLink>>(
    mut node: N,
    settings: &StageSettings,
    before_start: impl FnOnce() -> Result<(), ProcessError>,
) -> Result<(), ProcessError>
where
    N::Ports: Connected,
{
    let link = IpcLink::open(&settings.namespace, N::NAME, settings.waiting.into())?;
    let ports = node.open(&link)?;
    wait_for_connections(&ports, settings.observers)?;
    announce_ready()?;
    before_start()?;
    drive(&mut node, &ports, &link, || false)
}

/// The stage process `stage`: build the stage from the scenario, connect, run until the run is over.
pub fn run_stage(stage: StageId, settings: &StageSettings) -> Result<(), ProcessError> {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let scenario = &settings.scenario;
    let nothing = || Ok(());
    match stage {
        StageId::Plant => {
            let node = PlantNode::new(
                PlantStage::new(scenario)?,
                settings.clock,
                scenario.discretization.ts,
                scenario.estimator.mu_asm,
            );
            open_and_drive(node, settings, wait_for_go)
        }
        StageId::Publisher => {
            let node = PublisherNode::new(PublisherStage::new(scenario, settings.strategy));
            open_and_drive(node, settings, nothing)
        }
        StageId::Sampler => {
            let node = SamplerNode::new(
                SamplerStage::new(scenario)?,
                settings.clock,
                BatchPlan::of(scenario),
            );
            open_and_drive(node, settings, nothing)
        }
        StageId::Checker => open_and_drive(CheckerNode::new(CheckerStage::new(scenario)?), settings, nothing),
        StageId::Optimizer => {
            let node = OptimizerNode::new(OptimizerStage::new(scenario, settings.strategy)?);
            open_and_drive(node, settings, nothing)
        }
    }
}

fn wait_for_go() -> Result<(), ProcessError> {
    let mut go = String::new();
    std::io::stdin()
        .lock()
        .read_line(&mut go)
        .map_err(|e| ProcessError::NoGo(format!("reading the start signal: {e}")))?;
    if go.trim() == "go" {
        Ok(())
    } else {
        Err(ProcessError::NoGo(format!("read {:?}", go.trim())))
    }
}

/// The runner's recorder: subscribe to the namespace's services (before the stages start), signal through
/// `on_ready`, record until the final state or until `stop` says the run failed, then, once
/// `stages_gone` returns (the stages have exited), read the telemetry still queued.
pub fn record(
    scenario: &Scenario,
    namespace: &Namespace,
    on_ready: impl FnOnce(),
    stop: impl Fn() -> bool,
    stages_gone: impl FnOnce(),
) -> Result<crate::node::Recording, ProcessError> {
    let link = IpcLink::open(namespace, "recorder", transport::WaitMode::Event)?;
    let mut recorder = Recorder::<IpcLink>::new(scenario);
    let ports = recorder.open(&link)?;
    on_ready();
    drive(&mut recorder, &ports, &link, stop)?;
    stages_gone();
    recorder.finish(&ports)?;
    Ok(recorder.into_recording())
}
