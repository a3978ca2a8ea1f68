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

/// `saarti ARGS`, which must be refused as a usage error (exit 2); its stderr.
fn usage_error(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_saarti"))
        .args(args)
        .output()
        .expect("saarti runs");
    assert_eq!(out.status.code(), Some(2), "{args:?}");
    String::from_utf8_lossy(&out.stderr).into_owned()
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
        usage_error(&args);
    }
    let missing = dir("nothing-here");
    // merge reads each shard's manifest first, and names the file it misses
    let stderr = usage_error(&["merge", p(&missing)]);
    assert!(
        stderr.contains("nothing-here") && stderr.contains("manifest.json"),
        "{stderr}"
    );
}

#[test]
fn feasibility_study_rejects_zero_runs_per_cell() {
    let stderr = usage_error(&["feasibility", "--study", "--runs-per-cell", "0"]);
    assert!(stderr.contains("--runs-per-cell"), "{stderr}");
}

#[test]
fn feasibility_draw_flags_need_study() {
    // without --study the draws would be ignored: a usage error naming the flag that is missing
    for args in [
        vec!["feasibility", "--runs-per-cell", "3"],
        vec!["feasibility", "--seed", "7"],
        vec!["feasibility", "--jobs", "1"],
    ] {
        let stderr = usage_error(&args);
        assert!(stderr.contains("--study"), "{args:?}: {stderr}");
    }
}

#[test]
fn feasibility_study_refuses_the_flags_of_one_run() {
    // with --study the one run's flags would be ignored: a usage error naming both
    for flag in [
        ["--scenario", "tight-10"],
        ["--mu-act", "0.6"],
        ["--obstacle-ds", "20"],
        ["--obstacle-d", "-0.5"],
        ["--strategy", "non-adaptive"],
    ] {
        let stderr = usage_error(&["feasibility", "--study", "--runs-per-cell", "1", flag[0], flag[1]]);
        assert!(
            stderr.contains("--study") && stderr.contains(flag[0]),
            "{flag:?}: {stderr}"
        );
    }
}

/// `saarti montecarlo` with the environment of a scheduler's task (and nothing of the runner's own).
fn scheduled(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_saarti"));
    command.args(args);
    for var in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "JOB_COMPLETION_INDEX",
    ] {
        command.env_remove(var);
    }
    command.envs(env.iter().copied()).output().expect("saarti runs")
}

/// The environment variables of one task.
type TaskEnv = Vec<(&'static str, &'static str)>;

const STUDY_FILES: [&str; 3] = ["runs.csv", "summary.json", "table.txt"];

fn same_files(a: &Path, b: &Path) {
    for name in STUDY_FILES {
        let (x, y) = (
            std::fs::read(a.join(name)).unwrap(),
            std::fs::read(b.join(name)).unwrap(),
        );
        assert!(
            x == y,
            "{} and {} differ",
            a.join(name).display(),
            b.join(name).display()
        );
    }
}

#[test]
fn shards_from_slurm_and_kubernetes_merge_into_the_single_process_table_byte_for_byte() {
    let study = [
        "montecarlo",
        "--runs-per-cell",
        "2",
        "--seed",
        "11",
        "--jobs",
        "2",
    ];
    let single = dir("auto-single");
    let mut args = study.to_vec();
    args.extend(["--out", p(&single)]);
    saarti(&args);

    // Slurm numbers an array from SLURM_ARRAY_TASK_MIN (here 1..2); Kubernetes Indexed Jobs from 0
    let schedulers: [(&str, [TaskEnv; 2]); 2] = [
        (
            "slurm",
            [
                vec![("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_MIN", "1")],
                vec![("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_MIN", "1")],
            ],
        ),
        (
            "k8s",
            [
                vec![("JOB_COMPLETION_INDEX", "0")],
                vec![("JOB_COMPLETION_INDEX", "1")],
            ],
        ),
    ];
    for (name, tasks) in &schedulers {
        let shards: Vec<PathBuf> = (1..=2).map(|k| dir(&format!("auto-{name}-{k}"))).collect();
        for (task, out) in tasks.iter().zip(&shards) {
            let mut args = study.to_vec();
            args.extend(["--shard", "auto", "--shards", "2", "--out", p(out)]);
            let run = scheduled(&args, task);
            assert!(
                run.status.success(),
                "{name} {task:?}: {}",
                String::from_utf8_lossy(&run.stderr)
            );
        }
        let merged = dir(&format!("auto-{name}-merged"));
        let merge = scheduled(
            &[
                "merge",
                p(&shards[0]),
                p(&shards[1]),
                "--runs-per-cell",
                "2",
                "--seed",
                "11",
                "--out",
                p(&merged),
            ],
            &[],
        );
        assert!(
            merge.status.success(),
            "{}",
            String::from_utf8_lossy(&merge.stderr)
        );
        same_files(&merged, &single);

        // a retried task rewrites its files with the same bytes
        let before: Vec<Vec<u8>> = STUDY_FILES
            .iter()
            .map(|f| std::fs::read(shards[0].join(f)).unwrap())
            .collect();
        let mut args = study.to_vec();
        args.extend(["--shard", "auto", "--shards", "2", "--out", p(&shards[0])]);
        let retry = scheduled(&args, &tasks[0]);
        assert!(retry.status.success());
        for (f, old) in STUDY_FILES.iter().zip(before) {
            assert!(
                std::fs::read(shards[0].join(f)).unwrap() == old,
                "{name}: retried {f} differs"
            );
        }
        let leftovers: Vec<_> = std::fs::read_dir(&shards[0])
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            // a shard's folder holds the study's files and its manifest (what merge checks)
            .filter(|n| !STUDY_FILES.contains(&n.as_str()) && n != "manifest.json")
            .collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    }
}

