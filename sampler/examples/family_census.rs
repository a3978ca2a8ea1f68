//! Which candidate families are feasible at one tick, and where the others first fail: a look inside one
//! tick, for choosing and documenting the families (docs/CHOICES.md, "Candidate families").
//!
//! ```text
//! cargo run --release -p sampler --example family_census -- S D DPSI PSIDOT VX VY FYF FX MU KAPPA \
//!     [OBSTACLE_S OBSTACLE_D]
//! ```
//!
//! The state `[s, d, dpsi, psidot, vx, vy]` (m, m, rad, rad/s, m/s, m/s) and the input applied last
//! `[Fyf, Fx]` (N) are a record's row; `MU` the tick's friction estimate, `KAPPA` the road's constant
//! curvature (1/m); the obstacle (radius 1 m) is optional. Default vehicle, checker and U(mu) (16 facets).

#[path = "../tests/common/mod.rs"]
mod common;

use std::collections::BTreeMap;

use model::{Input, Obstacle, State};
use sampler::reasons;

use common::*;

/// Per family: candidates, feasible ones, candidates per pruning reason, the cheapest feasible cost.
type Tally = (usize, usize, BTreeMap<&'static str, usize>, Option<f64>);

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| {
            a.parse().unwrap_or_else(|_| {
                eprintln!("not a number: {a}");
                std::process::exit(2)
            })
        })
        .collect();
    if args.len() != 10 && args.len() != 12 {
        eprintln!("usage: family_census S D DPSI PSIDOT VX VY FYF FX MU KAPPA [OBSTACLE_S OBSTACLE_D]");
        std::process::exit(2);
    }
    let x = State::new(args[0], args[1], args[2], args[3], args[4], args[5]);
    let u = Input::new(args[6], args[7]);
    let (mu, kappa) = (args[8], args[9]);
    let obstacles: Vec<Obstacle> = if args.len() == 12 {
        vec![Obstacle {
            s: args[10],
            d: args[11],
            radius: 1.0,
        }]
    } else {
        vec![]
    };
    let scene = scene(kappa, mu, &obstacles, 0.0);
    let mut sampler = sampler();
    sampler.prepare(&x, &u, &scene, None).expect("a valid tick");
    let candidates = generate_all(&sampler);
    let checker = checker();
    let set = input_set(mu);
    let names = [
        (reasons::FRICTION, "friction"),
        (reasons::ACTUATOR, "actuator"),
        (reasons::OFF_ROAD, "off-road"),
        (reasons::COLLISION, "collision"),
        (reasons::NEGATIVE_SPEED, "negative speed"),
    ];
    let mut census: BTreeMap<String, Tally> = BTreeMap::new();
    for c in &candidates {
        let spec = sampler.spec(c.index as usize).expect("sampled");
        let choice = checker.assess(c, &scene, &set);
        let entry = census
            .entry(format!("{:?}", spec.family))
            .or_insert_with(|| (0, 0, BTreeMap::new(), None));
        entry.0 += 1;
        if choice.feasible() {
            entry.1 += 1;
            entry.3 = Some(entry.3.map_or(choice.cost, |b: f64| b.min(choice.cost)));
        }
        for (bit, name) in names {
            if choice.reasons & bit != 0 {
                *entry.2.entry(name).or_insert(0) += 1;
            }
        }
    }
    for (family, (total, feasible, why, best)) in &census {
        println!("{family:18} {feasible:4} of {total:4} feasible, best J {best:?}; pruned by {why:?}");
    }
    // the first step at which the inputs leave U(mu), over every infeasible candidate
    let mut first = BTreeMap::new();
    for c in &candidates {
        if let Some(k) = (0..c.trajectory.steps()).find(|&k| !set.contains(&c.trajectory.input(k), 1e-6)) {
            *first.entry(k).or_insert(0) += 1;
        }
    }
    println!("first step outside U(mu): {first:?}");
}
