//! A driver for profilers and for a loaded machine: the parts of the `sample_check` benchmark's tick
//! (prepare, generate, screen + finish) on the calling thread, each timed by the thread's CPU clock
//! (`CLOCK_THREAD_CPUTIME_ID`), which does not count the time another process holds the core. Wall-clock
//! criterion figures on a 2-core machine shared with a build move by 2x; the CPU time of a serial part moves
//! by a few per cent, so this is the tool for comparing two versions of the kernel while something else
//! runs. It is not the benchmark: budgets are judged on criterion's figures on a quiet machine.
//!
//! Run: `cargo run --release -p benches --bin sample_check_profile -- [REPS] [OBSTACLE_DS_M] [grid]`
//! (defaults 300 and 15; `grid` for version 6's candidate set), or under `perf record`.

use benches::sample_scene::setup;
use sampler::{Instructions, SamplerConfig};

/// The calling thread's CPU time, ns.
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec for the call to fill.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Median and minimum of `samples`, µs.
fn summary(samples: &mut [u64]) -> (f64, f64) {
    samples.sort_unstable();
    (samples[samples.len() / 2] as f64 / 1e3, samples[0] as f64 / 1e3)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let reps: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(300).max(1);
    let obstacle_ds: f64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(15.0);
    let config = match args.next().as_deref() {
        Some("grid") => SamplerConfig::grid_only(),
        _ => SamplerConfig::default(),
    };
    let mut t = setup(obstacle_ds, &config);
    let n = t.batch.len();
    let mut parts: [(&str, Vec<u64>); 5] = [
        ("prepare", Vec::with_capacity(reps)),
        ("generate (portable)", Vec::with_capacity(reps)),
        ("generate (avx2)", Vec::with_capacity(reps)),
        ("generate (fastest)", Vec::with_capacity(reps)),
        ("screen + finish", Vec::with_capacity(reps)),
    ];
    let mut feasible = 0;
    for _ in 0..reps {
        let t0 = thread_cpu_ns();
        t.prepare();
        let t1 = thread_cpu_ns();
        t.sampler
            .generate_in(Instructions::Portable, 0, &mut t.batch)
            .expect("the tick's range");
        let t2 = thread_cpu_ns();
        t.sampler
            .generate_in(Instructions::Avx2, 0, &mut t.batch)
            .expect("the tick's range");
        let t3 = thread_cpu_ns();
        t.generate(false);
        let t4 = thread_cpu_ns();
        feasible = std::hint::black_box(t.check(false)).counts.feasible;
        let t5 = thread_cpu_ns();
        for (part, ns) in parts
            .iter_mut()
            .zip([t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4])
        {
            part.1.push(ns);
        }
    }
    println!(
        "obstacle {obstacle_ds} m ahead, {n} candidates, {feasible} feasible; fastest instructions {:?}; \
         thread CPU time over {reps} ticks:",
        Instructions::detect()
    );
    for (name, samples) in &mut parts {
        let (median, min) = summary(samples);
        println!("  {name:<20} median {median:8.1} us  min {min:8.1} us");
    }
}
