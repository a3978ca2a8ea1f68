//! The Monte Carlo study of the paper's Table II, the SAA-RTI vs SSS-MPC comparison, and their tables.
//!
//! Every run is one closed loop in this process ([`runtime::inproc::run_inproc`]); runs are spread over a rayon
//! pool and collected in a fixed order, and each obstacle draw comes from its own ChaCha8 stream seeded by
//! `(seed, initial condition, draw)`, so the same seed gives the same table on any machine and for any
//! number of jobs or shards. Both strategies and both road conditions see the same obstacle draws.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::StudyError;
use crate::output::{OutputError, ensure_dir, write_atomically, write_csv, write_text};
use crate::stats::{Estimate, mcnemar_exact, mean_ci, proportion_ci};
use runtime::scenario::{Preset, Scenario};
use runtime::{RunOptions, Strategy};

pub use runtime::draws::{ObstacleDraw, RoadCondition, obstacle_draw};

/// One run of the study, as written to `runs.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    pub initial_condition: String,
    pub road: String,
    pub mu_act: f64,
    pub strategy: String,
    pub draw: usize,
    pub obstacle_ds: f64,
    pub obstacle_d: f64,
    pub j_cl: f64,
    /// The slack part of J_cl.
    pub j_cl_slack: f64,
    pub accident: bool,
    pub collision: bool,
    pub off_road: bool,
    pub stopped: bool,
    pub ticks: u64,
    pub stop_distance_m: f64,
    pub min_clearance_m: f64,
    pub fallbacks: u64,
    pub infeasible_ticks: u64,
    /// See [`runtime::summary::RunSummary::min_plan_clearance_m`] and `plan_overlap_ticks`.
    pub min_plan_clearance_m: f64,
    pub plan_overlap_ticks: u64,
    /// Empty unless the run could not be carried out (then it counts as neither accident nor cost).
    pub error: String,
}

/// One run to do.
#[derive(Debug, Clone, Copy)]
pub struct RunSpec {
    pub preset: Preset,
    pub road: RoadCondition,
    pub strategy: Strategy,
    pub draw: usize,
    pub obstacle: ObstacleDraw,
}

/// The scenario of one run: the preset's initial condition, the road condition, one obstacle.
pub fn run_scenario(base: &Scenario, spec: &RunSpec) -> Scenario {
    let preset = Scenario::preset(spec.preset);
    let mut sc = base.clone();
    sc.name = preset.name.clone();
    sc.initial_speed = preset.initial_speed;
    sc.road = preset.road.clone();
    runtime::draws::with_draw(&sc, spec.road, spec.obstacle)
}

/// Carry out one run.
pub fn execute(base: &Scenario, spec: &RunSpec) -> RunRow {
    let sc = run_scenario(base, spec);
    let mut row = RunRow {
        initial_condition: spec.preset.name().to_string(),
        road: spec.road.name().to_string(),
        mu_act: spec.road.mu(base),
        strategy: spec.strategy.name().to_string(),
        draw: spec.draw,
        obstacle_ds: spec.obstacle.ds,
        obstacle_d: spec.obstacle.d,
        j_cl: f64::NAN,
        j_cl_slack: f64::NAN,
        accident: false,
        collision: false,
        off_road: false,
        stopped: false,
        ticks: 0,
        stop_distance_m: f64::NAN,
        min_clearance_m: f64::NAN,
        fallbacks: 0,
        infeasible_ticks: 0,
        min_plan_clearance_m: f64::NAN,
        plan_overlap_ticks: 0,
        error: String::new(),
    };
    match runtime::inproc::run_inproc(&sc, &RunOptions::inproc(spec.strategy)) {
        Ok(outcome) => {
            let s = outcome.summary;
            row.j_cl = s.j_cl;
            row.j_cl_slack = s.j_cl_slack;
            row.accident = s.accident;
            row.collision = s.collision;
            row.off_road = s.off_road;
            row.stopped = s.stopped;
            row.ticks = s.ticks;
            row.stop_distance_m = s.stop_distance_m;
            row.min_clearance_m = s.min_clearance_m;
            row.fallbacks = s.fallbacks;
            row.infeasible_ticks = s.infeasible_ticks;
            row.min_plan_clearance_m = s.min_plan_clearance_m;
            row.plan_overlap_ticks = s.plan_overlap_ticks;
        }
        Err(e) => row.error = e.to_string(),
    }
    row
}

