//! What the sampler missed: over the Monte Carlo study's accident-free runs of one strategy (seed 2019,
//! `RUNS` draws per cell, default 100), every tick without a feasible candidate where the diagnostic of
//! `saarti feasibility` finds a trajectory, with the state, the obstacle, and the shape of the trajectory
//! found (its first and strongest longitudinal force, its lateral offset at the end, its speed at the end),
//! so that the candidate families can be compared with what was missed (docs/RESULTS.md, "Feasibility").
//!
//! Run: `cargo run --release -p studies --example missed_ticks -- [RUNS] [saa-rti|non-adaptive]`.
//! A bad argument or a bad `SAARTI_SWERVE_DURATIONS` is reported and exits with code 2; a failure to
//! sample a tick again, or a run that could not be diagnosed (reported on stderr, after the other runs'
//! lines), exits with code 1.

use std::collections::BTreeMap;
use std::process::ExitCode;

use model::idx::{D, DPSI, FX, FYF, S, VX};
use model::{Candidate, InputPolytope, Road, Scene, State};
use rayon::prelude::*;
use runtime::options::{RunOptions, Strategy};
use runtime::scenario::Scenario;
use sampler::reasons;
use studies::feasibility::{TickDiagnosis, diagnose_run};
use studies::montecarlo::{run_scenario, table_specs};

const USAGE: &str = "usage: missed_ticks [RUNS] [saa-rti|non-adaptive]";
/// Draws per cell when RUNS is not given.
const DEFAULT_RUNS: usize = 100;
/// The Monte Carlo study's seed.
const SEED: u64 = 2019;
/// Swerve durations (s, comma-separated) to sample the missed ticks again with, instead of the scenario's.
const SWERVE_DURATIONS_VAR: &str = "SAARTI_SWERVE_DURATIONS";

/// What the command line and the environment ask for.
struct Options {
    runs: usize,
    strategy: Strategy,
    /// The swerve durations (s) of the families sampled again, when `SAARTI_SWERVE_DURATIONS` is set.
    swerve_durations: Option<Vec<f64>>,
}

/// What one run contributes to the output.
enum RunLine {
    /// A tick the sampler missed: its line and its families' tallies.
    Missed(String),
    /// A run with nothing to diagnose against (not a missed tick).
    Skipped(String),
    /// A run that could not be diagnosed: the error (not a missed tick; the tool then exits with 1).
    Failed(String),
}

