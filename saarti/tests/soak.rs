//! `saarti soak` with real processes: a lockstep soak runs the study's draws back to back and each episode
//! records what a plain run of its draw does; a realtime soak at Ts = 0.01 s with a fault per restartable
//! stage, corrupt messages and a busy iceoryx2 neighbour commands the vehicle at every tick, records every
//! tick and leaves nothing of its namespace in shared memory.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Instant;

use runtime::record::TickRecord;
use runtime::scenario::{Preset, Scenario};
use runtime::soak::Episodes;
use runtime::{RunOptions, Strategy};
mod common;
use common::{assert_clean, saarti, summary};

fn unique(tag: &str) -> (String, PathBuf) {
    let ns = format!("ts{tag}{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("saarti-soak-{ns}"));
    let _ = std::fs::remove_dir_all(&dir);
    (ns, dir)
}

fn soak(ns: &str, dir: &Path, extra: &[&str]) -> Output {
    saarti()
        .args(["soak", "--namespace", ns, "--json"])
        .arg("--out")
        .arg(dir)
        .args(extra)
        .output()
        .expect("saarti runs")
}

/// Every tick from 0, in order, each with a finite applied command.
fn records(dir: &Path) -> Vec<TickRecord> {
    let mut reader = csv::Reader::from_path(dir.join("records.csv")).expect("records.csv");
    let rows: Vec<TickRecord> = reader.deserialize().map(|r| r.unwrap()).collect();
    for (t, r) in rows.iter().enumerate() {
        assert_eq!(r.tick, t as u64, "records skip a tick");
        assert!(
            r.fyf_cmd.is_finite() && r.fx_cmd.is_finite(),
            "tick {t}: no command"
        );
    }
    rows
}

/// A record without its tick (an episode's ticks are counted from the soak's start).
fn content(r: &TickRecord) -> String {
    format!("{:?}", TickRecord { tick: 0, ..*r })
}

#[test]
fn a_lockstep_soak_runs_the_study_draws_and_each_episode_records_what_a_plain_run_of_it_does() {
    let (ns, dir) = unique("ls");
    let args = [
        "--seconds",
        "8",
        "--scenario",
        "tight-10",
        "--clock",
        "lockstep",
        "--seed",
        "5",
    ];
    let out = soak(&ns, &dir, &args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&out);
    assert_eq!(s["end"], "horizon");
    assert_eq!(s["ticks"], 80);
    assert_eq!(s["uncommanded_ticks"], 0);
    assert_eq!(s["services_left"], 0);
    let rows = records(&dir);
    assert_eq!(rows.len(), 80);
    // the episodes: the time restarts at 0
    let starts: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].time == 0.0).collect();
    assert!(starts.len() >= 3, "episodes begin at {starts:?}");
    assert_eq!(s["episodes"], starts.len() as u64);
    let episodes = Episodes::new(&Scenario::preset(Preset::Tight10), 5);
    for (k, pair) in starts.windows(2).enumerate() {
        let (first, next) = (pair[0], pair[1]);
        // the last tick of an episode is its reset: the plant started the next one instead of applying it
        let soaked: Vec<String> = rows[first..next - 1].iter().map(content).collect();
        let plain = runtime::run(
            &episodes.scenario(k as u64),
            &RunOptions::inproc(Strategy::SaaRti),
        )
        .unwrap();
        let want: Vec<String> = plain.records.iter().map(content).collect();
        assert_eq!(soaked, want, "episode {k} differs from a plain run of its draw");
        // ... and its state is the plain run's final state
        let last = plain.messages.states.last().unwrap();
        assert_eq!(
            (rows[next - 1].s, rows[next - 1].vx),
            (last.state[0], last.state[4])
        );
    }
    // the same seed, the same soak
    let (ns2, dir2) = unique("ls2");
    let again = soak(&ns2, &dir2, &args);
    assert!(again.status.success());
    assert_eq!(
        std::fs::read_to_string(dir.join("records.csv")).unwrap(),
        std::fs::read_to_string(dir2.join("records.csv")).unwrap()
    );
    assert_clean(&ns);
    assert_clean(&ns2);
}