/// Run `specs` on `jobs` threads (0: all cores), in order, with a progress bar on a terminal.
pub fn execute_all(base: &Scenario, specs: &[RunSpec], jobs: usize) -> Result<Vec<RunRow>, StudyError> {
    let bar = indicatif::ProgressBar::new(specs.len() as u64);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} runs, eta {eta}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    let done = AtomicU64::new(0);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    let rows = pool.install(|| {
        specs
            .par_iter()
            .map(|spec| {
                let row = execute(base, spec);
                bar.set_position(done.fetch_add(1, Ordering::Relaxed) + 1);
                row
            })
            .collect::<Vec<_>>()
    });
    bar.finish_and_clear();
    Ok(rows)
}

/// A slice `k` of `n` (1-based `k`) of the draws `0..runs`: contiguous, sizes differing by at most one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub fn parse(text: &str) -> Result<Self, StudyError> {
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| StudyError::BadInput(format!("--shard takes K/N, got `{text}`")))?;
        let k: usize = k
            .trim()
            .parse()
            .map_err(|_| StudyError::BadInput(format!("--shard: `{k}` is not a whole number")))?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| StudyError::BadInput(format!("--shard: `{n}` is not a whole number")))?;
        if n == 0 || k == 0 || k > n {
            return Err(StudyError::BadInput(format!(
                "--shard K/N needs 1 <= K <= N, got {k}/{n}"
            )));
        }
        Ok(Self { index: k, count: n })
    }

    /// The shard of this task of a scheduler's array job, one of `count`: K from `SLURM_ARRAY_TASK_ID`
    /// (`K = id - SLURM_ARRAY_TASK_MIN + 1`, the minimum taken as 0 when unset) or, when that is unset, from
    /// `JOB_COMPLETION_INDEX` of a Kubernetes Indexed Job (0-based: `K = index + 1`). `var` reads the
    /// environment (`std::env::var(..).ok()`). An error when neither is set, a value is not a whole number,
    /// or K falls outside `1..=count`.
    pub fn from_scheduler(count: usize, var: impl Fn(&str) -> Option<String>) -> Result<Self, StudyError> {
        let bad = |message: String| StudyError::BadInput(format!("--shard auto: {message}"));
        if count == 0 {
            return Err(bad("--shards must be at least 1".into()));
        }
        let number = |name: &str, text: &str| -> Result<u64, StudyError> {
            text.trim()
                .parse::<u64>()
                .map_err(|_| bad(format!("{name}={text:?} is not a whole number")))
        };
        let (k, origin) = if let Some(id) = var("SLURM_ARRAY_TASK_ID") {
            let id_n = number("SLURM_ARRAY_TASK_ID", &id)?;
            let min = var("SLURM_ARRAY_TASK_MIN");
            let min_n = min
                .as_deref()
                .map(|m| number("SLURM_ARRAY_TASK_MIN", m))
                .transpose()?
                .unwrap_or(0);
            if id_n < min_n {
                return Err(bad(format!(
                    "SLURM_ARRAY_TASK_ID={id_n} is below SLURM_ARRAY_TASK_MIN={min_n}"
                )));
            }
            let origin = format!(
                "SLURM_ARRAY_TASK_ID={id_n} (SLURM_ARRAY_TASK_MIN={})",
                min.map_or("unset, taken as 0".to_string(), |_| min_n.to_string())
            );
            (id_n - min_n + 1, origin)
        } else if let Some(index) = var("JOB_COMPLETION_INDEX") {
            let n = number("JOB_COMPLETION_INDEX", &index)?;
            (n.saturating_add(1), format!("JOB_COMPLETION_INDEX={n}"))
        } else {
            return Err(bad(
                "neither SLURM_ARRAY_TASK_ID (a Slurm array job) nor JOB_COMPLETION_INDEX (a Kubernetes \
                 Indexed Job) is set; outside a scheduler give the shard as --shard K/N"
                    .into(),
            ));
        };
        if k == 0 || k > count as u64 {
            return Err(bad(format!(
                "{origin} gives shard {k}, outside 1..={count} (--shards {count}): the array must have \
                 {count} tasks, e.g. --array=0-{} or completions: {count}",
                count - 1
            )));
        }
        Ok(Self {
            index: k as usize,
            count,
        })
    }

    pub fn draws(&self, runs: usize) -> std::ops::Range<usize> {
        let lo = runs * (self.index - 1) / self.count;
        let hi = runs * self.index / self.count;
        lo..hi
    }
}

