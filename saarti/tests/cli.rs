//! The command line: bad flags and scenario files end with exit code 2 and a message naming what is wrong;
//! `--json` puts the contract's object on the last stdout line.

use std::process::Command;

fn saarti(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_saarti"))
        .args(args)
        .output()
        .expect("saarti runs")
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).to_string()
}

#[test]
fn unknown_scenario_is_refused() {
    let out = saarti(&["run", "--scenario", "ice-rink"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("unknown scenario `ice-rink`"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn friction_outside_the_range_is_refused() {
    for mu in ["0", "2.5", "-1", "nan"] {
        let out = saarti(&["run", &format!("--mu-act={mu}")]);
        assert_eq!(out.status.code(), Some(2), "mu {mu}");
        assert!(stderr(&out).contains("--mu-act"), "{}", stderr(&out));
    }
}

#[test]
fn negative_obstacle_distance_is_refused() {
    let out = saarti(&["run", "--obstacle-ds=-3"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--obstacle-ds"), "{}", stderr(&out));
}

#[test]
fn unknown_flag_and_strategy_are_usage_errors() {
    assert_eq!(saarti(&["run", "--warp-speed"]).status.code(), Some(2));
    assert_eq!(saarti(&["run", "--strategy", "greedy"]).status.code(), Some(2));
    assert_eq!(
        saarti(&["run", "--namespace", "bad name!"]).status.code(),
        Some(2)
    );
}

fn scenario_file(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("saarti-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn scenario_file_with_a_wrong_field_names_it() {
    let path = scenario_file("wrong.toml", "initial_speed = 15.0\n[vehicle]\nmass = -1500.0\n");
    let out = saarti(&["run", "--scenario", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("vehicle.mass"), "{}", stderr(&out));

    let path = scenario_file("unknown.toml", "initial_sped = 15.0\n");
    let out = saarti(&["run", "--scenario", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("initial_sped"), "{}", stderr(&out));

    let path = scenario_file("type.toml", "[discretization]\nhorizon = \"fifty\"\n");
    let out = saarti(&["run", "--scenario", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("horizon"), "{}", stderr(&out));

    let path = scenario_file("zero.toml", "[discretization]\nhorizon = 0\n");
    let out = saarti(&["run", "--scenario", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("discretization.horizon"),
        "{}",
        stderr(&out)
    );

    let path = scenario_file("band.toml", "[road]\nd_min = 1.0\nd_max = -1.0\n");
    let out = saarti(&["run", "--scenario", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("road.d_max"), "{}", stderr(&out));
}

#[test]
fn a_scenario_file_sets_every_number_and_runs() {
    let path = scenario_file(
        "full.toml",
        "name = \"file-curve\"\ninitial_speed = 12.0\nobstacles = [{ ds = 20.0, d = 1.0 }]\n[road]\nsegments = [{ length = 500.0, curvature = 0.01 }]\n[friction]\npieces = [{ s_start = 0.0, mu = 0.95 }]\n",
    );
    let out = saarti(&["run", "--scenario", path.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap();
    let v: serde_json::Value = serde_json::from_str(last).unwrap();
    assert_eq!(v["scenario"], "file-curve");
    assert_eq!(v["mu_act"], 0.95);
}

#[test]
fn json_summary_holds_the_contract_fields() {
    let dir = std::env::temp_dir().join(format!("saarti-cli-out-{}", std::process::id()));
    let out = saarti(&[
        "run",
        "--mu-act",
        "0.95",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    for key in [
        "scenario",
        "strategy",
        "mu_act",
        "j_cl",
        "accident",
        "collision",
        "off_road",
        "stopped",
        "stop_distance_m",
        "ticks",
        "min_clearance_m",
    ] {
        assert!(!v[key].is_null(), "missing {key} in {v}");
    }
    let timing = &v["timing"];
    for stat in ["p50", "p99", "max"] {
        assert!(timing["cycle_us"][stat].as_f64().unwrap() > 0.0);
        for stage in ["publisher", "sampler", "checker", "optimizer"] {
            assert!(timing["stages_us"][stage][stat].is_number(), "{stage} {stat}");
        }
    }
    let ticks = v["ticks"].as_u64().unwrap() as usize;
    let records = std::fs::read_to_string(dir.join("records.csv")).unwrap();
    assert_eq!(
        records.lines().count(),
        ticks + 1,
        "a header and one row per tick"
    );
    let svg = std::fs::read_to_string(dir.join("run.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("<polygon") && svg.contains("<circle"));
    assert!(dir.join("summary.json").exists() && dir.join("timing.csv").exists());
}
