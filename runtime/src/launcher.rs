//! `--mode ipc`: the runner. It creates every service of the run (with the run's id, so no stale or foreign
//! service is mistaken for one of its own, and of two runs started at once in one namespace exactly one gets
//! them), starts its recorder thread and the five stage processes from the same build, waits until every
//! service is connected, runs the scenario and supervises the stages (DESIGN section 12): a dead or stalled
//! stage is detected within two ticks and named; by default any stage but the plant is restarted and the
//! pipeline resumes, with `--on-failure stop` the run ends. Faults are injected here too (`--inject`). A
//! SIGINT or SIGTERM to the runner stops the run cleanly. Whatever the end, every tick recorded so far is
//! kept, and nothing of the namespace remains.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use msg::StageId;
use transport::{
    BatchConfig, Endpoint, IpcError, Namespace, RunIdentity, WaitMode, cleanup_dead_nodes, list_services,
    monotonic_ns, shutdown_requested, shutdown_signal,
};

use crate::fault::{Fault, FaultKind};
use crate::link::ipc::IpcLink;
use crate::node::{Recorder, Recording};
use crate::options::{Clock, OnFailure, RunOptions, Waiting};
use crate::process::{CONNECT_TIMEOUT, ProcessError, Recorded};
use crate::progress::Progress;
use crate::record::RecordSink;
use crate::scenario::Scenario;
use crate::stages::BatchPlan;
use crate::summary::{End, Ending, FaultReport};

/// How long the children get to finish after the run (they stop by themselves on the final state).
const STOP_TIMEOUT: Duration = Duration::from_secs(10);

/// The recorder thread's state, as the supervisor sees it.
const RECORDING: u8 = 0;
const RECORDED: u8 = 1;
const RECORDER_FAILED: u8 = 2;

/// How often the supervisor looks at the stages.
const SUPERVISE_EVERY: Duration = Duration::from_millis(2);

/// A stage the kernel has stopped (SIGSTOP: /proc state `T`) is stalled once it has made no progress for this
/// many ticks of wall time (DESIGN section 12: a stalled stage is detected within two ticks). A stopped
/// process is exact evidence of a stall, so no floor applies to it, whatever the tick.
const STALL_TICKS: f64 = 2.0;

/// A stage that is running but makes no progress (only slow, or hung) counts as stalled only after
/// [`STALL_TICKS`] ticks and at least this long, s: at short ticks (Ts = 0.01 s) two ticks are shorter than a
/// slow tick of a loaded machine (cycle p99 14 ms idle, over 20 ms with other work on the 2 cores,
/// docs/PERFORMANCE.md), and restarting a stage that is only slow costs far more ticks than waiting for it.
const STALL_MIN_S: f64 = 0.1;

/// How long a running realtime stage may be quiet and behind before it counts as hung, s (the plant ticks on
/// in realtime, so a slow chain goes quiet too; restarting slow stages at 0.1 s started restart storms on
/// the loaded 2-core machine, docs/RELIABILITY.md).
const HANG_S: f64 = 1.0;

/// Whether the kernel has stopped process `pid` (state `T`, e.g. SIGSTOP; `t`, traced).
fn process_stopped(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        stat.rsplit_once(')')
            .and_then(|(_, rest)| rest.trim_start().chars().next())
            .is_some_and(|state| state == 'T' || state == 't')
    })
}

/// How long a stage the kernel has stopped may go without progress before it counts as stalled, ns: two
/// ticks.
fn stopped_limit_ns(ts: f64) -> u64 {
    (STALL_TICKS * ts * 1e9) as u64
}

/// How long a running stage may go without progress before it counts as stalled, ns: two ticks, but at least
/// [`STALL_MIN_S`] (in realtime it must also be quiet for [`HANG_S`]).
fn running_limit_ns(ts: f64) -> u64 {
    ((STALL_TICKS * ts).max(STALL_MIN_S) * 1e9) as u64
}

