//! One tick of sample + check on one thread, for instruction counts that do not depend on the load of
//! the machine:
//!
//! ```text
//! cargo build --release -p sampler --example profile_tick
//! valgrind --tool=callgrind --toggle-collect='*profile_tick*work*' \
//!     target/release/examples/profile_tick blocked 3
//!     target/release/examples/profile_tick blocked 3 [grid-only]
//! ```
//! The scene is the benchmark's (benches/benches/sample_check.rs): the wet R = 100 m curve at 15 m/s with
//! the obstacle on the line 15 m ahead (`blocked`: no candidate is feasible) or 25 m ahead (`feasible`),
//! trimmed by the controller model rather than the plant. Each of the `ticks` repetitions prepares, generates
//! the candidates (1064 by default, 1009 with `grid-only`: version 6's set) and checks them three ways; the
//! work of each is in its own function, so callgrind's inclusive counts give each part per tick.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Instant;

use model::{Candidate, Input, InputPolytope, Scene, State, Trajectory};
use sampler::{Checker, Sampler, SamplerConfig, Selection};

use common::*;

struct Setup {
    sampler: Sampler,
    checker: Checker,
    scene: Scene,
    set: InputPolytope,
    x: State,
    u: Input,
    previous: Trajectory,
    batch: Vec<Candidate>,
}

fn setup(obstacle_ds: f64, config: &SamplerConfig) -> Setup {
    let (x, u) = steady_cornering(15.0, 0.01, 0.0, WET);
    let scene = scene(0.01, WET, &[obstacle_ahead(0.0, obstacle_ds, 0.0)], 0.0);
    let set = input_set(WET);
    let mut sampler =
        Sampler::new(config, vehicle(), model::Discretization::default()).expect("a valid sampler");
    let checker = checker();
    // A first tick without a previous plan; its warm start plays the optimizer's previous plan after.
    sampler.prepare(&x, &u, &scene, None).expect("a valid tick");
    let first = generate_all(&sampler);
    let mut selection = Selection::new();
    checker.check_full(&first, &scene, &set, &mut selection);
    let previous = selection.chosen_in(&first).expect("a warm start").trajectory;
    let batch = vec![Candidate::zeroed(); config.max_candidates()];
    Setup {
        sampler,
        checker,
        scene,
        set,
        x,
        u,
        previous,
        batch,
    }
}

#[inline(never)]
fn work_generate(t: &mut Setup) {
    t.sampler
        .prepare(&t.x, &t.u, &t.scene, Some(&t.previous))
        .expect("a valid tick");
    t.sampler.generate(0, &mut t.batch).expect("in range");
}

#[inline(never)]
fn work_fast(t: &Setup) -> Selection {
    let mut selection = Selection::new();
    let mut first_failures = sampler::FirstFailures::default();
    // five batches, as the pipeline sends them
    let batches: Vec<&[Candidate]> = t.batch.chunks(t.batch.len().div_ceil(5)).collect();
    for batch in &batches {
        t.checker
            .screen_serial(batch, &t.scene, &t.set, &mut selection, &mut first_failures);
    }
    t.checker.finish_serial(
        batches.iter().copied(),
        &first_failures,
        &t.scene,
        &t.set,
        &mut selection,
    );
    selection
}

#[inline(never)]
fn work_full(t: &Setup) -> Selection {
    let mut selection = Selection::new();
    t.checker
        .check_full_serial(&t.batch, &t.scene, &t.set, &mut selection);
    selection
}

/// FNV-1a over the bits of every state and input of the candidates: equal hashes from two builds (say,
/// another target CPU) show that they rolled out the same candidates to the last bit.
fn hash(candidates: &[Candidate]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for c in candidates {
        let t = &c.trajectory;
        let n = t.len as usize;
        let values = t.states[..=n]
            .iter()
            .flatten()
            .chain(t.inputs[..n].iter().flatten());
        for v in values {
            for byte in v.to_bits().to_le_bytes() {
                h = (h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    h
}

fn main() {
    let mut args = std::env::args().skip(1);
    let scene = args.next().unwrap_or_else(|| "blocked".into());
    let ticks: usize = args.next().and_then(|n| n.parse().ok()).unwrap_or(1);
    // `grid-only`: version 6's candidate set (the DESIGN grid and the previous plan), for comparison
    let config = match args.next().as_deref() {
        Some("grid-only") => SamplerConfig::grid_only(),
        _ => SamplerConfig::default(),
    };
    let ds = match scene.as_str() {
        "blocked" => 15.0,
        "feasible" => 25.0,
        other => match other.parse() {
            Ok(ds) => ds,
            Err(_) => {
                eprintln!("usage: profile_tick blocked|feasible|DS_IN_M [ticks] (got {other})");
                std::process::exit(2);
            }
        },
    };
    let mut t = setup(ds, &config);
    // Wall-clock medians of each part, one thread (the instruction counts are callgrind's).
    let mut times = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..ticks {
        let start = Instant::now();
        work_generate(&mut t);
        let generated = Instant::now();
        let fast = black_box(work_fast(&t));
        let screened = Instant::now();
        let full = black_box(work_full(&t));
        let checked = Instant::now();
        assert_eq!(fast.chosen().map(|c| c.index), full.chosen().map(|c| c.index));
        times[0].push(generated - start);
        times[1].push(screened - generated);
        times[2].push(checked - screened);
    }
    for (name, mut samples) in ["generate", "fast check", "full check"].into_iter().zip(times) {
        samples.sort_unstable();
        if let Some(median) = samples.get(samples.len() / 2) {
            println!(
                "{scene}: {name} median {:.3} ms over {ticks} ticks",
                median.as_secs_f64() * 1e3
            );
        }
    }
    let mut full = Selection::new();
    t.checker.check_full_serial(&t.batch, &t.scene, &t.set, &mut full);
    let fast = work_fast(&t);
    println!("{scene}: every reason {:?}", full.counts);
    println!("{scene}: hash of every candidate's bits {:016x}", hash(&t.batch));
    println!("{scene}: first failure {:?}", fast.counts);
}
