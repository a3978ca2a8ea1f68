//! `--mode ipc`: the runner that starts the five stage processes from the same build and its own recorder
//! thread, waits until every service is connected, runs the scenario, stops them and checks that nothing of
//! the namespace remains. When a child dies the others are stopped and the run fails with a message naming
//! the child.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use msg::StageId;
use transport::{IpcError, Namespace, cleanup_dead_nodes, list_services};

use crate::node::Recording;
use crate::options::{RunOptions, Waiting};
use crate::process::{CONNECT_TIMEOUT, ProcessError};
use crate::scenario::Scenario;

/// How long the children get to finish after the run (they stop by themselves on the final state).
const STOP_TIMEOUT: Duration = Duration::from_secs(10);

/// Why the multi-process pipeline could not run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(
        "namespace `{namespace}` is in use by a live pipeline ({services}); choose another with --namespace"
    )]
    NamespaceInUse { namespace: String, services: String },
    #[error("cannot find the `{stage}` binary in {dir} (build the whole workspace: cargo build --release)")]
    MissingBinary { stage: StageId, dir: String },
    #[error("{what}: {source}")]
    Io { what: String, source: std::io::Error },
    #[error("child `{stage}` exited with {status}; stopped the others")]
    ChildFailed { stage: StageId, status: ExitStatus },
    #[error("child `{stage}` did not stop at the end of the run")]
    ChildHung { stage: StageId },
    #[error("the stages did not connect within {} s", CONNECT_TIMEOUT.as_secs() + 5)]
    ConnectTimeout,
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

/// The started children; dropping it stops whatever still runs.
struct Children {
    children: Vec<(StageId, Child)>,
}

impl Children {
    fn stop_all(&mut self) {
        for (_, child) in &mut self.children {
            if matches!(child.try_wait(), Ok(None))
                && let Ok(pid) = libc::pid_t::try_from(child.id())
            {
                // SIGTERM first: the stages shut down cleanly and release their shared memory.
                // SAFETY: kill(2) on a child of this process that has not been reaped yet (try_wait returned
                // None), so its pid cannot have been reused.
                unsafe {
                    libc::kill(pid, libc::SIGTERM);
                }
            }
        }
        let deadline = Instant::now() + Duration::from_secs(2);
        for (_, child) in &mut self.children {
            while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if matches!(child.try_wait(), Ok(None)) {
                let _ = child.kill();
            }
            let _ = child.wait();
        }
    }

    /// The first child that has exited.
    fn exited(&mut self) -> Option<(StageId, ExitStatus)> {
        self.children
            .iter_mut()
            .find_map(|(stage, child)| match child.try_wait() {
                Ok(Some(status)) => Some((*stage, status)),
                _ => None,
            })
    }

