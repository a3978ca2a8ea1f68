//! The pipeline across real processes: lockstep equals inproc bit for bit, namespaces are isolated, extra
//! readers do not disturb a run, nothing is left behind, a foreign payload layout is refused, and a dying
//! child stops the run with its name.

use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use runtime::scenario::{Preset, Scenario};
use runtime::{Clock, Mode, RunOptions, RunOutcome, Strategy, run};
use transport::{LayoutImpostor, Namespace, list_services};

static COUNTER: AtomicU32 = AtomicU32::new(0);

fn unique_namespace(tag: &str) -> Namespace {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Namespace::new(&format!("t{tag}{}x{n}", std::process::id())).unwrap()
}

fn options(mode: Mode, namespace: Namespace) -> RunOptions {
    RunOptions {
        mode,
        namespace,
        ..RunOptions::inproc(Strategy::SaaRti)
    }
}

fn scenario(preset: Preset, mu: f64) -> Scenario {
    let mut s = Scenario::preset(preset);
    s.friction = plant::FrictionMap::uniform(mu);
    s
}

/// Records compared through their Debug text, which prints every f64 exactly (and NaN as NaN).
fn fingerprint(outcome: &RunOutcome) -> Vec<String> {
    outcome.records.iter().map(|r| format!("{r:?}")).collect()
}

#[test]
fn lockstep_ipc_gives_the_records_of_inproc() {
    for preset in Preset::ALL {
        for mu in [0.55, 0.95] {
            let sc = scenario(preset, mu);
            let inproc = run(&sc, &options(Mode::Inproc, Namespace::default())).unwrap();
            let ns = unique_namespace("eq");
            let ipc = run(&sc, &options(Mode::Ipc, ns.clone())).unwrap();
            assert!(!inproc.records.is_empty());
            assert_eq!(
                fingerprint(&inproc),
                fingerprint(&ipc),
                "{} mu {mu}",
                preset.name()
            );
            assert!(list_services(&ns).unwrap().is_empty(), "services of {ns} remain");
            for service in msg::Topic::CONTROL.map(|t| t.path()) {
                let hop = ipc
                    .summary
                    .timing
                    .hops_us
                    .get(service)
                    .unwrap_or_else(|| panic!("no hop for {service}"));
                assert!(hop.p50 > 0.0 && hop.max >= hop.p99 && hop.p99 >= hop.p50);
            }
        }
    }
}

#[test]
fn two_namespaces_at_once_give_the_records_of_each_alone() {
    let a = scenario(Preset::Curve15, 0.95);
    let b = scenario(Preset::Straight20, 0.55);
    let alone_a = run(&a, &options(Mode::Ipc, unique_namespace("a"))).unwrap();
    let alone_b = run(&b, &options(Mode::Ipc, unique_namespace("b"))).unwrap();
    let (ns_a, ns_b) = (unique_namespace("a"), unique_namespace("b"));
    let (together_a, together_b) = std::thread::scope(|s| {
        let ha = s.spawn(|| run(&a, &options(Mode::Ipc, ns_a.clone())).unwrap());
        let hb = s.spawn(|| run(&b, &options(Mode::Ipc, ns_b.clone())).unwrap());
        (ha.join().unwrap(), hb.join().unwrap())
    });
    assert_eq!(fingerprint(&alone_a), fingerprint(&together_a));
    assert_eq!(fingerprint(&alone_b), fingerprint(&together_b));
    assert_ne!(fingerprint(&together_a), fingerprint(&together_b));
}

/// Re-runs this test binary as an observer process (see `observer_process`).
fn spawn_observer(namespace: &Namespace, count: Option<u64>) -> std::process::Child {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args([
        "--exact",
        "observer_process",
        "--nocapture",
        "--test-threads",
        "1",
    ])
    .env("SAARTI_TEST_OBSERVER", namespace.as_str())
    .stdout(Stdio::piped())
    .stderr(Stdio::null());
    if let Some(n) = count {
        cmd.env("SAARTI_TEST_OBSERVER_COUNT", n.to_string());
    }
    cmd.spawn().unwrap()
}

