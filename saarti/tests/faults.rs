//! Faults, with real processes: every test runs `saarti run --mode ipc` (or kills it) and asserts that the
//! vehicle was commanded at every tick, that the records hold every tick, that the JSON says what happened,
//! and that nothing of the namespace is left in shared memory.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

mod common;
use common::{assert_clean, saarti, summary};
use msg::Payload;
use transport::Namespace;

static COUNTER: AtomicU32 = AtomicU32::new(0);

fn unique(tag: &str) -> (String, PathBuf) {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let ns = format!("tf{tag}{}x{n}", std::process::id());
    let dir = std::env::temp_dir().join(format!("saarti-faults-{ns}"));
    let _ = std::fs::remove_dir_all(&dir);
    (ns, dir)
}

/// `saarti run --mode ipc` of `scenario` with `extra` flags, writing into `dir` (to run or to spawn).
fn ipc_command(ns: &str, dir: &Path, scenario: &str, extra: &[&str]) -> Command {
    let mut command = saarti();
    command
        .args([
            "run",
            "--mode",
            "ipc",
            "--scenario",
            scenario,
            "--namespace",
            ns,
            "--json",
        ])
        .arg("--out")
        .arg(dir)
        .args(extra);
    command
}

/// `saarti run --mode ipc` of `scenario` with `extra` flags, to its end.
fn run_scenario(ns: &str, dir: &Path, scenario: &str, extra: &[&str]) -> Output {
    ipc_command(ns, dir, scenario, extra)
        .output()
        .expect("saarti runs")
}

/// `saarti run --mode ipc` on the tight curve (short runs) with `extra` flags, writing into `dir`.
fn run_ipc(ns: &str, dir: &Path, extra: &[&str]) -> Output {
    run_scenario(ns, dir, "tight-10", extra)
}

/// The records of a run: every tick from 0, each with a finite applied command.
fn records(dir: &Path) -> Vec<csv::StringRecord> {
    let mut reader = csv::Reader::from_path(dir.join("records.csv")).expect("records.csv");
    let headers = reader.headers().unwrap().clone();
    let col = |name: &str| headers.iter().position(|h| h == name).unwrap();
    let (tick, fyf, fx) = (col("tick"), col("fyf_cmd"), col("fx_cmd"));
    let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    for (t, r) in rows.iter().enumerate() {
        assert_eq!(r[tick].parse::<usize>().unwrap(), t, "records skip a tick");
        for c in [fyf, fx] {
            let v: f64 = r[c].parse().unwrap();
            assert!(v.is_finite(), "tick {t}: command {v}");
        }
    }
    rows
}

/// The deterministic columns of the records (everything but the stage timings, which records.csv does not
/// hold anyway).
fn fingerprint(rows: &[csv::StringRecord]) -> Vec<String> {
    rows.iter()
        .map(|r| r.iter().collect::<Vec<_>>().join(","))
        .collect()
}

/// The fault-free lockstep run of the tight curve, the reference of restart equivalence.
fn reference() -> Vec<String> {
    reference_of("tight-10")
}

