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
use transport::{Inbox, IpcError, Namespace, Outbox, RunIdentity, Waitable, Wake, shutdown_requested};

use crate::link::LinkError;
use crate::link::ipc::IpcLink;
use crate::node::{
    CheckerNode, Node, NodeError, OptimizerNode, PlantNode, Poll, PublisherNode, Recorder, SamplerNode,
};
use crate::options::{Clock, Strategy, Waiting};
use crate::scenario::Scenario;
use crate::stages::{
    BatchPlan, CheckerStage, DegradedPolicy, OptimizerStage, PlantStage, PublisherStage, SamplerStage,
    StageError,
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
    /// `--rt`: pinned to a core and SCHED_FIFO where permitted ([`crate::threads::rt_placement`]), and a
    /// bounded spin ([`crate::threads::SPIN_BEFORE_BLOCK`]) before blocking on a wake-up.
    pub rt: bool,
    /// Extra readers of `optimizer/plan` (observers such as the Python example) to wait for.
    pub observers: usize,
    /// The run whose services the stage opens (the runner created them); `None` opens whatever exists or
    /// creates it (a stage started by hand, tests).
    pub run: Option<RunIdentity>,
    /// A stage the supervisor restarted: it does not wait for the start signal and takes up the run from
    /// what the services hold.
    pub restart: bool,
    /// Send one corrupt message on the stage's output service at each of these ticks (fault injection).
    pub corrupt_at: Vec<u64>,
    /// The runner's pid: the stage ends when it is gone.
    pub parent: Option<u32>,
    /// A soak (the plant and the publisher): its seed, length and the episode to take up.
    pub soak: Option<crate::episodes::SoakStage>,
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
    #[error("the runner (pid {0}) is gone")]
    Orphaned(u32),
    #[error("the runner did not say go ({0})")]
    NoGo(String),
    #[error("worker threads: {0}")]
    Threads(String),
    /// The stage could not arrange to hear of its runner's death; it refuses to run rather than outlive
    /// the runner unnoticed.
    #[error("cannot watch for the runner's death: {call} failed: {cause}")]
    ParentWatch {
        call: &'static str,
        cause: std::io::Error,
    },
}