/// Not a test on its own: when `SAARTI_TEST_OBSERVER` is set this is an extra reader of the plan service of
/// that namespace (which keeps two spare reader slots), reading until it has seen the given number of plans.
#[test]
fn observer_process() {
    let Ok(ns) = std::env::var("SAARTI_TEST_OBSERVER") else {
        return;
    };
    let count: u64 = std::env::var("SAARTI_TEST_OBSERVER_COUNT")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(u64::MAX);
    let ns = Namespace::new(&ns).unwrap();
    // an observer only opens (the runner creates the run's services, one after the other): retry until the
    // plan service is there
    let (stage, _) = transport::Endpoint::open(&ns, "observer", transport::WaitMode::Event).unwrap();
    let stage = stage.observer();
    let opened = Instant::now();
    let plans = loop {
        match stage.inbox::<msg::PlanMsg>() {
            Ok(plans) => break plans,
            Err(transport::IpcError::NotCreated { .. }) if opened.elapsed() < Duration::from_secs(20) => {
                std::thread::sleep(Duration::from_millis(2));
            }
            Err(e) => panic!("{e}"),
        }
    };
    let waiter = stage.waiter().unwrap();
    let attached = waiter.attach(&[&plans]).unwrap();
    println!("observing");
    let mut seen = 0;
    let started = Instant::now();
    while seen < count && started.elapsed() < Duration::from_secs(60) {
        if attached.wait(Duration::from_millis(50)).unwrap() == transport::Wake::Shutdown {
            break;
        }
        while let Some(plan) = plans.try_receive().unwrap() {
            println!("plan {}", plan.header.tick);
            seen += 1;
        }
    }
}

fn wait_for_services(ns: &Namespace) {
    let started = Instant::now();
    while list_services(ns).unwrap().is_empty() {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the pipeline did not come up"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn late_and_killed_readers_do_not_disturb_the_run() {
    use std::io::BufRead;
    let sc = scenario(Preset::Tight10, 0.55);
    let reference = run(&sc, &options(Mode::Inproc, Namespace::default())).unwrap();
    let ns = unique_namespace("obs");
    let mut opts = options(Mode::Ipc, ns.clone());
    // the run waits for one observer of the plan before tick 0: the one that will be killed mid-run
    opts.observers = 1;
    let outcome = std::thread::scope(|s| {
        let runner = s.spawn(|| run(&sc, &opts).unwrap());
        wait_for_services(&ns);
        let mut doomed = spawn_observer(&ns, None);
        let mut lines = std::io::BufReader::new(doomed.stdout.take().unwrap()).lines();
        // it is reading plans: the run is under way
        let seen = lines
            .by_ref()
            .map_while(Result::ok)
            .find(|l| l.starts_with("plan 2"));
        assert!(seen.is_some(), "the observer saw no plans");
        // a reader that joins late, then the first one dies mid-run
        let mut late = spawn_observer(&ns, None);
        let _ = doomed.kill();
        let _ = doomed.wait();
        let outcome = runner.join().unwrap();
        let _ = late.kill();
        let _ = late.wait();
        outcome
    });
    assert_eq!(fingerprint(&reference), fingerprint(&outcome));
}

fn scenario_file(sc: &Scenario) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("saarti-pipeline-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!(
        "scenario-{}.toml",
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::write(&path, toml::to_string(sc).unwrap()).unwrap();
    path
}

#[test]
fn a_foreign_payload_layout_is_refused_with_a_clear_error() {
    let ns = unique_namespace("lay");
    let impostor = LayoutImpostor::create(&ns).unwrap();
    let path = scenario_file(&Scenario::default());
    // the publisher stage reads plant/state: it must refuse the service and exit, not read it
    let out = Command::new(env!("CARGO_BIN_EXE_publisher"))
        .args(["--scenario", path.to_str().unwrap(), "--namespace", ns.as_str()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("another payload layout") && stderr.contains("plant/state"),
        "{stderr}"
    );
    // and the runner refuses to start a pipeline in a namespace that is in use
    let out = Command::new(env!("CARGO_BIN_EXE_saarti"))
        .args(["run", "--mode", "ipc", "--namespace", ns.as_str()])
        .output()
        .unwrap();
    assert_ne!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains("in use"));
    drop(impostor);
}

fn child_pid(stage: &str, ns: &Namespace) -> Option<u32> {
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmdline
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).to_string())
            .collect();
        let is_stage = args.first().is_some_and(|a| a.ends_with(&format!("/{stage}")));
        if is_stage
            && args
                .windows(2)
                .any(|w| w[0] == "--namespace" && w[1] == ns.as_str())
        {
            return Some(pid);
        }
    }
    None
}

