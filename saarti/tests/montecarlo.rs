//! A reduced Monte Carlo study end to end through the command line: the table's structure, the files, the
//! same table from two shards merged, and the same table for any number of jobs.

use std::path::{Path, PathBuf};
use std::process::Command;

fn saarti(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_saarti"))
        .args(args)
        .output()
        .expect("saarti runs");
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn last_json(stdout: &str) -> serde_json::Value {
    serde_json::from_str(stdout.lines().last().unwrap()).unwrap()
}

fn dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("saarti-mc-test-{}-{name}", std::process::id()))
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[test]
fn a_reduced_study_has_the_table_structure_and_shards_merge_into_it() {
    let full = dir("full");
    let stdout = saarti(&[
        "montecarlo",
        "--runs-per-cell",
        "2",
        "--seed",
        "7",
        "--jobs",
        "2",
        "--json",
        "--out",
        p(&full),
    ]);
    assert!(stdout.contains("wet road: mu_act = 0.55") && stdout.contains("dry road: mu_act = 0.95"));
    let table = last_json(&stdout);
    assert_eq!(table["runs"], 3 * 2 * 2 * 2);
    let cells = table["cells"].as_array().unwrap();
    // (3 initial conditions + "all") x 2 roads x 2 strategies
    assert_eq!(cells.len(), 16);
    for cell in cells {
        for key in [
            "road",
            "mu_act",
            "strategy",
            "initial_condition",
            "n",
            "j_cl_mean",
            "p_acc",
            "p_acc_ci95",
            "j_cl_median",
        ] {
            assert!(cell.get(key).is_some(), "missing {key} in {cell}");
        }
        let n = cell["n"].as_u64().unwrap();
        let expected = if cell["initial_condition"] == "all" { 6 } else { 2 };
        assert_eq!(n, expected, "{cell}");
        let p_acc = cell["p_acc"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p_acc));
        assert!(["wet", "dry"].contains(&cell["road"].as_str().unwrap()));
        assert!(["saa-rti", "non-adaptive"].contains(&cell["strategy"].as_str().unwrap()));
    }
    assert_eq!(table["paired_tests"].as_array().unwrap().len(), 8);
    let runs = std::fs::read_to_string(full.join("runs.csv")).unwrap();
    assert_eq!(runs.lines().count(), 1 + 24);
    assert!(full.join("summary.json").exists() && full.join("table.txt").exists());

    // two shards, merged, give the same table; so does one job
    let (a, b) = (dir("shard1"), dir("shard2"));
    saarti(&[
        "montecarlo",
        "--runs-per-cell",
        "2",
        "--seed",
        "7",
        "--shard",
        "1/2",
        "--out",
        p(&a),
    ]);
    saarti(&[
        "montecarlo",
        "--runs-per-cell",
        "2",
        "--seed",
        "7",
        "--shard",
        "2/2",
        "--out",
        p(&b),
    ]);
    let merged = last_json(&saarti(&[
        "merge",
        p(&a),
        p(&b),
        "--runs-per-cell",
        "2",
        "--seed",
        "7",
        "--json",
    ]));
    assert_eq!(merged, table);
    let serial = last_json(&saarti(&[
        "montecarlo",
        "--runs-per-cell",
        "2",
        "--seed",
        "7",
        "--jobs",
        "1",
        "--json",
    ]));
    assert_eq!(serial, table);
}

#[test]
fn bad_study_flags_are_usage_errors() {
    for args in [
        vec!["montecarlo", "--shard", "3/2"],
        vec!["montecarlo", "--shard", "x"],
        vec!["montecarlo", "--runs-per-cell", "0"],
        vec!["compare-sss", "--runs", "0"],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_saarti"))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
    }
    let missing = dir("nothing-here");
    let out = Command::new(env!("CARGO_BIN_EXE_saarti"))
        .args(["merge", p(&missing)])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("runs.csv"));
}
