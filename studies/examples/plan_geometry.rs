//! The two measurements behind the obstacle rows' clearance margin (docs/CHOICES.md, "The clearance
//! margin"), over the Monte Carlo study's draws (seed 2019, `RUNS` draws per cell, default 25):
//!
//! - the one-tick prediction error of the footprint's corners: the largest difference between a corner's
//!   road-frame lateral offset at step 1 of tick t's plan (the controller model's prediction) and at the
//!   plant's state at tick t + 1, over all ticks and over the ticks within 8 m of the obstacle;
//! - the zero-slack overlaps: ticks whose plan overlaps the obstacle (exact footprint test) although the QP
//!   used no lateral slack, and how deep.
//!
//! Run: `cargo run --release -p studies --example plan_geometry -- [RUNS]`.

use std::collections::BTreeMap;

use model::{Pose, Road, VehicleParams};
use rayon::prelude::*;
use runtime::options::RunOptions;
use runtime::scenario::Scenario;
use studies::montecarlo::{run_scenario, table_specs};

/// Lateral slack below which a QP counts as having used none, m (as `RunSummary::plan_overlap_ticks`).
const SLACK_FREE: f64 = 1e-6;

/// Distance along the road within which a tick counts as near the obstacle, m.
const NEAR_M: f64 = 8.0;

#[derive(Default)]
struct Samples {
    overlap_depth: Vec<f64>,
    corner_error: Vec<f64>,
    corner_error_near: Vec<f64>,
}

/// `p50 / p90 / p99 / max` of `v`, m.
fn quantiles(v: &mut [f64]) -> String {
    if v.is_empty() {
        return "-".into();
    }
    v.sort_by(f64::total_cmp);
    let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    format!(
        "{:.3} / {:.3} / {:.3} / {:.3}",
        at(0.5),
        at(0.9),
        at(0.99),
        at(1.0)
    )
}

fn main() {
    let runs: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(25);
    let base = Scenario::default();
    let specs = table_specs(&base, runs, 2019, None);
    let vehicle = VehicleParams::default();
    let per_run: Vec<(String, Samples)> = specs
        .par_iter()
        .map(|spec| {
            let sc = run_scenario(&base, spec);
            let key = format!("{} {}", spec.strategy.name(), spec.road.name());
            let mut samples = Samples::default();
            let Ok(out) = runtime::inproc::run_inproc(&sc, &RunOptions::inproc(spec.strategy)) else {
                return (key, samples);
            };
            let road = Road::new(&sc.road);
            let obstacles = sc.obstacles();
            let corners = |x: [f64; 3]| {
                road.footprint_corner_offsets(
                    &vehicle,
                    &Pose {
                        s: x[0],
                        d: x[1],
                        dpsi: x[2],
                    },
                )
            };
            for (t, r) in out.records.iter().enumerate() {
                if r.plan_obstacle_clearance < 0.0 && r.slack_d <= SLACK_FREE {
                    samples.overlap_depth.push(-r.plan_obstacle_clearance);
                }
                let (Some(plan), Some(next)) = (out.plans.get(t), out.records.get(t + 1)) else {
                    continue;
                };
                let predicted = corners([plan.states[1][0], plan.states[1][1], plan.states[1][2]]);
                let actual = corners([next.s, next.d, next.dpsi]);
                let error = (0..4)
                    .map(|i| (predicted[i] - actual[i]).abs())
                    .fold(0.0, f64::max);
                samples.corner_error.push(error);
                if obstacles.iter().any(|o| (o.s - next.s).abs() < NEAR_M) {
                    samples.corner_error_near.push(error);
                }
            }
            (key, samples)
        })
        .collect();
    let mut cells: BTreeMap<String, Samples> = BTreeMap::new();
    for (key, s) in per_run {
        let cell = cells.entry(key).or_default();
        cell.overlap_depth.extend(s.overlap_depth);
        cell.corner_error.extend(s.corner_error);
        cell.corner_error_near.extend(s.corner_error_near);
    }
    println!("{runs} draws per cell, seed 2019; figures p50 / p90 / p99 / max, m");
    for (key, c) in &mut cells {
        println!(
            "{key:<24} one-tick corner error {} ({} ticks); within {NEAR_M} m {} ({} ticks); \
             zero-slack overlaps {} ticks, depth {}",
            quantiles(&mut c.corner_error),
            c.corner_error.len(),
            quantiles(&mut c.corner_error_near),
            c.corner_error_near.len(),
            c.overlap_depth.len(),
            quantiles(&mut c.overlap_depth)
        );
    }
}