fn main() -> ExitCode {
    let (runs, strategy) = match parse_args() {
        Ok(args) => args,
        Err(message) => {
            eprintln!("error: {message}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    let swerve_durations = match swerve_durations_from_env() {
        Ok(durations) => durations,
        Err(message) => {
            eprintln!("error: {message}");
            return ExitCode::from(2);
        }
    };
    let options = Options {
        runs,
        strategy,
        swerve_durations,
    };
    match run(&options) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

/// RUNS and the strategy from the command line.
fn parse_args() -> Result<(usize, Strategy), String> {
    let mut args = std::env::args().skip(1);
    let runs = match args.next() {
        None => DEFAULT_RUNS,
        Some(text) => match text.parse::<usize>() {
            Ok(0) => return Err("RUNS must be at least 1, got `0`".to_string()),
            Ok(runs) => runs,
            Err(_) => {
                return Err(format!(
                    "RUNS must be a whole number of draws per cell, got `{text}`"
                ));
            }
        },
    };
    let strategy = match args.next() {
        None => Strategy::SaaRti,
        Some(text) => match text.parse::<Strategy>() {
            Ok(strategy @ (Strategy::SaaRti | Strategy::NonAdaptive)) => strategy,
            Ok(_) => {
                return Err(format!(
                    "strategy `{text}` has no runs in the Monte Carlo study (saa-rti or non-adaptive)"
                ));
            }
            Err(e) => return Err(format!("strategy: {e}")),
        },
    };
    if let Some(extra) = args.next() {
        return Err(format!("unexpected argument `{extra}`"));
    }
    Ok((runs, strategy))
}

/// `SAARTI_SWERVE_DURATIONS` when set.
fn swerve_durations_from_env() -> Result<Option<Vec<f64>>, String> {
    match std::env::var(SWERVE_DURATIONS_VAR) {
        Ok(text) => parse_durations(&text).map(Some),
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(_)) => Err(format!("{SWERVE_DURATIONS_VAR} is not valid UTF-8")),
    }
}

/// `SAARTI_SWERVE_DURATIONS`, e.g. `0.6,1.0,1.5`: positive durations in s.
fn parse_durations(text: &str) -> Result<Vec<f64>, String> {
    text.split(',')
        .map(|v| match v.trim().parse::<f64>() {
            Ok(duration) if duration.is_finite() && duration > 0.0 => Ok(duration),
            _ => Err(format!(
                "{SWERVE_DURATIONS_VAR}=`{text}`: `{v}` is not a positive duration in s \
                 (expected comma-separated seconds, e.g. 0.6,1.0,1.5)"
            )),
        })
        .collect()
}

fn run(options: &Options) -> Result<(), String> {
    let strategy = options.strategy;
    let base = Scenario::default();
    let specs: Vec<_> = table_specs(&base, options.runs, SEED, None)
        .into_iter()
        .filter(|s| s.strategy == strategy)
        .collect();
    let lines: Vec<Vec<RunLine>> = specs
        .par_iter()
        .map(|spec| {
            let sc = run_scenario(&base, spec);
            let run_name = format!("{} {} draw {}", sc.name, spec.road.name(), spec.draw);
            let d = match diagnose_run(&sc, &RunOptions::inproc(spec.strategy)) {
                Ok(d) => d,
                Err(e) => return Ok(vec![RunLine::Failed(format!("{run_name}: run failed: {e}"))]),
            };
            if d.accident {
                return Ok(Vec::new());
            }
            let Some(obstacle) = sc.obstacles().first().copied() else {
                return Ok(vec![RunLine::Skipped(format!("{run_name}: no obstacle, skipped"))]);
            };
            let ts = sc.discretization.ts;
            d.per_tick
                .iter()
                .filter_map(|t| t.found.as_ref().map(|found| (t, found)))
                .map(|(t, found)| {
                    let n = found.len as usize;
                    let x0 = found.states[0];
                    let end = found.states[n];
                    let fx: Vec<f64> = (0..n).map(|k| found.inputs[k][FX]).collect();
                    let fx_min = fx.iter().copied().fold(f64::INFINITY, f64::min);
                    let fyf_max = (0..n).map(|k| found.inputs[k][FYF].abs()).fold(0.0, f64::max);
                    let d_min = (0..=n).map(|k| found.states[k][D]).fold(f64::INFINITY, f64::min);
                    let d_max = (0..=n).map(|k| found.states[k][D]).fold(f64::NEG_INFINITY, f64::max);
                    // the mean deceleration over the horizon, m/s^2
                    let decel = (x0[VX] - end[VX]) / (n as f64 * ts);
                    let families = by_family(&sc, t, found, options.swerve_durations.as_deref())
                        .map_err(|e| format!("{run_name} tick {}: sampling again: {e}", t.tick))?;
                    Ok(RunLine::Missed(format!(
                        "{:<11} {} draw {:>2} tick {:>3}: vx {:5.2} d {:+.2} dpsi {:+.3} | obstacle {:5.1} m ahead at d {:+.2} | \
                         found: fx0 {:+6.0} fx_min {:+6.0} decel {:4.2} vx_end {:5.2} d_end {:+.2} d [{:+.2}, {:+.2}] |fyf| {:4.0} | \
                         {} candidates\n{families}",
                        sc.name,
                        spec.road.name(),
                        spec.draw,
                        t.tick,
                        x0[VX],
                        x0[D],
                        x0[DPSI],
                        obstacle.s - x0[S],
                        obstacle.d,
                        fx[0],
                        fx_min,
                        decel,
                        end[VX],
                        end[D],
                        d_min,
                        d_max,
                        fyf_max,
                        t.candidates
                    )))
                })
                .collect()
        })
        .collect::<Result<_, String>>()?;
    let (mut missed, mut failed) = (0, 0);
    for line in lines.iter().flatten() {
        match line {
            RunLine::Missed(text) => {
                println!("{text}");
                missed += 1;
            }
            RunLine::Skipped(text) => println!("{text}"),
            RunLine::Failed(text) => {
                eprintln!("{text}");
                failed += 1;
            }
        }
    }
    println!(
        "{missed} missed ticks in the accident-free runs of {}",
        strategy.name()
    );
    if failed > 0 {
        return Err(format!("{failed} runs could not be diagnosed (listed above)"));
    }
    Ok(())
}

/// Of one family at one tick: its candidates, how many fail by each of off road, collision, friction and
/// actuator, and its candidate nearest the trajectory found: (largest |d| difference m, reasons, lateral
/// target m, acceleration m/s^2).
type FamilyTally = (usize, [usize; 4], (f64, u32, f64, f64));

/// The tick sampled again as the diagnostic sampled it (with `swerve_durations`, s, when given): how many
/// candidates are feasible, and per family, how many candidates fail by each of off road, collision,
/// friction and actuator (every reason the full check finds, so a candidate failing several counts under
/// each; negative speed and malformed are not tallied), and the family's candidate nearest the trajectory
/// found (the smallest largest |d| difference over the horizon) with its reasons.
fn by_family(
    sc: &Scenario,
    t: &TickDiagnosis,
    found: &model::Trajectory,
    swerve_durations: Option<&[f64]>,
) -> Result<String, String> {
    let mut sc = sc.clone();
    // to measure other families on the same ticks: SAARTI_SWERVE_DURATIONS=0.6,1.0,1.5 (s)
    if let Some(durations) = swerve_durations {
        sc.sampler.families.swerve_durations = durations.to_vec();
    }
    let sc = &sc;
    let mut sampler = sc.build_sampler().map_err(|e| format!("sampler: {e}"))?;
    let checker = sc.build_checker().map_err(|e| format!("checker: {e}"))?;
    let scene = Scene::new(Road::new(&sc.road), &sc.obstacles(), t.mu_t, 0.0);
    let set = InputPolytope::new(&sc.vehicle, &sc.limits, t.mu_t, sc.polytope.n_facets);
    let x = State::from(found.states[0]);
    sampler
        .prepare(&x, &t.last_input, &scene, None)
        .map_err(|e| format!("prepare: {e}"))?;
    let mut candidates = vec![Candidate::zeroed(); sampler.candidate_count()];
    sampler
        .generate(0, &mut candidates)
        .map_err(|e| format!("generate: {e}"))?;
    let n = found.len as usize;
    let mut table: BTreeMap<String, FamilyTally> = BTreeMap::new();
    let mut feasible = 0;
    for c in &candidates {
        let family = sampler
            .spec(c.index as usize)
            .map_or("previous plan".to_string(), |s| format!("{:?}", s.family));
        let verdict = checker.assess_full(c, &scene, &set);
        if verdict.feasible() {
            feasible += 1;
        }
        let entry = table
            .entry(family)
            .or_insert((0, [0; 4], (f64::INFINITY, 0, 0.0, 0.0)));
        entry.0 += 1;
        for (i, bit) in [
            reasons::OFF_ROAD,
            reasons::COLLISION,
            reasons::FRICTION,
            reasons::ACTUATOR,
        ]
        .into_iter()
        .enumerate()
        {
            if verdict.reasons & bit != 0 {
                entry.1[i] += 1;
            }
        }
        let distance = (0..=n)
            .map(|k| (c.trajectory.states[k][D] - found.states[k][D]).abs())
            .fold(0.0, f64::max);
        if distance < entry.2.0 {
            entry.2 = (distance, verdict.reasons, c.lateral_target, c.acceleration);
        }
    }
    Ok(format!("    feasible now: {feasible}\n")
        + &table
            .iter()
            .map(|(family, (count, r, (dist, why, target, accel)))| {
                format!(
                    "    {family:<18} {count:>4}: off road {:>4} collision {:>4} friction {:>4} actuator {:>4} | nearest: |dd| {dist:.2} target {target:+.2} accel {accel:+.2} reasons {why:#b}",
                    r[0], r[1], r[2], r[3]
                )
            })
            .collect::<Vec<_>>()
            .join("\n"))
}
