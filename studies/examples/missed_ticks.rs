//! What the sampler missed: over the Monte Carlo study's accident-free runs of one strategy (seed 2019,
//! `RUNS` draws per cell, default 100), every tick without a feasible candidate where the diagnostic of
//! `saarti feasibility` finds a trajectory, with the state, the obstacle, and the shape of the trajectory
//! found (its first and strongest longitudinal force, its lateral offset at the end, its speed at the end),
//! so that the candidate families can be compared with what was missed (docs/RESULTS.md, "Feasibility").
//!
//! Run: `cargo run --release -p studies --example missed_ticks -- [RUNS] [saa-rti|non-adaptive]`.

use std::collections::BTreeMap;

use model::{Candidate, InputPolytope, Road, Scene, State};
use rayon::prelude::*;
use runtime::options::{RunOptions, Strategy};
use runtime::scenario::Scenario;
use sampler::reasons;
use studies::feasibility::{TickDiagnosis, diagnose_run};
use studies::montecarlo::{run_scenario, table_specs};

fn main() {
    let runs: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let strategy = match std::env::args().nth(2).as_deref() {
        Some("non-adaptive") => Strategy::NonAdaptive,
        _ => Strategy::SaaRti,
    };
    let base = Scenario::default();
    let specs: Vec<_> = table_specs(&base, runs, 2019, None)
        .into_iter()
        .filter(|s| s.strategy == strategy)
        .collect();
    let lines: Vec<Vec<String>> = specs
        .par_iter()
        .map(|spec| {
            let sc = run_scenario(&base, spec);
            let Ok(d) = diagnose_run(&sc, &RunOptions::inproc(spec.strategy)) else {
                return vec![format!("{} {} draw {}: run failed", sc.name, spec.road.name(), spec.draw)];
            };
            if d.accident {
                return Vec::new();
            }
            let obstacle = sc.obstacles()[0];
            let ts = sc.discretization.ts;
            d.per_tick
                .iter()
                .filter_map(|t| {
                    let found = t.found.as_ref()?;
                    let n = found.len as usize;
                    let x0 = found.states[0];
                    let end = found.states[n];
                    let fx: Vec<f64> = (0..n).map(|k| found.inputs[k][1]).collect();
                    let fx_min = fx.iter().copied().fold(f64::INFINITY, f64::min);
                    let fyf_max = (0..n).map(|k| found.inputs[k][0].abs()).fold(0.0, f64::max);
                    let d_min = (0..=n).map(|k| found.states[k][1]).fold(f64::INFINITY, f64::min);
                    let d_max = (0..=n).map(|k| found.states[k][1]).fold(f64::NEG_INFINITY, f64::max);
                    // the mean deceleration over the horizon, m/s^2
                    let decel = (x0[4] - end[4]) / (n as f64 * ts);
                    let families = by_family(&sc, t, found);
                    Some(format!(
                        "{:<11} {} draw {:>2} tick {:>3}: vx {:5.2} d {:+.2} dpsi {:+.3} | obstacle {:5.1} m ahead at d {:+.2} | \
                         found: fx0 {:+6.0} fx_min {:+6.0} decel {:4.2} vx_end {:5.2} d_end {:+.2} d [{:+.2}, {:+.2}] |fyf| {:4.0} | \
                         {} candidates\n{families}",
                        sc.name,
                        spec.road.name(),
                        spec.draw,
                        t.tick,
                        x0[4],
                        x0[1],
                        x0[2],
                        obstacle.s - x0[0],
                        obstacle.d,
                        fx[0],
                        fx_min,
                        decel,
                        end[4],
                        end[1],
                        d_min,
                        d_max,
                        fyf_max,
                        t.candidates
                    ))
                })
                .collect()
        })
        .collect();
    let mut count = 0;
    for line in lines.iter().flatten() {
        println!("{line}");
        count += 1;
    }
    println!(
        "{count} missed ticks in the accident-free runs of {}",
        strategy.name()
    );
}

/// Of one family at one tick: its candidates, how many fail by each of off road, collision, friction and
/// actuator, and its candidate nearest the trajectory found: (largest |d| difference m, reasons, lateral
/// target m, acceleration m/s^2).
type FamilyTally = (usize, [usize; 4], (f64, u32, f64, f64));

/// The tick sampled again as the diagnostic sampled it: per family, how many candidates failed by each
/// reason first-found by the full check (off road, collision, friction, actuator), and the family's
/// candidate nearest the trajectory found (the smallest largest |d| difference over the horizon) with its
/// reasons.
fn by_family(sc: &Scenario, t: &TickDiagnosis, found: &model::Trajectory) -> String {
    let mut sc = sc.clone();
    // to measure other families on the same ticks: SAARTI_SWERVE_DURATIONS=0.6,1.0,1.5 (s)
    if let Ok(text) = std::env::var("SAARTI_SWERVE_DURATIONS") {
        sc.sampler.families.swerve_durations =
            text.split(',').map(|v| v.parse().expect("a duration")).collect();
    }
    let sc = &sc;
    let mut sampler = sc.build_sampler().expect("sampler");
    let checker = sc.build_checker().expect("checker");
    let scene = Scene::new(Road::new(&sc.road), &sc.obstacles(), t.mu_t, 0.0);
    let set = InputPolytope::new(&sc.vehicle, &sc.limits, t.mu_t, sc.polytope.n_facets);
    let x = State::from(found.states[0]);
    let u = model::Input::new(t.last_input[0], t.last_input[1]);
    sampler.prepare(&x, &u, &scene, None).expect("prepare");
    let mut candidates = vec![Candidate::zeroed(); sampler.candidate_count()];
    sampler.generate(0, &mut candidates).expect("generate");
    let n = found.len as usize;
    let mut table: BTreeMap<String, FamilyTally> = BTreeMap::new();
    for c in &candidates {
        let family = sampler
            .spec(c.index as usize)
            .map_or("previous plan".to_string(), |s| format!("{:?}", s.family));
        let verdict = checker.assess_full(c, &scene, &set);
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
            .map(|k| (c.trajectory.states[k][1] - found.states[k][1]).abs())
            .fold(0.0, f64::max);
        if distance < entry.2.0 {
            entry.2 = (distance, verdict.reasons, c.lateral_target, c.acceleration);
        }
    }
    let feasible = candidates
        .iter()
        .filter(|c| checker.assess_full(c, &scene, &set).feasible())
        .count();
    format!("    feasible now: {feasible}\n")
        + &table
        .iter()
        .map(|(family, (count, r, (dist, why, target, accel)))| {
            format!(
                "    {family:<18} {count:>4}: off road {:>4} collision {:>4} friction {:>4} actuator {:>4} | nearest: |dd| {dist:.2} target {target:+.2} accel {accel:+.2} reasons {why:#b}",
                r[0], r[1], r[2], r[3]
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}