#[test]
fn a_realtime_soak_with_a_fault_per_stage_and_corrupt_messages_beside_a_busy_neighbour_commands_every_tick_and_leaves_nothing()
 {
    let (ns, dir) = unique("rt");
    let neighbour = format!("{ns}fl");
    // another application flooding a service of its own beside the pipeline
    let flood = saarti()
        .args(["flood", "--namespace", &neighbour, "--seconds", "40"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let out = soak(
        &ns,
        &dir,
        &[
            "--seconds",
            "20",
            "--ts",
            "0.01",
            "--scenario",
            "curve-15",
            "--inject",
            "kill:publisher,corrupt:plant/state,term:sampler,stall:checker+0.5,kill:optimizer,corrupt:sampler/candidates",
            "--fault-every",
            "3",
        ],
    );
    let wall = started.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let s = summary(&out);
    assert_eq!(s["end"], "horizon", "{s}");
    assert_eq!(s["ticks"], 2000);
    assert_eq!(s["uncommanded_ticks"], 0);
    let rows = records(&dir);
    assert_eq!(rows.len(), 2000);
    // one fault per restartable stage and two corrupt messages, each injected where the schedule says
    let faults = s["faults"].as_array().unwrap();
    let hit: Vec<(&str, &str, u64)> = faults
        .iter()
        .map(|f| {
            (
                f["kind"].as_str().unwrap(),
                f["stage"].as_str().unwrap(),
                f["at_tick"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        hit.iter().map(|(k, st, _)| (*k, *st)).collect::<Vec<_>>(),
        [
            ("kill", "publisher"),
            ("corrupt", "plant"),
            ("term", "sampler"),
            ("stall", "checker"),
            ("kill", "optimizer"),
            ("corrupt", "sampler")
        ]
    );
    for (i, (_, stage, at)) in hit.iter().enumerate() {
        assert!(
            (300 * (i as u64 + 1)..300 * (i as u64 + 1) + 5).contains(at),
            "{stage} at {at}"
        );
    }
    assert_eq!(s["faults_by_kind"]["corrupt"], 2, "{s}");
    // every fault is noticed and over: a corrupt message refused by its readers, a dead or stopped stage
    // restarted, once each (no restart storm)
    for f in faults {
        assert!(f["detected_tick"].is_u64() && f["recovered_tick"].is_u64(), "{f}");
    }
    assert_eq!(s["unrecovered_faults"], 0, "{s}");
    assert_eq!(s["restarts"], 4, "one restart per kill, term and stall: {s}");
    // the stopped checker within two ticks
    let stall = &faults[3];
    assert!(
        stall["detected_tick"].as_u64().unwrap() <= stall["at_tick"].as_u64().unwrap() + 2,
        "{stall}"
    );
    // counted, not asserted: a loaded 2-core machine misses deadlines at Ts = 0.01 s
    eprintln!(
        "soak: {} restarts, {} deadline misses, {} degraded ticks, {} episodes, recovery {:?} ticks, {:.1} s wall",
        s["restarts"],
        s["deadline_misses"],
        s["degraded_ticks"],
        s["episodes"],
        faults
            .iter()
            .map(|f| f["recovery_ticks"].clone())
            .collect::<Vec<_>>(),
        wall.as_secs_f64()
    );
    assert!(
        s["memory_start"]["processes"].as_array().unwrap().len() >= 6,
        "{s}"
    );
    assert!(s["memory_end"]["processes"].as_array().unwrap().len() >= 6, "{s}");
    // the cycle's percentiles, kept in bounded memory (runtime::record::StreamingPercentiles)
    let cycle = |p: &str| s["cycle_us"][p].as_f64().unwrap();
    assert!(
        cycle("p50") > 0.0 && cycle("p50") <= cycle("p99") && cycle("p99") <= cycle("max"),
        "{s}"
    );
    assert_eq!(s["services_left"], 0);
    assert_clean(&ns);
    // the neighbour flooded throughout
    let flood_pid = flood.id().to_string();
    Command::new("kill").args(["-TERM", &flood_pid]).status().unwrap();
    let flooded = flood.wait_with_output().unwrap();
    let report = String::from_utf8_lossy(&flooded.stdout);
    let sent: u64 = report
        .split("sent ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("flood: {report} {}", String::from_utf8_lossy(&flooded.stderr)));
    assert!(sent > 100_000, "the neighbour sent only {sent} messages");
    assert_clean(&neighbour);
}

#[test]
fn bad_soak_flags_are_refused_with_exit_2_naming_the_flag() {
    for (args, names) in [
        (vec!["--seconds", "0"], "--seconds"),
        (vec!["--seconds", "nan"], "--seconds"),
        (vec!["--seconds", "10", "--fault-every", "-1"], "--fault-every"),
        (vec!["--seconds", "10", "--inject", "kill:publisher@3"], "@T"),
        (vec!["--seconds", "10", "--inject", "corrupt:nowhere"], "nowhere"),
        (vec!["--seconds", "10", "--inject", "kill:nobody"], "nobody"),
        (vec!["--seconds", "100", "--inject", "stall:checker+40"], "stall"),
        (
            vec![
                "--seconds",
                "10",
                "--inject",
                "kill:sampler",
                "--fault-every",
                "20",
            ],
            "--fault-every",
        ),
        (vec!["--seconds", "10", "--ts", "5"], "--ts"),
        (vec!["--seconds", "10", "--clock", "fast"], "--clock"),
    ] {
        let out = saarti().arg("soak").args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(names), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}
