//! `--mode ipc`: the runner that starts the five stage processes from the same build, waits until every
//! service is connected, runs the scenario, stops them and checks that nothing of the namespace remains.
//! When a child dies the others are stopped and the run fails with a message naming the child.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use model::ipc::{Namespace, cleanup_dead_nodes, list_services};

use crate::process::{CONNECT_TIMEOUT, StageReport};
use crate::record::Percentiles;
use crate::run::{RunError, RunOptions, RunOutcome};
use crate::scenario::Scenario;
use crate::summary::{RunSummary, TimingSummary};

/// The stage binaries, in the order they are started (readers before writers is not required: every
/// stage waits for its own connections).
pub const STAGE_BINARIES: [&str; 5] = ["plant", "publisher", "sampler", "checker", "optimizer"];

/// How long the children get to finish after the run (they stop by themselves on the final state).
const STOP_TIMEOUT: Duration = Duration::from_secs(10);

fn pipeline_err(message: impl Into<String>) -> RunError {
    RunError::Pipeline(message.into())
}

/// Where the stage binaries are: beside the running executable (target/<profile>/), or `SAARTI_BIN_DIR`.
pub fn binary_dir() -> Result<PathBuf, RunError> {
    if let Some(dir) = std::env::var_os("SAARTI_BIN_DIR") {
        return Ok(PathBuf::from(dir));
    }
    let exe =
        std::env::current_exe().map_err(|e| pipeline_err(format!("cannot locate this executable: {e}")))?;
    let dir = exe
        .parent()
        .ok_or_else(|| pipeline_err("this executable has no parent folder"))?;
    // test binaries live in target/<profile>/deps
    if dir.ends_with("deps") {
        return Ok(dir.parent().unwrap_or(dir).to_path_buf());
    }
    Ok(dir.to_path_buf())
}

/// The started children; dropping it kills whatever still runs.
struct Children {
    children: Vec<(&'static str, Child)>,
}

impl Children {
    fn kill_all(&mut self) {
        for (_, child) in &mut self.children {
            if matches!(child.try_wait(), Ok(None)) {
                // SIGTERM first: the stages shut down cleanly and release their shared memory
                if let Ok(pid) = libc::pid_t::try_from(child.id()) {
                    // SAFETY: kill(2) on a child of this process that has not been reaped yet (try_wait
                    // returned None), so its pid cannot have been reused.
                    unsafe {
                        libc::kill(pid, libc::SIGTERM);
                    }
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
}

impl Drop for Children {
    fn drop(&mut self) {
        self.kill_all();
    }
}

/// A temporary folder removed on drop.
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Run the scenario across processes.
pub fn run_ipc(scenario: &Scenario, options: &RunOptions) -> Result<RunOutcome, RunError> {
    let namespace = &options.namespace;
    let cleanup = cleanup_dead_nodes().map_err(|e| pipeline_err(e.to_string()))?;
    if cleanup.removed > 0 {
        tracing::info!(
            removed = cleanup.removed,
            "removed the resources of dead iceoryx2 nodes"
        );
    }
    let existing = list_services(namespace).map_err(|e| pipeline_err(e.to_string()))?;
    if !existing.is_empty() {
        let names: Vec<String> = existing.iter().map(|s| s.name.clone()).collect();
        return Err(pipeline_err(format!(
            "namespace `{namespace}` is in use by a live pipeline ({}); choose another with --namespace",
            names.join(", ")
        )));
    }

    // one folder per run; the namespace may hold `/`, which must not nest folders
    let folder = format!(
        "saarti-{}-{}",
        namespace.as_str().replace('/', "_"),
        std::process::id()
    );
    let dir = TempDir(std::env::temp_dir().join(folder));
    std::fs::create_dir_all(&dir.0)
        .map_err(|e| pipeline_err(format!("cannot create {}: {e}", dir.0.display())))?;
    let scenario_path = dir.0.join("scenario.toml");
    let text =
        toml::to_string(scenario).map_err(|e| pipeline_err(format!("cannot write the scenario: {e}")))?;
    std::fs::write(&scenario_path, text)
        .map_err(|e| pipeline_err(format!("cannot write the scenario: {e}")))?;

    let bin_dir = binary_dir()?;
    let mut children = Children { children: Vec::new() };
    let (ready_tx, ready_rx) = mpsc::channel::<&'static str>();
    for name in STAGE_BINARIES {
        let path = bin_dir.join(name);
        if !path.exists() {
            return Err(pipeline_err(format!(
                "cannot find the `{name}` binary in {} (build the whole workspace: cargo build --release)",
                bin_dir.display()
            )));
        }
        let mut command = Command::new(&path);
        command
            .arg("--scenario")
            .arg(&scenario_path)
            .arg("--strategy")
            .arg(options.strategy.name())
            .arg("--namespace")
            .arg(namespace.as_str())
            .arg("--clock")
            .arg(options.clock.name())
            .arg("--observers")
            .arg(options.observers.to_string())
            .arg("--report")
            .arg(report_path(&dir.0, name))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if options.spin {
            command.arg("--spin");
        }
        let mut child = command
            .spawn()
            .map_err(|e| pipeline_err(format!("cannot start `{name}`: {e}")))?;
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| pipeline_err(format!("`{name}` has no stdout")))?;
        let tx = ready_tx.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                match line {
                    Ok(l) if l.trim() == "ready" => {
                        let _ = tx.send(name);
                    }
                    Ok(_) => {}
                    Err(_) => break,
                }
            }
        });
        children.children.push((name, child));
    }
    drop(ready_tx);

