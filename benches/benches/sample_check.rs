//! Placeholder until the benchmark lands; replaced by the real criterion benchmark.
fn main() {}