/// Why the multi-process pipeline could not start.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("namespace in use: {0}")]
    NamespaceInUse(IpcError),
    #[error("cannot find the `{stage}` binary in {dir} (build the whole workspace: cargo build --release)")]
    MissingBinary { stage: StageId, dir: String },
    #[error("{what}: {source}")]
    Io { what: String, source: std::io::Error },
    #[error("child `{stage}` exited with {status} before the run started; stopped the others")]
    ChildFailed { stage: StageId, status: ExitStatus },
    #[error("the stages did not connect within {} s", CONNECT_TIMEOUT.as_secs() + 5)]
    ConnectTimeout,
    #[error(
        "/dev/shm has {free} B free, the pipeline's services need {needed} B (DESIGN section 9: every publisher \
         preallocates its segment); free some or enlarge /dev/shm"
    )]
    SharedMemory { free: u64, needed: u64 },
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("recorder: {0}")]
    Recorder(Box<ProcessError>),
}

fn io_error(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> PipelineError {
    let what = what.into();
    move |source| PipelineError::Io { what, source }
}

/// Where the stage binaries are: beside the running executable (target/<profile>/), or `SAARTI_BIN_DIR`.
pub fn binary_dir() -> Result<PathBuf, PipelineError> {
    if let Some(dir) = std::env::var_os("SAARTI_BIN_DIR") {
        return Ok(PathBuf::from(dir));
    }
    let exe = std::env::current_exe().map_err(io_error("cannot locate this executable"))?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    // test binaries live in target/<profile>/deps
    if dir.ends_with("deps") {
        return Ok(dir.parent().unwrap_or(dir).to_path_buf());
    }
    Ok(dir.to_path_buf())
}

/// Bytes free in /dev/shm (statvfs), if it can be read.
pub fn shm_free_bytes() -> Option<u64> {
    let path = c"/dev/shm";
    // SAFETY: a zeroed statvfs is a valid out-parameter; the path is a NUL-terminated C string.
    let mut stats: libc::statvfs = unsafe { core::mem::zeroed() };
    // SAFETY: as above.
    if unsafe { libc::statvfs(path.as_ptr(), &mut stats) } != 0 {
        return None;
    }
    Some(stats.f_bavail as u64 * stats.f_frsize as u64)
}

fn signal(pid: u32, signal: libc::c_int) {
    if let Ok(pid) = libc::pid_t::try_from(pid) {
        // SAFETY: kill(2) on a child of this process that has not been reaped yet (the callers hold its
        // `Child` and have not waited for it), so its pid cannot have been reused.
        unsafe {
            libc::kill(pid, signal);
        }
    }
}

/// How the runner starts a stage process.
struct Launch<'a> {
    bin_dir: PathBuf,
    scenario_path: &'a Path,
    options: &'a RunOptions,
    run: &'a RunIdentity,
    ready: mpsc::Sender<StageId>,
}

impl Launch<'_> {
    /// Start `stage`; `corrupt_at`: the ticks at which it is to send a corrupt message (fault injection).
    fn spawn(&self, stage: StageId, restart: bool, corrupt_at: &[u64]) -> Result<Child, PipelineError> {
        let path = self.bin_dir.join(stage.name());
        if !path.exists() {
            return Err(PipelineError::MissingBinary {
                stage,
                dir: self.bin_dir.display().to_string(),
            });
        }
        let options = self.options;
        let mut command = Command::new(&path);
        command
            .arg("--scenario")
            .arg(self.scenario_path)
            .arg("--strategy")
            .arg(options.strategy.name())
            .arg("--namespace")
            .arg(options.namespace.as_str())
            .arg("--clock")
            .arg(options.clock.name())
            .arg("--observers")
            .arg(options.observers.to_string())
            .arg("--run-id")
            .arg(self.run.run_id())
            .arg("--parent-pid")
            .arg(std::process::id().to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if options.waiting == Waiting::Spin {
            command.arg("--spin");
        }
        if options.rt {
            command.arg("--rt");
        }
        if restart {
            command.arg("--restart");
        }
        // a soak's plant and publisher know the episodes' draws; a restarted publisher takes up the newest
        if let Some(soak) = &options.soak
            && matches!(stage, StageId::Plant | StageId::Publisher)
        {
            command.arg("--soak").arg(format!("{}:{}", soak.seed, soak.ticks));
            if restart {
                let (episode, start) = soak.tracker.current();
                command.arg("--episode").arg(format!("{episode}@{start}"));
            }
        }
        // a corrupt-message fault is the stage's own to inject
        if !corrupt_at.is_empty() {
            let ticks: Vec<String> = corrupt_at.iter().map(u64::to_string).collect();
            command.arg("--corrupt-at").arg(ticks.join(","));
        }
        let mut child = command
            .spawn()
            .map_err(io_error(format!("cannot start `{stage}`")))?;
        if let Some(stdout) = child.stdout.take() {
            let tx = self.ready.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(stdout).lines() {
                    match line {
                        Ok(l) if l.trim() == "ready" => {
                            let _ = tx.send(stage);
                        }
                        Ok(_) => {}
                        Err(_) => break,
                    }
                }
            });
        }
        Ok(child)
    }
}

