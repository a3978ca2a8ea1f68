//! MCAP recordings through the command line: `run --out` writes run.mcap (not with `--mcap off`), `replay`
//! reproduces every tick of it and names the tick of an altered plan, bad files are refused with exit code 2,
//! and `record` beside a live lockstep pipeline writes the channels of the run's own recording, refuses a
//! foreign payload layout, missing services and a scenario other than the pipeline's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use transport::{Endpoint, LayoutImpostor, Namespace, WaitMode};

static COUNTER: AtomicU32 = AtomicU32::new(0);

fn unique_namespace(tag: &str) -> Namespace {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Namespace::new(&format!("r{tag}{}x{n}", std::process::id())).unwrap()
}

fn dir(name: &str) -> PathBuf {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let d = std::env::temp_dir().join(format!("saarti-rec-test-{}-{n}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn saarti(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_saarti"))
        .args(args)
        .output()
        .expect("saarti runs")
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn ticks_of(dir: &Path) -> usize {
    let records = std::fs::read_to_string(dir.join("records.csv")).unwrap();
    records.lines().count() - 1
}

/// Every message of a file by topic, in file order.
fn messages(path: &Path) -> BTreeMap<String, Vec<Vec<u8>>> {
    let bytes = std::fs::read(path).unwrap();
    let mut out: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        out.entry(m.channel.topic.clone())
            .or_default()
            .push(m.data.into_owned());
    }
    out
}

fn json_messages(all: &BTreeMap<String, Vec<Vec<u8>>>, topic: &str) -> Vec<serde_json::Value> {
    all[topic]
        .iter()
        .map(|d| serde_json::from_slice(d).unwrap())
        .collect()
}

/// Copy `from` to `to`, letting `change` rewrite a message's data (given its topic and index on it).
fn rewrite(from: &Path, to: &Path, change: impl Fn(&str, usize, &mut Vec<u8>)) {
    let bytes = std::fs::read(from).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(to).unwrap());
    let mut writer = mcap::WriteOptions::new().compression(None).create(file).unwrap();
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let mut m = m.unwrap();
        let index = seen.entry(m.channel.topic.clone()).or_default();
        let mut data = m.data.to_vec();
        change(&m.channel.topic, *index, &mut data);
        *index += 1;
        m.data = data.into();
        writer.write(&m).unwrap();
    }
    writer.finish().unwrap();
}

#[test]
fn a_run_writes_its_recording_and_replay_reproduces_every_tick() {
    let out = dir("run");
    let run = saarti(&["run", "--scenario", "tight-10", "--out", p(&out)]);
    assert!(run.status.success(), "{}", text(&run));
    let file = out.join("run.mcap");
    assert!(file.exists());
    let ticks = ticks_of(&out);

    let replay = saarti(&["replay", p(&file), "--json"]);
    assert_eq!(replay.status.code(), Some(0), "{}", text(&replay));
    let stdout = String::from_utf8_lossy(&replay.stdout).to_string();
    let result: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(result["checked"], ticks as u64, "{stdout}");
    assert_eq!(result["reproduced"], true);
    assert!(stdout.contains("reproduced bit for bit"), "{stdout}");

    // one plan altered in its last bit: replay names its tick and exits 1
    let altered = out.join("altered.mcap");
    let offset = 32; // PlanMsg.input[0], after the 32-byte MsgHeader
    rewrite(&file, &altered, |topic, index, data| {
        if topic == "/saarti/raw/optimizer/plan" && index == 5 {
            data[offset] ^= 1;
        }
    });
    let replay = saarti(&["replay", p(&altered)]);
    assert_eq!(replay.status.code(), Some(1), "{}", text(&replay));
    let said = text(&replay);
    assert!(said.contains("tick 5 differs: plan: input[0]"), "{said}");
    assert!(!said.contains("tick 4 differs"), "{said}");

    let quiet = dir("no-mcap");
    let run = saarti(&[
        "run",
        "--scenario",
        "tight-10",
        "--out",
        p(&quiet),
        "--mcap",
        "off",
    ]);
    assert!(run.status.success(), "{}", text(&run));
    assert!(quiet.join("records.csv").exists() && !quiet.join("run.mcap").exists());
}

#[test]
fn bad_recordings_are_refused_with_exit_code_2() {
    let out = dir("bad");
    let run = saarti(&["run", "--scenario", "straight-20", "--out", p(&out)]);
    assert!(run.status.success(), "{}", text(&run));
    let file = out.join("run.mcap");

    let missing = out.join("nothing-here.mcap");
    let not_mcap = out.join("records.csv");
    let truncated = out.join("truncated.mcap");
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    // a raw plan one byte short: not a PlanMsg of this build
    let short = out.join("short.mcap");
    rewrite(&file, &short, |topic, index, data| {
        if topic == "/saarti/raw/optimizer/plan" && index == 2 {
            data.pop();
        }
    });
    // the scenario's TOML with a value out of range
    let bad_scenario = out.join("bad-scenario.mcap");
    rewrite(&file, &bad_scenario, |topic, _, data| {
        if topic == "/saarti/scenario" {
            let mut value: serde_json::Value = serde_json::from_slice(data).unwrap();
            let toml = value["scenario_toml"].as_str().unwrap().to_string();
            let changed = toml.replacen("initial_speed = 20.0", "initial_speed = -3.0", 1);
            assert_ne!(toml, changed, "the scenario names its initial speed");
            value["scenario_toml"] = changed.into();
            *data = serde_json::to_vec(&value).unwrap();
        }
    });
    for (path, needle) in [
        (&missing, "cannot read"),
        (&not_mcap, "is not a readable MCAP file"),
        (&truncated, "MCAP"),
        (&short, "message 2 of /saarti/raw/optimizer/plan"),
        (&bad_scenario, "initial_speed"),
    ] {
        let replay = saarti(&["replay", p(path)]);
        assert_eq!(
            replay.status.code(),
            Some(2),
            "{}: {}",
            path.display(),
            text(&replay)
        );
        assert!(
            text(&replay).contains(needle),
            "{}: {}",
            path.display(),
            text(&replay)
        );
    }
}

