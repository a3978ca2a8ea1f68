//! Helpers of the tests that run `saarti` as a process (faults.rs, soak.rs).

use std::process::{Command, Output};
use std::time::{Duration, Instant};

use transport::{Namespace, list_services};

pub fn saarti() -> Command {
    Command::new(env!("CARGO_BIN_EXE_saarti"))
}

/// The JSON object on the last line of stdout.
pub fn summary(out: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .last()
        .unwrap_or_else(|| panic!("no output; stderr: {}", String::from_utf8_lossy(&out.stderr)));
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
}

/// Nothing of namespace `ns` is left in shared memory (within 3 s).
pub fn assert_clean(ns: &str) {
    let ns = Namespace::new(ns).unwrap();
    let started = Instant::now();
    loop {
        let left = list_services(&ns).unwrap();
        if left.is_empty() {
            return;
        }
        assert!(
            started.elapsed() < Duration::from_secs(3),
            "services of {ns} remain: {:?}",
            left.iter().map(|s| &s.name).collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