/// The runs of the Table II study (or one shard of it).
pub fn table_specs(base: &Scenario, runs_per_cell: usize, seed: u64, shard: Option<Shard>) -> Vec<RunSpec> {
    let draws = shard.map_or(0..runs_per_cell, |s| s.draws(runs_per_cell));
    let mut specs = Vec::new();
    for (pi, preset) in Preset::ALL.into_iter().enumerate() {
        for road in RoadCondition::ALL {
            for strategy in [Strategy::NonAdaptive, Strategy::SaaRti] {
                for draw in draws.clone() {
                    specs.push(RunSpec {
                        preset,
                        road,
                        strategy,
                        draw,
                        obstacle: obstacle_draw(base, seed, pi, draw),
                    });
                }
            }
        }
    }
    specs
}

/// One cell of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub road: String,
    pub mu_act: f64,
    pub strategy: String,
    /// A preset name, or `all` for the aggregate over them.
    pub initial_condition: String,
    pub n: usize,
    /// Mean J_cl over the accident-free runs, with its 95 % t interval.
    pub j_cl_mean: f64,
    pub j_cl_ci95: [f64; 2],
    /// Median J_cl over the accident-free runs (robust to the few runs whose J_cl is mostly slack penalty).
    pub j_cl_median: f64,
    /// Mean of the slack part of J_cl over the accident-free runs.
    pub j_cl_slack_mean: f64,
    pub n_accident_free: usize,
    /// Share of runs with an accident (collision or off-road), with its 95 % Wilson interval.
    pub p_acc: f64,
    pub p_acc_ci95: [f64; 2],
    pub collisions: usize,
    pub off_road: usize,
    /// Runs that could not be carried out (not counted in n).
    pub errors: usize,
    /// Ticks of the cell's runs (all of them).
    pub ticks: u64,
    /// Share of the cell's ticks with no feasible candidate.
    pub infeasible_tick_share: f64,
    /// Share of the cell's ticks whose plan overlaps an obstacle (model geometry) with zero lateral slack.
    pub plan_overlap_tick_share: f64,
    /// Share of the ticks of the cell's accident-free runs with no feasible candidate.
    pub infeasible_tick_share_accident_free: f64,
}

/// The paired comparison of the two strategies' accidents in one group of cells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairedTest {
    pub road: String,
    pub initial_condition: String,
    /// Draws where only the adaptive run had an accident, and where only the non-adaptive one did.
    pub only_adaptive: usize,
    pub only_non_adaptive: usize,
    /// Two-sided exact McNemar p-value.
    pub p_value: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    pub runs: usize,
    pub runs_per_cell: usize,
    pub seed: u64,
    pub cells: Vec<Cell>,
    pub paired_tests: Vec<PairedTest>,
}

fn estimate_pair(e: &Estimate) -> [f64; 2] {
    [e.ci95_low, e.ci95_high]
}