/// The stage processes; dropping it stops whatever still runs.
struct Children {
    children: Vec<(StageId, Option<Child>)>,
}

impl Children {
    fn child(&mut self, stage: StageId) -> Option<&mut Child> {
        self.children
            .iter_mut()
            .find(|(s, _)| *s == stage)
            .and_then(|(_, c)| c.as_mut())
    }

    fn pid(&mut self, stage: StageId) -> Option<u32> {
        self.child(stage).map(|c| c.id())
    }

    /// The exit status of `stage`, if it has exited (reaped).
    fn exited(&mut self, stage: StageId) -> Option<ExitStatus> {
        self.child(stage).and_then(|c| c.try_wait().ok().flatten())
    }

    fn replace(&mut self, stage: StageId, child: Child) {
        if let Some(slot) = self.children.iter_mut().find(|(s, _)| *s == stage) {
            slot.1 = Some(child);
        }
    }

    /// SIGKILL `stage` (a stopped process too) and reap it.
    fn kill(&mut self, stage: StageId) {
        if let Some(child) = self.child(stage) {
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    fn stop_all(&mut self) {
        for (_, child) in &mut self.children {
            if let Some(child) = child
                && matches!(child.try_wait(), Ok(None))
            {
                // SIGCONT first, so a stalled stage can take the SIGTERM; then it shuts down cleanly
                signal(child.id(), libc::SIGCONT);
                signal(child.id(), libc::SIGTERM);
            }
        }
        let deadline = Instant::now() + Duration::from_secs(2);
        for (_, child) in &mut self.children {
            let Some(child) = child else { continue };
            while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(5));
            }
            if matches!(child.try_wait(), Ok(None)) {
                let _ = child.kill();
            }
            let _ = child.wait();
        }
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.stop_all();
    }
}

/// A temporary folder removed on drop.
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A fault of the run and what became of it.
struct Injection {
    fault: Fault,
    report: FaultReport,
    injected: bool,
    /// For a stall: when to send SIGCONT (unless the stage was restarted first).
    resume_at: Option<Instant>,
    /// When the signal was sent, CLOCK_MONOTONIC ns.
    injected_ns: u64,
}

impl Injection {
    /// The supervisor noticed the fault at `tick` (the newest state it had seen), now.
    fn detected(&mut self, tick: u64) {
        self.report.detected_tick = Some(tick);
        self.report.detection_us = Some(monotonic_ns().saturating_sub(self.injected_ns) / 1000);
    }
}

/// What the runner's recorder thread hands back.
type RecorderResult = Result<Recorded, ProcessError>;

/// What a multi-process run produced: every tick recorded, and how it went.
pub struct PipelineRun {
    pub recording: Recording,
    pub ending: Ending,
}