    // Start-up barrier: every stage has its services connected.
    let mut ready = 0;
    let started = Instant::now();
    while ready < STAGE_BINARIES.len() {
        match ready_rx.recv_timeout(Duration::from_millis(20)) {
            Ok(name) => {
                tracing::debug!(stage = name, "connected");
                ready += 1;
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {}
        }
        check_children(&mut children, false)?;
        if started.elapsed() > CONNECT_TIMEOUT + Duration::from_secs(5) {
            return Err(pipeline_err("the stages did not connect in time"));
        }
    }
    tracing::info!(namespace = %namespace, "pipeline connected; running");
    let plant = &mut children.children[0].1;
    plant
        .stdin
        .as_mut()
        .ok_or_else(|| pipeline_err("the plant has no stdin"))?
        .write_all(b"go\n")
        .map_err(|e| pipeline_err(format!("cannot start the plant: {e}")))?;

    // Run until the plant is done; any child dying with an error stops the run.
    loop {
        check_children(&mut children, true)?;
        if let Ok(Some(status)) = children.children[0].1.try_wait() {
            if !status.success() {
                return Err(pipeline_err(format!("child `plant` exited with {status}")));
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // The others stop on the final state.
    let deadline = Instant::now() + STOP_TIMEOUT;
    for (name, child) in &mut children.children {
        loop {
            match child.try_wait() {
                Ok(Some(status)) if status.success() => break,
                Ok(Some(status)) => return Err(pipeline_err(format!("child `{name}` exited with {status}"))),
                Ok(None) if Instant::now() > deadline => {
                    return Err(pipeline_err(format!(
                        "child `{name}` did not stop at the end of the run"
                    )));
                }
                Ok(None) => std::thread::sleep(Duration::from_millis(5)),
                Err(e) => return Err(pipeline_err(format!("child `{name}`: {e}"))),
            }
        }
    }
    let reports: Vec<StageReport> = STAGE_BINARIES
        .iter()
        .map(|name| read_report(&report_path(&dir.0, name), name))
        .collect::<Result<_, _>>()?;
    report_leftovers(namespace)?;
    outcome_from_reports(scenario, options, &reports)
}

fn report_path(dir: &Path, stage: &str) -> PathBuf {
    dir.join(format!("{stage}.report.json"))
}

fn read_report(path: &Path, stage: &str) -> Result<StageReport, RunError> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        pipeline_err(format!(
            "child `{stage}` left no report ({}): {e}",
            path.display()
        ))
    })?;
    serde_json::from_str(&text).map_err(|e| pipeline_err(format!("report of `{stage}` is unreadable: {e}")))
}

/// Fail with the child's name when one has died. Before the run every exit is a failure; during it a stage
/// may end successfully once it has seen the final state.
fn check_children(children: &mut Children, running: bool) -> Result<(), RunError> {
    for (name, child) in &mut children.children {
        if let Ok(Some(status)) = child.try_wait()
            && !(running && status.success())
        {
            return Err(pipeline_err(format!(
                "child `{name}` exited with {status}; stopped the others"
            )));
        }
    }
    Ok(())
}

/// After the run nothing of the namespace should remain: every stage released its ports. What remains is
/// held by processes other than the pipeline's (observers such as the Python example), which the runner
/// does not own, so it is reported, not removed.
fn report_leftovers(namespace: &Namespace) -> Result<(), RunError> {
    let deadline = Instant::now() + Duration::from_secs(1);
    loop {
        let left = list_services(namespace).map_err(|e| pipeline_err(e.to_string()))?;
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

fn outcome_from_reports(
    scenario: &Scenario,
    options: &RunOptions,
    reports: &[StageReport],
) -> Result<RunOutcome, RunError> {
    let plant = reports[0]
        .plant
        .as_ref()
        .ok_or_else(|| pipeline_err("the plant's report holds no records"))?;
    let mut timing = TimingSummary::from_ticks(&plant.timings);
    let mut hops: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for report in reports {
        for (service, samples) in &report.hops_us {
            hops.entry(service.clone()).or_default().extend(samples);
        }
    }
    timing.hops_us = hops
        .iter()
        .map(|(k, v)| (k.clone(), Percentiles::of(v)))
        .collect();
    if options.clock == crate::run::Clock::Realtime {
        timing.deadline_misses = Some(plant.deadline_misses);
    }
    let summary = RunSummary::new(
        &scenario.name,
        options.strategy.name(),
        scenario.friction.at(0.0),
        options.mode.name(),
        options.clock.name(),
        &plant.records,
        plant.end,
        plant.final_s,
        plant.final_time,
        scenario.vehicle.fz_front() / scenario.vehicle.weight(),
        timing,
    );
    Ok(RunOutcome {
        summary,
        records: plant.records.clone(),
        timings: plant.timings.clone(),
        plans: Vec::new(),
    })
}