fn spawn_record(ns: &Namespace, file: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_saarti"))
        .args([
            "record",
            "--namespace",
            ns.as_str(),
            "--out",
            p(file),
            "--timeout",
            "60",
        ])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("saarti record starts")
}

fn wait_with_timeout(mut child: Child, limit: Duration) -> Output {
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > limit {
            let _ = child.kill();
            panic!("`saarti record` did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn record_beside_a_live_lockstep_pipeline_writes_the_runs_own_channels() {
    let ns = unique_namespace("live");
    let out = dir("live");
    let recorded = out.join("recorded.mcap");
    // the recorder first: it waits for the services; the pipeline waits for it (--observers 1)
    let recorder = spawn_record(&ns, &recorded, &["--scenario", "curve-15", "--mu-act", "0.95"]);
    std::thread::sleep(Duration::from_millis(300));
    let run = saarti(&[
        "run",
        "--mode",
        "ipc",
        "--namespace",
        ns.as_str(),
        "--observers",
        "1",
        "--mu-act",
        "0.95",
        "--out",
        p(&out.join("run")),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let record = wait_with_timeout(recorder, Duration::from_secs(60));
    assert!(record.status.success(), "{}", text(&record));
    let ticks = ticks_of(&out.join("run"));
    assert!(
        text(&record).contains(&format!("recorded {ticks} ticks")),
        "{}",
        text(&record)
    );

    let own = messages(&out.join("run").join("run.mcap"));
    let theirs = messages(&recorded);
    for topic in [
        "/saarti/state",
        "/saarti/plan",
        "/saarti/command",
        "/saarti/warm_start",
        "/saarti/candidates",
        "/saarti/scene",
        "/saarti/road",
    ] {
        let (a, b) = (json_messages(&own, topic), json_messages(&theirs, topic));
        let expected = if topic == "/saarti/road" { 1 } else { ticks };
        assert_eq!(a.len(), expected, "{topic}");
        assert_eq!(a, b, "{topic}: the recorder's messages differ from the run's own");
    }
    for (i, (a, b)) in json_messages(&own, "/saarti/state")
        .iter()
        .zip(json_messages(&theirs, "/saarti/state"))
        .enumerate()
    {
        assert_eq!(a["tick"], i as u64);
        assert_eq!(a["s"], b["s"]);
    }
    // the raw plans are the same payloads but for when they were published and how long they took
    let (a, b) = (
        &own["/saarti/raw/optimizer/plan"],
        &theirs["/saarti/raw/optimizer/plan"],
    );
    assert_eq!(a.len(), ticks);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x[..8], y[..8]);
        assert_eq!(x[24..], y[24..]);
    }
    // the telemetry was recorded too: every tick has its stages' compute times
    for t in json_messages(&theirs, "/saarti/timing") {
        assert!(t["optimizer_us"].as_f64().is_some_and(|us| us > 0.0), "{t}");
    }
    let replay = saarti(&["replay", p(&recorded)]);
    assert_eq!(replay.status.code(), Some(0), "{}", text(&replay));
}

#[test]
fn record_refuses_missing_services_a_foreign_layout_and_another_scenario() {
    // nothing in the namespace
    let ns = unique_namespace("none");
    let out = dir("refuse");
    let missing = saarti(&[
        "record",
        "--namespace",
        ns.as_str(),
        "--out",
        p(&out.join("x.mcap")),
        "--timeout",
        "1",
    ]);
    assert_eq!(missing.status.code(), Some(1), "{}", text(&missing));
    assert!(
        text(&missing).contains(&format!("{ns}/plant/state")) && text(&missing).contains("within 1 s"),
        "{}",
        text(&missing)
    );
    assert!(!out.join("x.mcap").exists());

    // every service there, but plant/state of another layout (another build)
    let ns = unique_namespace("layout");
    let impostor = LayoutImpostor::create(&ns).unwrap();
    let (other, _) = Endpoint::open(&ns, "other", WaitMode::Event).unwrap();
    let _scene = other.outbox::<msg::SceneMsg>().unwrap();
    let _warm = other.outbox::<msg::WarmStartMsg>().unwrap();
    let _telemetry = other.outbox::<msg::TelemetryMsg>().unwrap();
    let _plan = other.outbox::<msg::PlanMsg>().unwrap();
    let foreign = saarti(&[
        "record",
        "--namespace",
        ns.as_str(),
        "--out",
        p(&out.join("y.mcap")),
        "--timeout",
        "10",
    ]);
    assert_eq!(foreign.status.code(), Some(1), "{}", text(&foreign));
    assert!(
        text(&foreign).contains(&format!(
            "service {ns}/plant/state carries another payload layout"
        )),
        "{}",
        text(&foreign)
    );
    drop(impostor);

    // a live pipeline with another obstacle than the recorder was told
    let ns = unique_namespace("scen");
    let recorder = spawn_record(&ns, &out.join("z.mcap"), &["--obstacle-ds", "25"]);
    std::thread::sleep(Duration::from_millis(300));
    let run = saarti(&[
        "run",
        "--mode",
        "ipc",
        "--namespace",
        ns.as_str(),
        "--observers",
        "1",
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let record = wait_with_timeout(recorder, Duration::from_secs(60));
    assert_eq!(record.status.code(), Some(2), "{}", text(&record));
    assert!(
        text(&record).contains("does not run the scenario given"),
        "{}",
        text(&record)
    );
}