/// Readers a node's services must have, and writers its inputs must have, before it starts.
trait Connected {
    /// The inputs the transport wakes the node for.
    fn waitables(&self) -> Vec<&dyn Waitable>;
    /// What is still missing, if anything.
    fn missing(&self, observers: usize) -> Result<Option<String>, IpcError>;
    /// Hand the history to readers that connected since the last send (a restarted stage): iceoryx2 does
    /// that only from the writer's side, so an idle writer calls this when it wakes.
    fn refresh(&self) -> Result<(), IpcError>;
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
    fn refresh(&self) -> Result<(), IpcError> {
        self.states.update_connections()?;
        self.telemetry.update_connections()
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
    fn refresh(&self) -> Result<(), IpcError> {
        self.scenes.update_connections()?;
        self.telemetry.update_connections()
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
    fn refresh(&self) -> Result<(), IpcError> {
        self.candidates.update_connections()?;
        self.telemetry.update_connections()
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
    fn refresh(&self) -> Result<(), IpcError> {
        self.warm_starts.update_connections()?;
        self.telemetry.update_connections()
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
    fn refresh(&self) -> Result<(), IpcError> {
        self.plans.update_connections()?;
        self.telemetry.update_connections()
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
    fn refresh(&self) -> Result<(), IpcError> {
        Ok(())
    }
}

/// Wait until nothing is missing, polling; an error names what did not connect.
fn wait_for_connections(
    ports: &impl Connected,
    observers: usize,
    parent: Option<u32>,
) -> Result<(), ProcessError> {
    let started = Instant::now();
    while let Some(missing) = ports.missing(observers)? {
        if shutdown_requested() {
            return Err(ProcessError::StoppedWhileConnecting { missing });
        }
        if let Some(pid) = parent
            && parent_gone(pid)
        {
            return Err(ProcessError::Orphaned(pid));
        }
        if started.elapsed() > CONNECT_TIMEOUT {
            return Err(ProcessError::ConnectTimeout { missing });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// How often an idle node hands history to late readers and checks that its runner lives.
const REFRESH_EVERY: Duration = Duration::from_millis(20);

/// Poll `node` whenever one of its inputs has something, or its deadline comes, until it is done. With
/// `spin`, an idle node first polls its inputs for that long before it blocks on a wake-up.
fn drive<N: Node<IpcLink>>(
    node: &mut N,
    ports: &N::Ports,
    link: &IpcLink,
    parent: Option<u32>,
    spin: Option<Duration>,
    stop: impl Fn() -> bool,
) -> Result<(), ProcessError>
where
    N::Ports: Connected,
{
    let waiter = link.endpoint().waiter()?;
    let attached = waiter.attach(&ports.waitables())?;
    let mut refreshed = Instant::now();
    loop {
        match node.poll(ports)? {
            Poll::Busy => continue,
            Poll::Done => return Ok(()),
            Poll::Idle { wake_at } => {
                if stop() {
                    return Err(ProcessError::Stopped);
                }
                if refreshed.elapsed() >= REFRESH_EVERY
                    || PARENT_SIGNALLED.swap(false, std::sync::atomic::Ordering::Relaxed)
                {
                    ports.refresh()?;
                    if let Some(pid) = parent
                        && parent_gone(pid)
                    {
                        return Err(ProcessError::Orphaned(pid));
                    }
                    refreshed = Instant::now();
                }
                let timeout = wake_at
                    .map_or(IDLE_WAIT, |at| at.saturating_duration_since(Instant::now()))
                    .min(REFRESH_EVERY);
                // the bounded spin: the queues polled (a zero-timeout wait) until a message is in, the
                // deadline comes or the spin is over; only then the blocking wait
                if let Some(spin) = spin {
                    let spun = Instant::now();
                    let limit = spin.min(timeout);
                    loop {
                        match attached.wait(Duration::ZERO)? {
                            Wake::Shutdown => return Err(ProcessError::Stopped),
                            Wake::Ready => break,
                            Wake::Timeout if spun.elapsed() >= limit => break,
                            Wake::Timeout => core::hint::spin_loop(),
                        }
                    }
                    if spun.elapsed() < limit || wake_at.is_some_and(|at| Instant::now() >= at) {
                        continue;
                    }
                }
                if attached.wait(timeout.saturating_sub(spin.unwrap_or_default()))? == Wake::Shutdown {
                    return Err(ProcessError::Stopped);
                }
            }
        }
    }
}

/// Whether the process `parent` is no longer this process's parent (it died and the process was
/// re-parented).
fn parent_gone(parent: u32) -> bool {
    // SAFETY: getppid(2) has no preconditions.
    let ppid = unsafe { libc::getppid() };
    u32::try_from(ppid).is_ok_and(|p| p != parent) || ppid <= 0
}

/// The signal the kernel sends a stage when the thread of the runner that started it ends
/// (PR_SET_PDEATHSIG). Not SIGTERM: the kernel sends it at every re-parenting, first to another thread of
/// a dying multi-threaded runner (getppid() still names the runner, whose node still lives) and then to
/// the reaper, and a second SIGTERM kills a stage outright (the termination handler's "second request"),
/// before it could remove the dead runner's node, so the run's services stayed in shared memory. SIGHUP
/// only makes the stage look at its parent when its current wait ends ([`PARENT_SIGNALLED`]); it ends once
/// the runner is really gone, and cleans up.
const PARENT_DEATH_SIGNAL: libc::c_int = libc::SIGHUP;

/// Set by [`PARENT_DEATH_SIGNAL`]: check the parent at the next idle moment (when the current wait, at most
/// [`REFRESH_EVERY`], ends), not only at the next [`REFRESH_EVERY`] round.
static PARENT_SIGNALLED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_parent_signal(_: libc::c_int) {
    PARENT_SIGNALLED.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Ask the kernel to signal this process when its parent dies, and end at once if that has already
/// happened: the stage processes of a run never outlive their runner.
pub fn die_with_parent(parent: u32) -> Result<(), ProcessError> {
    // SAFETY: a zero-initialised, then filled sigaction whose handler only stores to an atomic; prctl(2)
    // with PR_SET_PDEATHSIG and a signal number has no memory effects. The handler is in place before the
    // kernel may send the signal: without it SIGHUP's default action would end the stage before it could
    // clean up, so a failed sigaction must stop the stage before prctl is called.
    let installed = unsafe {
        let mut action: libc::sigaction = core::mem::zeroed();
        action.sa_sigaction = on_parent_signal as *const () as libc::sighandler_t;
        libc::sigemptyset(&mut action.sa_mask);
        action.sa_flags = libc::SA_RESTART;
        libc::sigaction(PARENT_DEATH_SIGNAL, &action, core::ptr::null_mut())
    };
    if installed != 0 {
        return Err(ProcessError::ParentWatch {
            call: "sigaction(SIGHUP)",
            cause: std::io::Error::last_os_error(),
        });
    }
    // SAFETY: see above.
    let asked = unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            PARENT_DEATH_SIGNAL as libc::c_ulong,
            0,
            0,
            0,
        )
    };
    if asked != 0 {
        return Err(ProcessError::ParentWatch {
            call: "prctl(PR_SET_PDEATHSIG)",
            cause: std::io::Error::last_os_error(),
        });
    }
    if parent_gone(parent) {
        return Err(ProcessError::Orphaned(parent));
    }
    Ok(())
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
    let link = match &settings.run {
        Some(run) => IpcLink::open_for_run(&settings.namespace, N::NAME, settings.waiting.into(), run)?,
        None => IpcLink::open(&settings.namespace, N::NAME, settings.waiting.into())?,
    };
    let spin = match settings.rt.then(crate::threads::spin_before_block) {
        Some(None) => {
            return Err(ProcessError::Threads(
                "SAARTI_RT_SPIN_US is not a number of microseconds".into(),
            ));
        }
        Some(spin) => spin,
        None => None,
    };
    let ports = node.open(&link)?;
    let result = wait_for_connections(&ports, settings.observers, settings.parent)
        .and_then(|()| announce_ready())
        .and_then(|()| if settings.restart { Ok(()) } else { before_start() })
        .and_then(|()| drive(&mut node, &ports, &link, settings.parent, spin, || false));
    // The runner died without cleaning up: its node's resources go with the last of its stages. Found
    // while idle or connecting (orphaned; looked at when the current wait ends once the kernel signals the
    // parent's death), or after an end for another reason (the plant's start signal cut off, a signal)
    // that came with the runner's death.
    if matches!(result, Err(ProcessError::Orphaned(_))) || settings.parent.is_some_and(parent_gone) {
        drop(ports);
        drop(link);
        let _ = transport::cleanup_dead_nodes();
    }
    result
}

/// The stage process `stage`: build the stage from the scenario, connect, run until the run is over. The
/// sampler and the checker run on a worker of their own rayon pool, sized by
/// [`crate::threads::stage_threads`] (or `SAARTI_SAMPLER_THREADS` / `SAARTI_CHECKER_THREADS`, to measure
/// other choices); the other stages make no parallel calls and run on the main thread.
pub fn run_stage(stage: StageId, settings: &StageSettings) -> Result<(), ProcessError> {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let cores = crate::threads::machine_cores();
    let placement = settings.rt.then(|| crate::threads::rt_placement(stage, cores));
    let variable = match stage {
        StageId::Sampler => "SAARTI_SAMPLER_THREADS",
        StageId::Checker => "SAARTI_CHECKER_THREADS",
        _ => {
            if let Some((core, priority)) = placement {
                crate::threads::make_realtime(stage.name(), core, priority);
            }
            return run_stage_here(stage, settings);
        }
    };
    let threads = match std::env::var(variable) {
        Ok(text) => text.parse::<usize>().ok().filter(|&n| n >= 1).ok_or_else(|| {
            ProcessError::Threads(format!("{variable}={text:?} is not a thread count >= 1"))
        })?,
        Err(_) => crate::threads::stage_threads(stage, cores),
    };
    let pool = crate::threads::build_pool_rt(stage.name(), threads, placement)
        .map_err(|e| ProcessError::Threads(format!("cannot start {threads} threads: {e}")))?;
    pool.install(|| run_stage_here(stage, settings))
}

fn run_stage_here(stage: StageId, settings: &StageSettings) -> Result<(), ProcessError> {
    let scenario = &settings.scenario;
    let nothing = || Ok(());
    let corrupt_at = || crate::fault::CorruptTicks::new(settings.corrupt_at.iter().copied());
    match stage {
        StageId::Plant => {
            let mut plant = PlantStage::new(scenario)?;
            if let Some(soak) = settings.soak {
                plant = plant.with_soak(crate::episodes::Episodes::new(scenario, soak.seed), soak.ticks);
            }
            let node = PlantNode::new(
                plant,
                DegradedPolicy::new(scenario),
                settings.clock,
                scenario.discretization.ts,
            )
            .with_corruption_at(corrupt_at());
            open_and_drive(node, settings, wait_for_go)
        }
        StageId::Publisher => {
            let mut publisher = PublisherStage::new(scenario, settings.strategy);
            if let Some(soak) = settings.soak {
                let episodes = crate::episodes::Episodes::new(scenario, soak.seed);
                publisher = publisher.with_soak(episodes, settings.strategy, soak.episode, soak.start_tick);
            }
            let node = PublisherNode::new(publisher).with_corruption_at(corrupt_at());
            open_and_drive(node, settings, nothing)
        }
        StageId::Sampler => {
            let node = SamplerNode::new(
                SamplerStage::new(scenario)?,
                settings.clock,
                BatchPlan::of(scenario),
            )
            .with_corruption_at(corrupt_at());
            open_and_drive(node, settings, nothing)
        }
        StageId::Checker => {
            let node = CheckerNode::new(CheckerStage::new(scenario)?).with_corruption_at(corrupt_at());
            open_and_drive(node, settings, nothing)
        }
        StageId::Optimizer => {
            let node = OptimizerNode::new(OptimizerStage::new(scenario, settings.strategy)?)
                .with_corruption_at(corrupt_at());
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

/// What the runner's recorder recorded, and why it stopped early if it did (a full reader queue, a write
/// error of the sink, the runner's stop): the records before it are kept either way.
pub struct Recorded {
    pub recording: crate::node::Recording,
    pub failure: Option<ProcessError>,
}

/// The runner's recorder: subscribe to the run's services (before the stages start), signal through
/// `on_ready`, record until the final state or until `stop` says the run is over, then, once `stages_gone`
/// returns (the stages have exited; it is told whether the recording failed), read the telemetry still
/// queued.
pub fn record(
    recorder: Recorder<IpcLink>,
    namespace: &Namespace,
    run: &RunIdentity,
    on_ready: impl FnOnce(),
    stop: impl Fn() -> bool,
    stages_gone: impl FnOnce(bool),
) -> Result<Recorded, ProcessError> {
    let link = IpcLink::open_for_run(namespace, "recorder", transport::WaitMode::Event, run)?;
    let mut recorder = recorder;
    let ports = recorder.open(&link)?;
    on_ready();
    let failure = drive(&mut recorder, &ports, &link, None, None, stop).err();
    stages_gone(failure.is_some());
    let failure = match recorder.finish(&ports) {
        Ok(()) => failure,
        Err(e) => failure.or(Some(e.into())),
    };
    Ok(Recorded {
        recording: recorder.into_recording(),
        failure,
    })
}