    /// The first child that has exited with a failure.
    fn failed(&mut self) -> Option<(StageId, ExitStatus)> {
        self.children
            .iter_mut()
            .find_map(|(stage, child)| match child.try_wait() {
                Ok(Some(status)) if !status.success() => Some((*stage, status)),
                _ => None,
            })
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

fn spawn_stage(
    stage: StageId,
    bin_dir: &Path,
    scenario_path: &Path,
    options: &RunOptions,
    ready: &mpsc::Sender<StageId>,
) -> Result<Child, PipelineError> {
    let path = bin_dir.join(stage.name());
    if !path.exists() {
        return Err(PipelineError::MissingBinary {
            stage,
            dir: bin_dir.display().to_string(),
        });
    }
    let mut command = Command::new(&path);
    command
        .arg("--scenario")
        .arg(scenario_path)
        .arg("--strategy")
        .arg(options.strategy.name())
        .arg("--namespace")
        .arg(options.namespace.as_str())
        .arg("--clock")
        .arg(options.clock.name())
        .arg("--observers")
        .arg(options.observers.to_string())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    if options.waiting == Waiting::Spin {
        command.arg("--spin");
    }
    let mut child = command
        .spawn()
        .map_err(io_error(format!("cannot start `{stage}`")))?;
    if let Some(stdout) = child.stdout.take() {
        let tx = ready.clone();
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

/// Run the scenario across processes and return what the runner's recorder recorded.
pub fn run_pipeline(scenario: &Scenario, options: &RunOptions) -> Result<Recording, PipelineError> {
    let namespace = &options.namespace;
    let cleanup = cleanup_dead_nodes()?;
    if cleanup.removed > 0 {
        tracing::info!(
            removed = cleanup.removed,
            "removed the resources of dead iceoryx2 nodes"
        );
    }
    let existing = list_services(namespace)?;
    if !existing.is_empty() {
        let mut names: Vec<String> = existing.iter().map(|s| s.name.clone()).collect();
        names.dedup();
        return Err(PipelineError::NamespaceInUse {
            namespace: namespace.to_string(),
            services: names.join(", "),
        });
    }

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

    // The recorder subscribes before any stage starts, so the stages' barrier counts it as a reader.
    let abort = Arc::new(AtomicBool::new(false));
    let (recorder_ready_tx, recorder_ready_rx) = mpsc::channel::<()>();
    let (gone_tx, gone_rx) = mpsc::channel::<()>();
    let (result_tx, result_rx) = mpsc::channel::<Result<Recording, ProcessError>>();
    let recorder = {
        let scenario = scenario.clone();
        let namespace = namespace.clone();
        let abort = Arc::clone(&abort);
        std::thread::spawn(move || {
            let result = crate::process::record(
                &scenario,
                &namespace,
                || {
                    let _ = recorder_ready_tx.send(());
                },
                || abort.load(Ordering::Relaxed),
                || {
                    let _ = gone_rx.recv();
                },
            );
            let _ = result_tx.send(result);
        })
    };
    let joined = |recorder: std::thread::JoinHandle<()>| {
        let _ = recorder.join();
    };
    let fail = |abort: &AtomicBool, e: PipelineError| {
        abort.store(true, Ordering::Relaxed);
        e
    };

    let outcome = (|| {
        if recorder_ready_rx.recv_timeout(CONNECT_TIMEOUT).is_err() {
            return match result_rx.try_recv() {
                Ok(Err(e)) => Err(PipelineError::Recorder(Box::new(e))),
                _ => Err(PipelineError::ConnectTimeout),
            };
        }
        let bin_dir = binary_dir()?;
        let mut children = Children { children: Vec::new() };
        let (ready_tx, ready_rx) = mpsc::channel::<StageId>();
        for stage in StageId::ALL {
            let child = spawn_stage(stage, &bin_dir, &scenario_path, options, &ready_tx)?;
            children.children.push((stage, child));
        }
        drop(ready_tx);

        // Start-up barrier: every stage has its services connected.
        let mut ready = 0;
        let started = Instant::now();
        while ready < StageId::ALL.len() {
            if let Ok(stage) = ready_rx.recv_timeout(Duration::from_millis(20)) {
                tracing::debug!(%stage, "connected");
                ready += 1;
            }
            // before the run every exit is a failure, even a successful one
            if let Some((stage, status)) = children.exited() {
                return Err(PipelineError::ChildFailed { stage, status });
            }
            if started.elapsed() > CONNECT_TIMEOUT + Duration::from_secs(5) {
                return Err(PipelineError::ConnectTimeout);
            }
        }
        tracing::info!(namespace = %namespace, "pipeline connected; running");
        let plant = &mut children.children[0].1;
        plant
            .stdin
            .as_mut()
            .ok_or_else(|| PipelineError::Io {
                what: "the plant has no stdin".into(),
                source: std::io::Error::other("closed"),
            })?
            .write_all(b"go\n")
            .map_err(io_error("cannot start the plant"))?;

        // Run until the plant is done; any child dying with an error stops the run.
        loop {
            if let Some((stage, status)) = children.failed() {
                return Err(PipelineError::ChildFailed { stage, status });
            }
            if let Ok(Some(_)) = children.children[0].1.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        // The others stop on the final state.
        let deadline = Instant::now() + STOP_TIMEOUT;
        for (stage, child) in &mut children.children {
            loop {
                match child.try_wait() {
                    Ok(Some(status)) if status.success() => break,
                    Ok(Some(status)) => {
                        return Err(PipelineError::ChildFailed {
                            stage: *stage,
                            status,
                        });
                    }
                    Ok(None) if Instant::now() > deadline => {
                        return Err(PipelineError::ChildHung { stage: *stage });
                    }
                    Ok(None) => std::thread::sleep(Duration::from_millis(5)),
                    Err(e) => return Err(io_error(format!("child `{stage}`"))(e)),
                }
            }
        }
        Ok(())
    })();
    if let Err(e) = outcome {
        let e = fail(&abort, e);
        drop(gone_tx);
        joined(recorder);
        return Err(e);
    }
    let _ = gone_tx.send(());
    let recording = result_rx
        .recv()
        .map_err(|_| PipelineError::Recorder(Box::new(ProcessError::Stopped)))?
        .map_err(|e| PipelineError::Recorder(Box::new(e)));
    joined(recorder);
    let recording = recording?;
    report_leftovers(namespace)?;
    Ok(recording)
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