#[test]
fn shard_auto_without_a_scheduler_or_outside_the_array_is_a_usage_error() {
    let base = [
        "montecarlo",
        "--runs-per-cell",
        "1",
        "--shard",
        "auto",
        "--shards",
        "4",
    ];
    for (env, needle) in [
        (vec![], "neither SLURM_ARRAY_TASK_ID"),
        (
            vec![("SLURM_ARRAY_TASK_ID", "4")],
            "SLURM_ARRAY_TASK_ID=4 (SLURM_ARRAY_TASK_MIN=unset, taken as 0) gives shard 5, outside 1..=4",
        ),
        (
            vec![("JOB_COMPLETION_INDEX", "9")],
            "JOB_COMPLETION_INDEX=9 gives shard 10",
        ),
        (vec![("JOB_COMPLETION_INDEX", "-1")], "is not a whole number"),
    ] {
        let out = scheduled(&base, &env);
        assert_eq!(out.status.code(), Some(2), "{env:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{env:?}: {stderr}");
    }
    for args in [
        vec!["montecarlo", "--shard", "auto"],
        vec!["montecarlo", "--shard", "1/2", "--shards", "2"],
        vec!["montecarlo", "--shards", "2"],
    ] {
        let out = scheduled(&args, &[("JOB_COMPLETION_INDEX", "0")]);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("--shard"),
            "{args:?}"
        );
    }
}

/// The study on the distributions of scenarios/montecarlo/ (docs/RESULTS.md, "Other distributions"): each
/// file is a valid base, every run of it completes (no error), and its ranges reach the runs: every obstacle
/// drawn within them, every road at the file's friction.
#[test]
fn the_example_distributions_are_bases_the_study_runs_on() {
    let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/montecarlo");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&folder)
        .expect("scenarios/montecarlo")
        .map(|e| e.unwrap().path())
        .filter(|f| f.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 4, "{files:?}");
    for file in &files {
        // the file's ranges as the program reads them (the defaults where it leaves one out)
        let ranges = runtime::scenario::Scenario::load(p(file))
            .expect("a valid base")
            .montecarlo;
        let (ds, d) = (ranges.obstacle_ds, ranges.obstacle_d);
        let (mu_wet, mu_dry) = (ranges.mu_wet, ranges.mu_dry);
        let out = dir(&format!("base-{}", file.file_stem().unwrap().to_str().unwrap()));
        let table = last_json(&saarti(&[
            "montecarlo",
            "--base",
            p(file),
            "--runs-per-cell",
            "1",
            "--json",
            "--out",
            p(&out),
        ]));
        assert_eq!(table["runs"], 3 * 2 * 2, "{file:?}");
        assert_eq!(table["cells"].as_array().unwrap().len(), 16, "{file:?}");
        let runs = std::fs::read_to_string(out.join("runs.csv")).unwrap();
        let mut lines = runs.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let (i_ds, i_d) = (column("obstacle_ds"), column("obstacle_d"));
        let (i_road, i_mu, i_error) = (column("road"), column("mu_act"), column("error"));
        for line in lines {
            let fields: Vec<&str> = line.split(',').collect();
            assert_eq!(fields.len(), header.len(), "{file:?}: {line}");
            assert!(fields[i_error].is_empty(), "{file:?}: a run failed: {line}");
            let mu: f64 = fields[i_mu].parse().unwrap();
            let want = if fields[i_road] == "wet" { mu_wet } else { mu_dry };
            assert_eq!(mu, want, "{file:?}: {} road at mu {mu}", fields[i_road]);
            let (run_ds, run_d): (f64, f64) = (fields[i_ds].parse().unwrap(), fields[i_d].parse().unwrap());
            assert!(
                (ds[0]..=ds[1]).contains(&run_ds) && (d[0]..=d[1]).contains(&run_d),
                "{file:?}: obstacle at ({run_ds}, {run_d}) outside {ds:?} x {d:?}"
            );
        }
        std::fs::remove_dir_all(&out).unwrap();
    }
}