/// Run the scenario across processes; `sink` receives every record as soon as it is complete.
pub fn run_pipeline(
    scenario: &Scenario,
    options: &RunOptions,
    sink: Option<Box<dyn RecordSink>>,
) -> Result<PipelineRun, PipelineError> {
    let namespace = &options.namespace;
    transport::install_termination_handler();
    let cleanup = cleanup_dead_nodes()?;
    if cleanup.removed > 0 {
        tracing::info!(
            removed = cleanup.removed,
            "removed the resources of dead iceoryx2 nodes"
        );
    }
    let batches = BatchPlan::of(scenario);
    let batch = BatchConfig::new(batches.per_batch);
    let needed = transport::pipeline_memory(batch) as u64;
    if let Some(free) = shm_free_bytes()
        && free < needed
    {
        return Err(PipelineError::SharedMemory { free, needed });
    }

    // The runner owns the run's services: create them all first (of two runs in one namespace, the one that
    // creates them runs), then the recorder subscribes, then the stages open them.
    let run = RunIdentity::random();
    let (runner, _) = Endpoint::open(namespace, "runner", WaitMode::Event)?;
    let _services = runner.create_run_services(&run, batch).map_err(|e| match e {
        e @ IpcError::NamespaceInUse { .. } => PipelineError::NamespaceInUse(e),
        e => PipelineError::Ipc(e),
    })?;
    tracing::info!(namespace = %namespace, run = %run, "created the run's services");

    // one folder per run; the namespace may hold `/`, which must not nest folders
    let folder = format!(
        "saarti-{}-{}",
        namespace.as_str().replace('/', "_"),
        std::process::id()
    );
    let dir = TempDir(std::env::temp_dir().join(folder));
    std::fs::create_dir_all(&dir.0).map_err(io_error(format!("cannot create {}", dir.0.display())))?;
    let scenario_path = dir.0.join("scenario.toml");
    let text = toml::to_string(scenario).map_err(|e| PipelineError::Io {
        what: "cannot write the scenario".into(),
        source: std::io::Error::other(e),
    })?;
    std::fs::write(&scenario_path, text).map_err(io_error("cannot write the scenario"))?;

    let progress = Arc::new(Progress::new());
    let stop_recorder = Arc::new(AtomicBool::new(false));
    // set by the recorder thread when it has recorded the final state (RECORDED) or failed (RECORDER_FAILED),
    // before it waits for the stages to exit and reads their last telemetry
    let recorder_done = Arc::new(AtomicU8::new(RECORDING));
    let (recorder_ready_tx, recorder_ready_rx) = mpsc::channel::<()>();
    let (gone_tx, gone_rx) = mpsc::channel::<()>();
    let (result_tx, result_rx) = mpsc::channel::<RecorderResult>();
    let recorder_thread = {
        let mut recorder = Recorder::<IpcLink>::new(scenario).with_progress(Arc::clone(&progress));
        if let Some(sink) = sink {
            recorder = recorder.with_sink(sink);
        }
        if let Some(soak) = &options.soak {
            recorder = recorder
                .streaming()
                .with_episodes(crate::episodes::Episodes::new(scenario, soak.seed));
        }
        let namespace = namespace.clone();
        let run = run.clone();
        let stop = Arc::clone(&stop_recorder);
        let done = Arc::clone(&recorder_done);
        std::thread::spawn(move || {
            let result = crate::process::record(
                recorder,
                &namespace,
                &run,
                || {
                    let _ = recorder_ready_tx.send(());
                },
                || stop.load(Ordering::Relaxed),
                |failed| {
                    done.store(if failed { RECORDER_FAILED } else { RECORDED }, Ordering::Release);
                    let _ = gone_rx.recv();
                },
            );
            let _ = result_tx.send(result);
        })
    };
    if recorder_ready_rx.recv_timeout(CONNECT_TIMEOUT).is_err() {
        return Err(match result_rx.try_recv() {
            Ok(Err(e)) => PipelineError::Recorder(Box::new(e)),
            _ => PipelineError::ConnectTimeout,
        });
    }

    let (ready_tx, ready_rx) = mpsc::channel::<StageId>();
    let launch = Launch {
        bin_dir: binary_dir()?,
        scenario_path: &scenario_path,
        options,
        run: &run,
        ready: ready_tx,
    };
    let mut children = Children { children: Vec::new() };
    let started = (|| {
        for stage in StageId::ALL {
            let corrupt_at: Vec<u64> = options
                .faults
                .iter()
                .filter(|f| f.kind == FaultKind::Corrupt && f.stage == stage)
                .map(|f| f.tick(scenario.discretization.ts))
                .collect();
            let child = launch.spawn(stage, false, &corrupt_at)?;
            children.children.push((stage, Some(child)));
        }
        // Start-up barrier: every stage has its services connected; before the run every exit is a failure.
        let mut ready = 0;
        let begun = Instant::now();
        while ready < StageId::ALL.len() {
            if ready_rx.recv_timeout(Duration::from_millis(20)).is_ok() {
                ready += 1;
            }
            for stage in StageId::ALL {
                if let Some(status) = children.exited(stage) {
                    return Err(PipelineError::ChildFailed { stage, status });
                }
            }
            if begun.elapsed() > CONNECT_TIMEOUT + Duration::from_secs(5) {
                return Err(PipelineError::ConnectTimeout);
            }
            if shutdown_requested() {
                return Err(PipelineError::Io {
                    what: "stopped by a signal while the stages connected".into(),
                    source: std::io::Error::from(std::io::ErrorKind::Interrupted),
                });
            }
        }
        tracing::info!(namespace = %namespace, "pipeline connected; running");
        children
            .child(StageId::Plant)
            .and_then(|plant| plant.stdin.as_mut())
            .ok_or_else(|| PipelineError::Io {
                what: "the plant has no stdin".into(),
                source: std::io::Error::other("closed"),
            })?
            .write_all(b"go\n")
            .map_err(io_error("cannot start the plant"))
    })();
    if let Err(e) = started {
        stop_recorder.store(true, Ordering::Relaxed);
        children.stop_all();
        drop(gone_tx);
        let _ = recorder_thread.join();
        return Err(e);
    }

    let mut supervisor = Supervisor {
        options,
        ts: scenario.discretization.ts,
        progress: &progress,
        injections: options
            .faults
            .iter()
            .map(|&fault| Injection {
                fault,
                report: FaultReport {
                    kind: fault.kind.name().into(),
                    stage: fault.stage.name().into(),
                    at_tick: fault.tick(scenario.discretization.ts),
                    detected_tick: None,
                    detection_us: None,
                    recovered_tick: None,
                },
                injected: false,
                resume_at: None,
                injected_ns: 0,
            })
            .collect(),
        restarts: 0,
        refusals_seen: 0,
        started_ns: monotonic_ns(),
        down: Vec::new(),
    };
    let mut recorded: Option<RecorderResult> = None;
    let abort = supervisor.supervise(&mut children, &launch, &result_rx, &recorder_done, &mut recorded);

    // The run is over (or aborted): the stages stop by themselves on the final state; stop the rest.
    if abort.is_some() {
        stop_recorder.store(true, Ordering::Relaxed);
        children.stop_all();
    } else {
        let deadline = Instant::now() + STOP_TIMEOUT;
        while StageId::ALL
            .iter()
            .any(|s| children.exited(*s).is_none() && children.pid(*s).is_some())
            && Instant::now() < deadline
        {
            std::thread::sleep(Duration::from_millis(5));
        }
        children.stop_all();
    }
    let _ = gone_tx.send(());
    let recorded = match recorded {
        Some(r) => r,
        None => result_rx.recv().unwrap_or(Err(ProcessError::Stopped)),
    };
    let _ = recorder_thread.join();
    drop(children);
    let Recorded { recording, failure } = recorded.map_err(|e| PipelineError::Recorder(Box::new(e)))?;
    let abort = abort.or_else(|| {
        failure.and_then(|f| match f {
            // the runner stopped the recorder: it was aborted already
            ProcessError::Stopped => None,
            f => Some((End::Failed, format!("recorder: {f}"))),
        })
    });
    let signal = shutdown_signal();
    let ending = Ending {
        abort,
        signal: signal.filter(|_| supervisor.interrupted()),
        faults: supervisor.injections.into_iter().map(|i| i.report).collect(),
        restarts: supervisor.restarts,
    };
    drop(_services);
    drop(runner);
    report_leftovers(namespace)?;
    Ok(PipelineRun { recording, ending })
}