/// Median of the samples (NaN when there are none).
pub fn median(samples: &[f64]) -> f64 {
    if samples.is_empty() {
        return f64::NAN;
    }
    let mut sorted = samples.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

fn cell(rows: &[&RunRow], road: &str, mu: f64, strategy: &str, ic: &str) -> Cell {
    let valid: Vec<&&RunRow> = rows.iter().filter(|r| r.error.is_empty()).collect();
    let costs: Vec<f64> = valid.iter().filter(|r| !r.accident).map(|r| r.j_cl).collect();
    let slack: Vec<f64> = valid
        .iter()
        .filter(|r| !r.accident)
        .map(|r| r.j_cl_slack)
        .collect();
    let accidents = valid.iter().filter(|r| r.accident).count();
    let share = |part: u64, whole: u64| {
        if whole == 0 {
            f64::NAN
        } else {
            part as f64 / whole as f64
        }
    };
    let ticks: u64 = valid.iter().map(|r| r.ticks).sum();
    let infeasible: u64 = valid.iter().map(|r| r.infeasible_ticks).sum();
    let overlap: u64 = valid.iter().map(|r| r.plan_overlap_ticks).sum();
    let free = valid.iter().filter(|r| !r.accident);
    let free_ticks: u64 = free.clone().map(|r| r.ticks).sum();
    let free_infeasible: u64 = free.map(|r| r.infeasible_ticks).sum();
    let j = mean_ci(&costs);
    let p = proportion_ci(accidents, valid.len());
    Cell {
        road: road.to_string(),
        mu_act: mu,
        strategy: strategy.to_string(),
        initial_condition: ic.to_string(),
        n: valid.len(),
        j_cl_mean: j.value,
        j_cl_ci95: estimate_pair(&j),
        j_cl_median: median(&costs),
        j_cl_slack_mean: mean_ci(&slack).value,
        n_accident_free: costs.len(),
        p_acc: p.value,
        p_acc_ci95: estimate_pair(&p),
        collisions: valid.iter().filter(|r| r.collision).count(),
        off_road: valid.iter().filter(|r| r.off_road).count(),
        errors: rows.len() - valid.len(),
        ticks,
        infeasible_tick_share: share(infeasible, ticks),
        plan_overlap_tick_share: share(overlap, ticks),
        infeasible_tick_share_accident_free: share(free_infeasible, free_ticks),
    }
}

/// The table from the rows (in any order; a row is identified by its cell and draw).
pub fn tabulate(rows: &[RunRow], runs_per_cell: usize, seed: u64) -> Table {
    let mut cells = Vec::new();
    let mut paired_tests = Vec::new();
    let mut ics: Vec<String> = Preset::ALL.iter().map(|p| p.name().to_string()).collect();
    ics.push("all".to_string());
    for road in RoadCondition::ALL {
        let road_rows: Vec<&RunRow> = rows.iter().filter(|r| r.road == road.name()).collect();
        let mu = road_rows.first().map_or(f64::NAN, |r| r.mu_act);
        for ic in &ics {
            let ic_rows: Vec<&RunRow> = road_rows
                .iter()
                .copied()
                .filter(|r| ic == "all" || &r.initial_condition == ic)
                .collect();
            if ic_rows.is_empty() {
                continue;
            }
            for strategy in [Strategy::NonAdaptive, Strategy::SaaRti] {
                let s_rows: Vec<&RunRow> = ic_rows
                    .iter()
                    .copied()
                    .filter(|r| r.strategy == strategy.name())
                    .collect();
                cells.push(cell(&s_rows, road.name(), mu, strategy.name(), ic));
            }
            // pair the two strategies' runs of the same draw
            let mut outcome: BTreeMap<(&str, usize), [Option<bool>; 2]> = BTreeMap::new();
            for r in ic_rows.iter().filter(|r| r.error.is_empty()) {
                let slot = usize::from(r.strategy == Strategy::SaaRti.name());
                outcome.entry((r.initial_condition.as_str(), r.draw)).or_default()[slot] = Some(r.accident);
            }
            let (mut only_adaptive, mut only_non_adaptive) = (0, 0);
            for pair in outcome.values() {
                if let [Some(non_adaptive), Some(adaptive)] = pair {
                    only_adaptive += usize::from(*adaptive && !*non_adaptive);
                    only_non_adaptive += usize::from(*non_adaptive && !*adaptive);
                }
            }
            paired_tests.push(PairedTest {
                road: road.name().to_string(),
                initial_condition: ic.clone(),
                only_adaptive,
                only_non_adaptive,
                p_value: mcnemar_exact(only_adaptive, only_non_adaptive),
            });
        }
    }
    Table {
        runs: rows.len(),
        runs_per_cell,
        seed,
        cells,
        paired_tests,
    }
}

fn pct(v: f64) -> String {
    if v.is_nan() {
        "-".into()
    } else {
        format!("{:.0}%", 100.0 * v)
    }
}

fn num(v: f64) -> String {
    if v.is_nan() { "-".into() } else { format!("{v:.2}") }
}

impl Table {
    /// The paper's Table II layout (aggregated over the initial conditions), then the cells per initial
    /// condition and the paired tests.
    pub fn render(&self) -> String {
        let mut out = String::new();
        out.push_str(&format!(
            "Monte Carlo: {} runs ({} obstacle draws per cell, seed {}); J_cl over accident-free runs (mean, median, and the mean of its slack part), P_acc over all runs; shares of the cell's ticks with no feasible candidate (all runs, accident-free runs) and with a plan overlapping the obstacle at zero slack\n\n",
            self.runs, self.runs_per_cell, self.seed
        ));
        let header = format!(
            "{:<28} {:<13} {:>26} {:>8} {:>8} {:>18} {:>5} {:>7} {:>7} {:>7}\n",
            "road conditions",
            "strategy",
            "mean J_cl [95%]",
            "median",
            "slack",
            "P_acc [95%]",
            "n",
            "infeas",
            "inf.af",
            "overlap"
        );
        let line = |c: &Cell| {
            format!(
                "{:<28} {:<13} {:>26} {:>8} {:>8} {:>18} {:>5} {:>7} {:>7} {:>7}\n",
                format!("{} road: mu_act = {:.2}", c.road, c.mu_act),
                if c.strategy == "saa-rti" {
                    "adaptive"
                } else {
                    "non-adaptive"
                },
                format!(
                    "{} [{}, {}]",
                    num(c.j_cl_mean),
                    num(c.j_cl_ci95[0]),
                    num(c.j_cl_ci95[1])
                ),
                num(c.j_cl_median),
                num(c.j_cl_slack_mean),
                format!(
                    "{} [{}, {}]",
                    pct(c.p_acc),
                    pct(c.p_acc_ci95[0]),
                    pct(c.p_acc_ci95[1])
                ),
                c.n,
                share_pct(c.infeasible_tick_share),
                share_pct(c.infeasible_tick_share_accident_free),
                share_pct(c.plan_overlap_tick_share)
            )
        };
        out.push_str(&header);
        for c in self.cells.iter().filter(|c| c.initial_condition == "all") {
            out.push_str(&line(c));
        }
        out.push_str("\nper initial condition:\n");
        out.push_str(&format!("{:<12} {}", "", header));
        for c in self.cells.iter().filter(|c| c.initial_condition != "all") {
            out.push_str(&format!("{:<12} {}", c.initial_condition, line(c)));
        }
        out.push_str("\npaired accidents, adaptive vs non-adaptive (exact McNemar):\n");
        for t in &self.paired_tests {
            out.push_str(&format!(
                "  {} road, {:<12} only adaptive {:>3}, only non-adaptive {:>3}, p = {:.3}\n",
                t.road, t.initial_condition, t.only_adaptive, t.only_non_adaptive, t.p_value
            ));
        }
        let errors: usize = self
            .cells
            .iter()
            .filter(|c| c.initial_condition == "all")
            .map(|c| c.errors)
            .sum();
        if errors > 0 {
            out.push_str(&format!(
                "\n{errors} runs could not be carried out (see runs.csv, column error)\n"
            ));
        }
        out
    }
}

/// A share as a percentage with one decimal, `-` when undefined.
fn share_pct(share: f64) -> String {
    if share.is_finite() {
        format!("{:.1}%", 100.0 * share)
    } else {
        "-".to_string()
    }
}

/// Write `runs.csv`, `summary.json` and `table.txt` into `dir`. Each file is written whole and renamed into
/// place, and its content depends only on the rows, so a shard run again (a retried task of an array job)
/// rewrites the same files byte for byte.
pub fn write_study(dir: &Path, rows: &[RunRow], table: &Table) -> Result<(), OutputError> {
    ensure_dir(dir)?;
    write_atomically(&dir.join("runs.csv"), |tmp| write_csv(tmp, rows))?;
    let json = serde_json::to_string_pretty(table).map_err(|e| OutputError::Write {
        path: dir.join("summary.json").display().to_string(),
        message: e.to_string(),
    })?;
    write_atomically(&dir.join("summary.json"), |tmp| write_text(tmp, &(json + "\n")))?;
    write_atomically(&dir.join("table.txt"), |tmp| write_text(tmp, &table.render()))
}

/// A row a study writes has finite numbers unless the run failed (its error says why).
fn check_row(row: &RunRow, path: &Path, line: usize) -> Result<(), StudyError> {
    if !row.error.is_empty() {
        return Ok(());
    }
    let numbers = [
        ("mu_act", row.mu_act),
        ("obstacle_ds", row.obstacle_ds),
        ("obstacle_d", row.obstacle_d),
        ("j_cl", row.j_cl),
        ("j_cl_slack", row.j_cl_slack),
        ("stop_distance_m", row.stop_distance_m),
        ("min_clearance_m", row.min_clearance_m),
        ("min_plan_clearance_m", row.min_plan_clearance_m),
    ];
    match numbers.iter().find(|(_, v)| !v.is_finite()) {
        None => Ok(()),
        Some((name, v)) => Err(StudyError::Shard {
            path: format!("{}:{line}", path.display()),
            message: format!("{name} is {v} in a run without an error"),
        }),
    }
}

/// Read the rows of one or more study folders (shards) and put them in the study's order; a draw that
/// appears twice is an error.
pub fn read_rows(dirs: &[&Path]) -> Result<Vec<RunRow>, StudyError> {
    let mut rows = Vec::new();
    for dir in dirs {
        let path = dir.join("runs.csv");
        let mut reader = csv::Reader::from_path(&path).map_err(|e| StudyError::Shard {
            path: path.display().to_string(),
            message: format!("cannot read it: {e}"),
        })?;
        for (i, row) in reader.deserialize::<RunRow>().enumerate() {
            let row = row.map_err(|e| StudyError::Shard {
                path: path.display().to_string(),
                message: e.to_string(),
            })?;
            // line 1 is the header
            check_row(&row, &path, i + 2)?;
            rows.push(row);
        }
    }
    let order = |r: &RunRow| {
        let ic = Preset::ALL
            .iter()
            .position(|p| p.name() == r.initial_condition)
            .unwrap_or(usize::MAX);
        let road = RoadCondition::ALL
            .iter()
            .position(|c| c.name() == r.road)
            .unwrap_or(usize::MAX);
        let strategy = usize::from(r.strategy == Strategy::SaaRti.name());
        (ic, road, strategy, r.draw)
    };
    rows.sort_by_key(order);
    for w in rows.windows(2) {
        if order(&w[0]) == order(&w[1]) {
            return Err(StudyError::BadInput(format!(
                "draw {} of {} / {} / {} appears in more than one shard",
                w[0].draw, w[0].initial_condition, w[0].road, w[0].strategy
            )));
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |name| vars.iter().find(|(k, _)| *k == name).map(|(_, v)| v.to_string())
    }

    #[test]
    fn the_scheduler_names_the_shard() {
        let shard = |vars: &[(&str, &str)]| Shard::from_scheduler(4, env(vars));
        // Slurm: K = id - min + 1, min 0 when unset
        assert_eq!(shard(&[("SLURM_ARRAY_TASK_ID", "0")]).unwrap().index, 1);
        assert_eq!(shard(&[("SLURM_ARRAY_TASK_ID", "3")]).unwrap().index, 4);
        let one_based = [("SLURM_ARRAY_TASK_ID", "4"), ("SLURM_ARRAY_TASK_MIN", "1")];
        assert_eq!(shard(&one_based).unwrap().index, 4);
        // Kubernetes Indexed Jobs count from 0
        assert_eq!(shard(&[("JOB_COMPLETION_INDEX", "2")]).unwrap().index, 3);
        // Slurm's variable wins when both are set
        let both = [("JOB_COMPLETION_INDEX", "0"), ("SLURM_ARRAY_TASK_ID", "1")];
        assert_eq!(shard(&both).unwrap().index, 2);
        assert_eq!(shard(&both).unwrap().count, 4);
        for (vars, needle) in [
            (&[][..], "neither SLURM_ARRAY_TASK_ID"),
            (
                &[("SLURM_ARRAY_TASK_ID", "4")][..],
                "gives shard 5, outside 1..=4",
            ),
            (
                &[("JOB_COMPLETION_INDEX", "4")][..],
                "JOB_COMPLETION_INDEX=4 gives shard 5",
            ),
            (&[("SLURM_ARRAY_TASK_ID", "x")][..], "is not a whole number"),
            (
                &[("SLURM_ARRAY_TASK_ID", "0"), ("SLURM_ARRAY_TASK_MIN", "1")][..],
                "below",
            ),
        ] {
            let e = shard(vars).unwrap_err();
            assert!(
                e.is_bad_input() && e.to_string().contains(needle),
                "{vars:?}: {e}"
            );
        }
        assert!(Shard::from_scheduler(0, env(&[("JOB_COMPLETION_INDEX", "0")])).is_err());
    }

    #[test]
    fn shards_cover_the_draws_exactly_once() {
        for n in 1..7 {
            let mut covered = Vec::new();
            for k in 1..=n {
                covered.extend(Shard { index: k, count: n }.draws(100));
            }
            assert_eq!(covered, (0..100).collect::<Vec<_>>());
        }
        assert!(Shard::parse("0/3").is_err() && Shard::parse("4/3").is_err() && Shard::parse("x").is_err());
        assert_eq!(Shard::parse("2/3").unwrap(), Shard { index: 2, count: 3 });
    }

    #[test]
    fn draws_are_reproducible_and_inside_the_ranges() {
        let base = Scenario::default();
        for draw in 0..50 {
            let a = obstacle_draw(&base, 7, 1, draw);
            assert_eq!(a, obstacle_draw(&base, 7, 1, draw));
            assert!((10.0..30.0).contains(&a.ds) && (-1.5..1.5).contains(&a.d));
        }
        assert_ne!(obstacle_draw(&base, 7, 1, 3), obstacle_draw(&base, 8, 1, 3));
        assert_ne!(obstacle_draw(&base, 7, 0, 3), obstacle_draw(&base, 7, 1, 3));
    }
}