/// The fault-free lockstep run of `scenario`.
fn reference_of(scenario: &str) -> Vec<String> {
    let (ns, dir) = unique("ref");
    let out = run_scenario(&ns, &dir, scenario, &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    fingerprint(&records(&dir))
}

#[test]
fn a_killed_or_terminated_stage_is_restarted_and_a_lockstep_run_records_what_the_fault_free_run_does() {
    let want = reference();
    for signal in ["kill", "term"] {
        for stage in ["publisher", "sampler", "checker", "optimizer"] {
            let (ns, dir) = unique("ls");
            let fault = format!("{signal}:{stage}@0.8");
            let out = run_ipc(&ns, &dir, &["--inject", &fault]);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(out.status.success(), "{fault}: {stderr}");
            let s = summary(&out);
            assert_eq!(s["end"], "stopped", "{fault}");
            assert!(s["restarts"].as_u64().unwrap() >= 1, "{fault}: {s}");
            let f = &s["faults"][0];
            assert_eq!(
                (f["kind"].as_str(), f["stage"].as_str()),
                (Some(signal), Some(stage)),
                "{fault}"
            );
            let (at, detected, recovered) = (
                f["at_tick"].as_u64().unwrap(),
                f["detected_tick"].as_u64().unwrap(),
                f["recovered_tick"].as_u64().unwrap(),
            );
            assert!(
                detected <= at + 2,
                "{fault}: detected at {detected}, injected at {at}"
            );
            assert!(recovered >= detected, "{fault}");
            assert!(stderr.contains(stage), "the stage is named: {stderr}");
            let got = fingerprint(&records(&dir));
            assert_eq!(got, want, "{fault}: the records differ from the fault-free run");
            assert_clean(&ns);
        }
    }
}

#[test]
fn in_realtime_a_dead_stage_is_restarted_and_the_plant_is_commanded_at_every_tick() {
    for (signal, stage) in ["kill", "term"]
        .into_iter()
        .flat_map(|k| ["publisher", "sampler", "checker", "optimizer"].map(|s| (k, s)))
    {
        let (ns, dir) = unique("rt");
        let fault = format!("{signal}:{stage}@0.5");
        let out = run_ipc(&ns, &dir, &["--clock", "realtime", "--inject", &fault]);
        assert!(
            out.status.success(),
            "{fault}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = summary(&out);
        assert!(s["restarts"].as_u64().unwrap() >= 1, "{fault}: {s}");
        assert!(s["faults"][0]["detected_tick"].is_u64(), "{fault}: {s}");
        let rows = records(&dir);
        assert_eq!(rows.len() as u64, s["ticks"].as_u64().unwrap());
        assert_clean(&ns);
    }
}

#[test]
fn a_stalled_stage_is_detected_within_two_ticks_and_restarted() {
    let want = reference();
    for (stage, pause) in ["publisher", "sampler", "checker", "optimizer"]
        .into_iter()
        .flat_map(|s| [(s, "0.5"), (s, "3")])
    {
        let (ns, dir) = unique("st");
        let fault = format!("stall:{stage}@0.6+{pause}");
        let started = Instant::now();
        let out = run_ipc(&ns, &dir, &["--inject", &fault]);
        assert!(
            out.status.success(),
            "{fault}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = summary(&out);
        assert_eq!(s["faults"][0]["kind"], "stall");
        assert_detected_within_two_ticks(&s, 0.1, &fault);
        assert_eq!(s["restarts"], 1, "{fault}: one restart, no storm: {s}");
        // restarted rather than waited for: a 3 s stall does not make the run 3 s longer
        if pause == "3" {
            assert!(started.elapsed() < Duration::from_secs(20), "{fault}");
        }
        assert_eq!(fingerprint(&records(&dir)), want, "{fault}");
        assert_clean(&ns);
    }
}

/// The wall time the supervisor may take beyond two ticks to notice a stopped stage, µs: its 2 ms poll, the
/// time the kernel takes to stop a process whose threads wait for a core, and the wake-up of the
/// supervisor's thread, on the 2-core machine loaded by the tests beside it (up to 13 ms seen, at load 5).
/// At Ts = 0.01 s the bound (45 ms) is still well below the 0.1 s a running stage gets, which is what this
/// tells apart there.
const POLL_SLACK_US: u64 = 25_000;

/// The run's one fault was noticed within two ticks of `ts` s and the slack: by wall time from the signal to
/// the detection (in lockstep the plant waits, so the ticks hardly advance) and by ticks (the newest state
/// the runner had seen at the injection and at the detection; in realtime the plant ticks on meanwhile):
/// two, plus the whole ticks the slack spans (none at Ts = 0.1 s, two at Ts = 0.01 s).
fn assert_detected_within_two_ticks(s: &serde_json::Value, ts: f64, fault: &str) {
    let f = &s["faults"][0];
    let (at, detected, after_us) = (
        f["at_tick"].as_u64().unwrap(),
        f["detected_tick"]
            .as_u64()
            .unwrap_or_else(|| panic!("{fault}: not detected: {s}")),
        f["detection_us"].as_u64().unwrap(),
    );
    eprintln!(
        "{fault}: detected {} ticks and {after_us} us after the injection",
        detected.saturating_sub(at)
    );
    let tick_us = (ts * 1e6) as u64;
    let ticks = 2 + POLL_SLACK_US / tick_us;
    assert!(
        detected <= at + ticks,
        "{fault}: injected at tick {at}, detected at {detected}"
    );
    assert!(
        after_us <= 2 * tick_us + POLL_SLACK_US,
        "{fault}: detected {after_us} us after the injection (two ticks: {} us)",
        2 * tick_us
    );
    assert!(f["recovered_tick"].as_u64().unwrap() >= detected, "{fault}: {s}");
}

#[test]
fn a_stopped_stage_is_detected_within_two_ticks_at_short_and_default_ticks_in_both_clocks() {
    // Ts = 0.01 s, where two ticks are shorter than the 0.1 s a running stage gets, in both clocks; the
    // default Ts = 0.1 s in realtime (lockstep: the test above)
    let short = "scenarios/curve-15-ts-0.01.toml";
    let scenario_path = format!("{}/../{short}", env!("CARGO_MANIFEST_DIR"));
    let want = reference_of(&scenario_path);
    let cases = [
        (scenario_path.as_str(), 0.01, "lockstep"),
        (scenario_path.as_str(), 0.01, "realtime"),
        ("tight-10", 0.1, "realtime"),
    ];
    for (scenario, ts, clock) in cases {
        for stage in ["publisher", "sampler", "checker", "optimizer", "plant"] {
            let (ns, dir) = unique("stop");
            // early enough that a restarted stage is back before the run ends, on a loaded machine too (the
            // Ts = 0.01 s run ends in a collision after about 1 s)
            let fault = format!("stall:{stage}@0.3+0.5");
            let out = run_scenario(&ns, &dir, scenario, &["--clock", clock, "--inject", &fault]);
            let what = format!("{fault} at Ts = {ts} s, {clock}");
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(out.status.success(), "{what}: {stderr}");
            let s = summary(&out);
            assert_eq!(s["faults"][0]["stage"], stage, "{what}");
            assert_detected_within_two_ticks(&s, ts, &what);
            // the plant is waited for; any other stage is restarted once, and nothing else is
            let restarts = u64::from(stage != "plant");
            let noticed: Vec<&str> = stderr.lines().filter(|l| l.contains("WARN")).collect();
            assert_eq!(s["restarts"], restarts, "{what}: {noticed:?}");
            if stage == "plant" {
                assert!(
                    stderr.contains("plant stalled"),
                    "{what}: the plant is named: {stderr}"
                );
            } else {
                assert!(
                    stderr.contains(&format!("{stage} stalled")),
                    "{what}: the stage is named: {stderr}"
                );
            }
            let rows = records(&dir);
            assert_eq!(rows.len() as u64, s["ticks"].as_u64().unwrap(), "{what}");
            if clock == "lockstep" {
                assert_eq!(
                    fingerprint(&rows),
                    want,
                    "{what}: the records differ from the fault-free run"
                );
            }
            assert_clean(&ns);
        }
    }
}

#[test]
fn a_dead_plant_fails_the_run_with_every_tick_before_it_recorded() {
    let (ns, dir) = unique("pl");
    let out = run_ipc(&ns, &dir, &["--inject", "kill:plant@0.8"]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out);
    assert_eq!(s["end"], "failed");
    assert!(s["failure"].as_str().unwrap().contains("plant"), "{s}");
    let rows = records(&dir);
    assert!(rows.len() >= 6, "{} ticks recorded", rows.len());
    assert!(dir.join("summary.json").exists());
    assert_clean(&ns);
}

#[test]
fn with_on_failure_stop_a_dead_stage_ends_the_run_with_the_ticks_so_far() {
    let (ns, dir) = unique("stop");
    let out = run_ipc(
        &ns,
        &dir,
        &["--inject", "kill:checker@0.8", "--on-failure", "stop"],
    );
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out);
    assert_eq!(s["end"], "failed");
    assert!(s["failure"].as_str().unwrap().contains("checker"), "{s}");
    assert!(!records(&dir).is_empty());
    assert_clean(&ns);
}

#[test]
fn a_corrupt_message_on_any_service_is_refused_and_the_run_is_unchanged() {
    let want = reference();
    for service in [
        "plant/state",
        "scene",
        "sampler/candidates",
        "checker/warm_start",
        "optimizer/plan",
    ] {
        let (ns, dir) = unique("cor");
        let fault = format!("corrupt:{service}@0.5");
        let out = run_ipc(&ns, &dir, &["--inject", &fault]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{fault}: {stderr}");
        assert!(stderr.contains("refused a message"), "{fault}: {stderr}");
        let s = summary(&out);
        assert!(s["faults"][0]["detected_tick"].is_u64(), "{fault}: {s}");
        assert_eq!(fingerprint(&records(&dir)), want, "{fault}");
        assert_clean(&ns);
    }
}

/// `saarti run --mode ipc` of `scenario` with `extra` flags, started, its output piped.
fn spawn_ipc(ns: &str, dir: &Path, scenario: &str, extra: &[&str]) -> Child {
    ipc_command(ns, dir, scenario, extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// `saarti run --mode ipc` of curve-15 on `clock`, started.
fn spawn_run(ns: &str, dir: &Path, clock: &str) -> Child {
    spawn_ipc(ns, dir, "curve-15", &["--clock", clock])
}

/// Wait until the run has recorded at least `ticks` ticks.
fn wait_for_ticks(dir: &Path, ticks: usize) {
    let started = Instant::now();
    while std::fs::read_to_string(dir.join("records.csv")).map_or(0, |t| t.lines().count()) <= ticks {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn signal(pid: u32, signal: &str) {
    Command::new("kill")
        .args([&format!("-{signal}"), &pid.to_string()])
        .status()
        .unwrap();
}

/// The pids of the processes whose parent is `parent`.
fn children_of(parent: u32) -> Vec<u32> {
    runtime::soak::children_of(parent)
}

fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        s.rsplit_once(')')
            .is_some_and(|(_, r)| !r.trim_start().starts_with('Z'))
    })
}

#[test]
fn sigint_and_sigterm_to_the_runner_stop_the_run_cleanly_with_its_records() {
    for (sig, code) in [("INT", 130), ("TERM", 143)] {
        let (ns, dir) = unique("sig");
        let child = spawn_run(&ns, &dir, "realtime");
        wait_for_ticks(&dir, 5);
        signal(child.id(), sig);
        let out = child.wait_with_output().unwrap();
        assert_eq!(
            out.status.code(),
            Some(code),
            "SIG{sig}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = summary(&out);
        assert_eq!(s["end"], "interrupted");
        let rows = records(&dir);
        assert!(rows.len() >= 5);
        let on_disk: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(on_disk["end"], "interrupted");
        assert_clean(&ns);
    }
}

#[test]
fn when_the_runner_is_killed_its_stages_end_within_a_second_and_leave_nothing() {
    let (ns, dir) = unique("orph");
    let mut child = spawn_run(&ns, &dir, "realtime");
    wait_for_ticks(&dir, 5);
    let stages = children_of(child.id());
    assert_eq!(stages.len(), 5, "{stages:?}");
    signal(child.id(), "KILL");
    let _ = child.wait();
    let killed = Instant::now();
    while stages.iter().any(|p| alive(*p)) {
        assert!(
            killed.elapsed() < Duration::from_secs(1),
            "stages outlive their runner"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // the records up to the kill are on disk
    assert!(records(&dir).len() >= 5);
    assert_clean(&ns);
}

#[test]
fn of_two_runs_started_at_once_in_one_namespace_exactly_one_runs() {
    let (ns, dir) = unique("two");
    let dir_b = dir.with_extension("b");
    let a = spawn_run(&ns, &dir, "lockstep");
    let b = spawn_run(&ns, &dir_b, "lockstep");
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let codes = [a.status.code(), b.status.code()];
    assert!(codes.contains(&Some(0)) && codes.contains(&Some(1)), "{codes:?}");
    let loser = if a.status.success() { &b } else { &a };
    assert!(
        String::from_utf8_lossy(&loser.stderr).contains("namespace in use"),
        "{}",
        String::from_utf8_lossy(&loser.stderr)
    );
    assert_clean(&ns);
}

#[test]
fn a_foreign_service_in_the_namespace_is_refused_before_the_run() {
    let (ns, dir) = unique("for");
    let namespace = Namespace::new(&ns).unwrap();
    // another application's service of one of the run's names, without the run's attributes
    let (foreign, _) = transport::Endpoint::open(&namespace, "foreign", transport::WaitMode::Event).unwrap();
    let _holds = foreign.outbox::<msg::PlantStateMsg>().unwrap();
    let out = run_ipc(&ns, &dir, &[]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("namespace in use") && stderr.contains("plant/state"),
        "{stderr}"
    );
    assert!(
        stderr.contains("not created by a saarti runner"),
        "the owner is named: {stderr}"
    );
}

#[test]
fn a_stage_opens_only_its_runs_services() {
    let (ns, _) = unique("own");
    let namespace = Namespace::new(&ns).unwrap();
    let (runner, _) = transport::Endpoint::open(&namespace, "runner", transport::WaitMode::Event).unwrap();
    let run = transport::RunIdentity::random();
    let _services = runner
        .create_run_services(&run, transport::BatchConfig::new(253))
        .unwrap();
    // a stage of another run is refused, naming the service and its owner
    let (stage, _) = transport::Endpoint::open(&namespace, "publisher", transport::WaitMode::Event).unwrap();
    let other = transport::RunIdentity::random();
    let stage = stage.for_run(&other);
    let err = stage.inbox::<msg::PlantStateMsg>().err().expect("refused");
    let text = err.to_string();
    assert!(
        text.contains("does not belong to this run") && text.contains(run.run_id()),
        "{text}"
    );
    // the run's own stage opens it
    let (own, _) = transport::Endpoint::open(&namespace, "sampler", transport::WaitMode::Event).unwrap();
    assert!(own.for_run(&run).inbox::<msg::PlantStateMsg>().is_ok());
}

#[test]
fn a_failing_stage_at_start_up_leaves_nothing_behind() {
    // a bin folder whose checker fails at once; the others are the real ones
    let (ns, dir) = unique("boot");
    let bins = dir.with_extension("bin");
    std::fs::create_dir_all(&bins).unwrap();
    let real = Path::new(env!("CARGO_BIN_EXE_saarti")).parent().unwrap();
    for stage in ["plant", "publisher", "sampler", "optimizer"] {
        std::os::unix::fs::symlink(real.join(stage), bins.join(stage)).unwrap();
    }
    let checker = bins.join("checker");
    std::fs::write(&checker, "#!/bin/sh\necho 'checker: cannot start' >&2\nexit 3\n").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&checker, std::fs::Permissions::from_mode(0o755)).unwrap();
    let out = saarti()
        .args(["run", "--mode", "ipc", "--namespace", &ns])
        .env("SAARTI_BIN_DIR", &bins)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("`checker`"));
    assert_clean(&ns);
}

#[test]
fn a_stalled_plant_is_waited_for_and_the_run_records_what_the_fault_free_run_does() {
    let want = reference();
    for pause in ["0.5", "3"] {
        let (ns, dir) = unique("pst");
        let fault = format!("stall:plant@0.6+{pause}");
        let out = run_ipc(&ns, &dir, &["--inject", &fault]);
        assert!(
            out.status.success(),
            "{fault}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = summary(&out);
        assert_eq!(
            (s["faults"][0]["kind"].as_str(), s["restarts"].as_u64()),
            (Some("stall"), Some(0)),
            "{s}"
        );
        assert_detected_within_two_ticks(&s, 0.1, &fault);
        assert_eq!(fingerprint(&records(&dir)), want, "{fault}");
        assert_clean(&ns);
    }
}

#[test]
fn a_foreign_service_created_during_start_up_is_not_read_as_the_runs() {
    let want = reference();
    let (ns, dir) = unique("fstart");
    let namespace = Namespace::new(&ns).unwrap();
    let child = spawn_ipc(&ns, &dir, "tight-10", &[]);
    // once the runner has created its services, another application tries to create the plant's and to
    // write a forged state into it (vx = 25 m/s) while the stages connect
    let started = Instant::now();
    while transport::list_services(&namespace).unwrap().is_empty() {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    let (foreign, _) = transport::Endpoint::open(&namespace, "foreign", transport::WaitMode::Event).unwrap();
    let mut forged = msg::PlantStateMsg::zeroed();
    forged.state[4] = 25.0;
    let mut writers = Vec::new();
    let mut refusals = 0;
    while started.elapsed() < Duration::from_secs(2) {
        match foreign.outbox::<msg::PlantStateMsg>() {
            Ok(outbox) => {
                let _ = outbox.send_copy(&forged);
                writers.push(outbox);
            }
            Err(_) => refusals += 1,
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(refusals > 0 || !writers.is_empty());
    if out.status.success() {
        // the plant had its writer first: the foreign one found no slot, the run is the fault-free one (no
        // forged state was read)
        assert_eq!(
            fingerprint(&records(&dir)),
            want,
            "the foreign writer changed the run"
        );
        assert_eq!(summary(&out)["end"], "stopped");
    } else {
        // the foreign application created the service before the runner got to it ("namespace in use"), or
        // took its only writer slot before the plant did: the run ends before its first tick, naming the
        // service
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(
            stderr.contains("plant/state")
                && (stderr.contains("publisher slot") || stderr.contains("namespace in use")),
            "{stderr}"
        );
        let text = std::fs::read_to_string(dir.join("records.csv")).unwrap_or_default();
        assert!(
            text.lines().count() <= 1,
            "records of a run that did not start: {text}"
        );
    }
    drop(writers);
    drop(foreign);
    assert_clean(&ns);
}