/// The supervisor's view of the stages during the run.
struct Supervisor<'a> {
    options: &'a RunOptions,
    ts: f64,
    progress: &'a Progress,
    injections: Vec<Injection>,
    restarts: u32,
    /// Messages the stages had refused at the last look (each corrupt fault takes the first new ones).
    refusals_seen: u64,
    /// When supervision began, CLOCK_MONOTONIC ns (a stage that has not reported yet counts from here).
    started_ns: u64,
    /// Stages down and restarted, waiting to work again: (stage, fault report index or none, tick it went
    /// down at).
    down: Vec<(StageId, Option<usize>, u64)>,
}

impl Supervisor<'_> {
    fn interrupted(&self) -> bool {
        shutdown_requested()
    }

    /// Watch the run until it ends; `Some((end, why))` when it ended early.
    fn supervise(
        &mut self,
        children: &mut Children,
        launch: &Launch<'_>,
        results: &mpsc::Receiver<RecorderResult>,
        recorder_done: &AtomicU8,
        recorded: &mut Option<RecorderResult>,
    ) -> Option<(End, String)> {
        loop {
            std::thread::sleep(SUPERVISE_EVERY);
            if shutdown_requested() {
                let why = match shutdown_signal() {
                    Some(libc::SIGINT) => "SIGINT",
                    Some(libc::SIGTERM) => "SIGTERM",
                    _ => "a stop request",
                };
                return Some((End::Interrupted, format!("stopped by {why}")));
            }
            if let Ok(result) = results.try_recv() {
                // the recorder is done: the run is over (its final state recorded), or it failed
                let failed = match &result {
                    Ok(Recorded { failure: Some(f), .. }) => Some(format!("recorder: {f}")),
                    Err(e) => Some(format!("recorder: {e}")),
                    Ok(_) => None,
                };
                *recorded = Some(result);
                return failed.map(|why| (End::Failed, why));
            }
            let tick = self.progress.newest_state().unwrap_or(0);
            self.inject(children, tick);
            if let Some(status) = children.exited(StageId::Plant) {
                if !status.success() {
                    return Some((End::Failed, format!("the plant exited with {status}")));
                }
                // the plant published the final state: the run is over once the recorder has it
                if recorder_done.load(Ordering::Acquire) == RECORDED {
                    return None;
                }
            }
            if recorder_done.load(Ordering::Acquire) == RECORDER_FAILED {
                // its result, after the stages are gone, says why
                return Some((End::Failed, "the recorder failed".into()));
            }
            for stage in [
                StageId::Publisher,
                StageId::Sampler,
                StageId::Checker,
                StageId::Optimizer,
            ] {
                // a stage exits successfully only on the run's final state; any other exit is a death
                let dead = children
                    .exited(stage)
                    .filter(|s| !s.success())
                    .map(|s| format!("exited with {s}"));
                let finished = children.exited(stage).is_some_and(|s| s.success());
                let stalled = dead.is_none() && !finished && self.stalled(stage, children.pid(stage));
                let Some(why) = dead.or_else(|| stalled.then(|| "stalled".to_string())) else {
                    continue;
                };
                tracing::warn!(%stage, tick, "{stage} {why}");
                let report = self.note_detected(stage, tick);
                if self.options.on_failure == OnFailure::Stop {
                    return Some((End::Failed, format!("{stage} {why} at tick {tick}")));
                }
                children.kill(stage);
                for i in &mut self.injections {
                    if i.fault.stage == stage {
                        i.resume_at = None;
                    }
                }
                // the corrupt messages it has yet to send (one not noticed yet may have gone out: then a
                // reader refuses a second one)
                let corrupt_at: Vec<u64> = self
                    .injections
                    .iter()
                    .filter(|i| {
                        i.fault.kind == FaultKind::Corrupt
                            && i.fault.stage == stage
                            && i.report.detected_tick.is_none()
                    })
                    .map(|i| i.report.at_tick)
                    .collect();
                match launch.spawn(stage, true, &corrupt_at) {
                    Ok(child) => children.replace(stage, child),
                    Err(e) => return Some((End::Failed, format!("cannot restart {stage}: {e}"))),
                }
                self.restarts += 1;
                self.progress.restarted(stage);
                self.down.retain(|(s, ..)| *s != stage);
                self.down.push((stage, report, tick));
            }
            self.note_recovered();
            self.plant_stall(tick, children.pid(StageId::Plant));
        }
    }

    /// Inject the faults whose time has come; resume stalled stages whose stall is over.
    fn inject(&mut self, children: &mut Children, tick: u64) {
        for (index, i) in self.injections.iter_mut().enumerate() {
            if let Some(at) = i.resume_at
                && Instant::now() >= at
            {
                if let Some(pid) = children.pid(i.fault.stage) {
                    signal(pid, libc::SIGCONT);
                }
                i.resume_at = None;
                // a stall that ended before it was noticed (the stages before it were behind too): it has
                // recovered once the stage works on a tick again
                if i.report.detected_tick.is_none() {
                    self.down.retain(|(s, ..)| *s != i.fault.stage);
                    self.down.push((i.fault.stage, Some(index), tick));
                }
            }
            if i.injected || i.fault.kind == FaultKind::Corrupt || tick < i.report.at_tick {
                continue;
            }
            let Some(pid) = children.pid(i.fault.stage) else {
                continue;
            };
            i.injected = true;
            i.report.at_tick = tick;
            i.injected_ns = monotonic_ns();
            tracing::warn!(fault = %i.fault, tick, "injecting");
            match i.fault.kind {
                FaultKind::Kill => signal(pid, libc::SIGKILL),
                FaultKind::Term => signal(pid, libc::SIGTERM),
                FaultKind::Stall => {
                    signal(pid, libc::SIGSTOP);
                    i.resume_at = Some(Instant::now() + Duration::from_secs_f64(i.fault.duration));
                }
                FaultKind::Corrupt => {}
            }
        }
        // A corrupt message is noticed when a reader refuses it: new refusals go to the earliest corrupt fault
        // due and not noticed yet (its stage sends it on the first tick at or after its own: the supervisor may
        // see the refusal a poll before the state of that tick), and are otherwise the readers' second
        // refusals of one already noticed (several stages read most services).
        let refused = self.progress.refused_total();
        if refused > self.refusals_seen {
            self.refusals_seen = refused;
            if let Some(i) = self.injections.iter_mut().find(|i| {
                i.fault.kind == FaultKind::Corrupt
                    && i.report.detected_tick.is_none()
                    && tick + 1 >= i.report.at_tick
            }) {
                let at = tick.max(i.report.at_tick);
                i.injected = true;
                i.report.detected_tick = Some(at);
                i.report.recovered_tick = Some(at);
            }
        }
    }

    /// Whether `stage` (process `pid`) is stalled: behind the newest state with nothing reported for two ticks
    /// of wall time while the kernel has stopped it ([`stopped_limit_ns`]); running, holding the others up for
    /// [`running_limit_ns`] while no stage before it does (the first such stage in pipeline order is the one
    /// holding the others up), and in realtime for [`HANG_S`] too.
    fn stalled(&self, stage: StageId, pid: Option<u32>) -> bool {
        let Some(newest) = self.progress.newest_state() else {
            return false;
        };
        if self.down.iter().any(|(s, ..)| *s == stage) {
            // restarted, still connecting: give it the connect timeout
            return false;
        }
        if self.progress.run_over() {
            // the stages end on the final state without reporting it; one slow to exit is not stalled
            return false;
        }
        let now = monotonic_ns();
        let behind = |s: StageId| self.progress.stage_tick(s).is_none_or(|(t, _)| t < newest);
        let reported_at = |s: StageId| self.progress.active_at_ns(s);
        let behind_since = |s: StageId, since: u64| -> u64 {
            if behind(s) {
                now.saturating_sub(since.max(self.started_ns))
            } else {
                0
            }
        };
        // a process the kernel has stopped makes no progress whatever the others do: behind and nothing
        // reported for two ticks, in either clock, no floor (/proc is read only once that holds)
        if behind_since(stage, reported_at(stage)) >= stopped_limit_ns(self.ts)
            && pid.is_some_and(process_stopped)
        {
            return true;
        }
        // How long a running stage has been holding the others up. In realtime the plant ticks on whatever
        // happens, so the newest state is always fresh and what ages is the stage's own last report. In
        // lockstep the plant waits for the plan, so a stage holds the others up from the newest state or the
        // last report of the stages before it, whichever came later (a stage after a restarted one waited for
        // that one, not for itself).
        let quiet_for = |s: StageId| -> u64 {
            let since = match self.options.clock {
                Clock::Realtime => reported_at(s),
                Clock::Lockstep => StageId::ALL
                    .iter()
                    .take_while(|u| **u != s)
                    .filter(|u| **u != StageId::Plant)
                    .map(|u| reported_at(*u))
                    .fold(self.progress.newest_state_at_ns(), u64::max),
            };
            behind_since(s, since)
        };
        let quiet = quiet_for(stage);
        let limit_ns = running_limit_ns(self.ts);
        if quiet < limit_ns {
            return false;
        }
        let upstream_quiet = StageId::ALL
            .iter()
            .take_while(|s| **s != stage)
            .filter(|s| **s != StageId::Plant)
            .any(|s| quiet_for(*s) >= limit_ns);
        if upstream_quiet {
            return false;
        }
        // A realtime stage that is only slow also goes quiet: one whose chain takes longer than a tick finds its
        // inputs overtaken and skips the tick. A running one must be quiet for HANG_S to count as hung.
        self.options.clock == Clock::Lockstep || quiet >= (HANG_S * 1e9) as u64
    }

    /// A stalled plant cannot be restarted: note it (the run goes on when it resumes). The plant is stalled
    /// when no newer state has come for two ticks and the kernel has stopped it (process `pid`), or, running,
    /// for [`running_limit_ns`] with every stage caught up with its newest state.
    fn plant_stall(&mut self, tick: u64, pid: Option<u32>) {
        let waited_ns = monotonic_ns().saturating_sub(self.progress.newest_state_at_ns());
        let caught_up = StageId::ALL[1..]
            .iter()
            .all(|s| self.progress.stage_tick(*s).is_some_and(|(t, _)| t >= tick));
        // a stopped plant publishes nothing whatever the stages do; a running one counts only once they have
        // caught up (until then it is waiting for their plan)
        let plant_waiting = self.progress.newest_state().is_some()
            && ((caught_up && waited_ns > running_limit_ns(self.ts))
                || (waited_ns >= stopped_limit_ns(self.ts) && pid.is_some_and(process_stopped)));
        if plant_waiting {
            for i in &mut self.injections {
                if i.fault.stage == StageId::Plant && i.injected && i.report.detected_tick.is_none() {
                    tracing::warn!(stage = %StageId::Plant, tick, "plant stalled; waiting for it");
                    i.detected(tick);
                }
            }
        }
        for i in &mut self.injections {
            if i.fault.stage == StageId::Plant
                && i.report.detected_tick.is_some()
                && i.report.recovered_tick.is_none()
                && tick > i.report.at_tick
                && !plant_waiting
            {
                i.report.recovered_tick = Some(tick);
            }
        }
    }

    fn note_detected(&mut self, stage: StageId, tick: u64) -> Option<usize> {
        let index = self
            .injections
            .iter()
            .position(|i| i.fault.stage == stage && i.injected && i.report.detected_tick.is_none());
        if let Some(i) = index {
            self.injections[i].detected(tick);
        }
        index
    }

    /// A restarted stage that reports a tick at or after the one it went down at works again.
    fn note_recovered(&mut self) {
        let progress = self.progress;
        let injections = &mut self.injections;
        self.down.retain(|(stage, report, down_at)| {
            let back = progress.reported_since_restart(*stage, *down_at);
            if back && let Some(i) = report {
                injections[*i].report.recovered_tick =
                    Some(progress.stage_tick(*stage).map_or(*down_at, |(t, _)| t));
            }
            !back
        });
    }
}

/// After the run nothing of the namespace should remain: every stage and the recorder released their ports.
/// What remains is held by processes other than the pipeline's (observers such as the Python example),
/// which the runner does not own, so it is reported, not removed.
fn report_leftovers(namespace: &Namespace) -> Result<(), PipelineError> {
    let deadline = Instant::now() + Duration::from_secs(1);
    loop {
        let left = list_services(namespace)?;
        if left.is_empty() {
            return Ok(());
        }
        if Instant::now() > deadline {
            let mut names: Vec<String> = left.iter().map(|s| s.name.clone()).collect();
            names.dedup();
            tracing::warn!(
                namespace = %namespace,
                services = %names.join(", "),
                "services of the namespace are still held by other processes after the run"
            );
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