#[test]
fn a_dying_child_stops_the_run_with_its_name_and_the_next_run_cleans_up() {
    // (with the default `--on-failure restart` the supervisor restarts it instead: tests/faults.rs)
    let ns = unique_namespace("die");
    let dir = std::env::temp_dir().join(format!("saarti-pipeline-{ns}"));
    let runner = Command::new(env!("CARGO_BIN_EXE_saarti"))
        .args([
            "run",
            "--mode",
            "ipc",
            "--clock",
            "realtime",
            "--on-failure",
            "stop",
            "--namespace",
            ns.as_str(),
        ])
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // the runner creates the services before it starts the stages: wait for the checker process itself
    wait_for_services(&ns);
    let started = std::time::Instant::now();
    let pid = loop {
        if let Some(pid) = child_pid("checker", &ns) {
            break pid;
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the checker never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    // once the run has begun (a loaded machine takes a while to connect the five stages): its first ticks
    // are recorded
    while std::fs::read_to_string(dir.join("records.csv")).map_or(0, |t| t.lines().count()) < 3 {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the run did not begin"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .unwrap();
    let out = runner.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("the run failed: checker exited"), "{stderr}");
    // the dead checker's resources are cleaned up at the next start, and the namespace works again
    let sc = scenario(Preset::Tight10, 0.95);
    let again = run(&sc, &options(Mode::Ipc, ns.clone())).unwrap();
    assert!(!again.records.is_empty());
    assert!(list_services(&ns).unwrap().is_empty());
}

#[test]
fn realtime_reports_deadline_misses_and_hops() {
    let ns = unique_namespace("rt");
    let mut opts = options(Mode::Ipc, ns);
    opts.clock = Clock::Realtime;
    let outcome = run(&scenario(Preset::Tight10, 0.95), &opts).unwrap();
    let timing = &outcome.summary.timing;
    assert!(timing.deadline_misses.is_some());
    assert!(timing.hops_us.contains_key("optimizer/plan"));
    // at Ts = 0.1 s a run of n ticks takes about n * 0.1 s of wall time
    assert!(outcome.summary.ticks > 3);
}

#[test]
fn realtime_falls_back_to_the_newest_plan_when_a_plan_is_late() {
    // a 5 ms tick is shorter than a tick's computation on this machine, so plans come late
    let mut sc = scenario(Preset::Tight10, 0.95);
    sc.discretization.ts = 0.005;
    sc.termination.max_time = 0.5;
    let mut opts = options(Mode::Ipc, unique_namespace("late"));
    opts.clock = Clock::Realtime;
    let started = Instant::now();
    let outcome = run(&sc, &opts).unwrap();
    let wall = started.elapsed().as_secs_f64();
    let misses = outcome.summary.timing.deadline_misses.unwrap();
    let ticks = outcome.records.len() as u64;
    assert!(misses > 0, "no deadline miss in {ticks} ticks of 5 ms");
    // every missed tick applied the newest plan's input (or the held command) and says so
    let degraded = outcome.records.iter().filter(|r| r.degraded).count() as u64;
    assert_eq!(degraded, misses, "{degraded} degraded ticks for {misses} misses");
    assert!(
        outcome
            .records
            .iter()
            .filter(|r| r.degraded)
            .all(|r| r.command_source == msg::CommandSource::PreviousPlan as u32
                || r.command_source == msg::CommandSource::Held as u32)
    );
    // the plant kept the wall clock: the ticks took at least their 5 ms each
    assert!(wall >= 0.9 * ticks as f64 * 0.005, "{ticks} ticks in {wall} s");
    for r in &outcome.records {
        assert!(r.fyf_cmd.is_finite() && r.fx_cmd.is_finite(), "tick {}", r.tick);
    }
}
