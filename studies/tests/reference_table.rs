//! The behaviour contract: the Monte Carlo study of the default seed, reduced to 8 draws per cell, gives
//! exactly the committed reference table and runs (studies/tests/reference/). A change that is meant to
//! change results regenerates them in the same commit as docs/RESULTS.md
//! (`SAARTI_BLESS=1 cargo test --release -p studies --test reference_table`); any other change must leave
//! them byte for byte as they are.

use std::path::PathBuf;

use runtime::scenario::Scenario;
use studies::montecarlo::{execute_all, table_specs, tabulate};

/// Seed of the default study and draws per cell of the reduced one.
const SEED: u64 = 2019;
const RUNS_PER_CELL: usize = 8;

fn reference(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference")
        .join(name)
}

fn csv_text(rows: &[studies::montecarlo::RunRow]) -> String {
    let mut writer = csv::Writer::from_writer(Vec::new());
    for row in rows {
        writer.serialize(row).unwrap();
    }
    String::from_utf8(writer.into_inner().unwrap()).unwrap()
}

#[test]
fn the_reduced_default_study_gives_the_committed_reference_table() {
    let base = Scenario::default();
    let specs = table_specs(&base, RUNS_PER_CELL, SEED, None);
    let rows = execute_all(&base, &specs, 0).unwrap();
    let table = tabulate(&rows, RUNS_PER_CELL, SEED);
    let got = [
        ("montecarlo-seed2019-8.txt", table.render()),
        ("montecarlo-seed2019-8-runs.csv", csv_text(&rows)),
    ];
    if std::env::var_os("SAARTI_BLESS").is_some() {
        for (name, text) in &got {
            std::fs::write(reference(name), text).unwrap();
        }
        return;
    }
    for (name, text) in &got {
        let want = std::fs::read_to_string(reference(name))
            .unwrap_or_else(|e| panic!("{name}: {e}; generate it with SAARTI_BLESS=1"));
        if *text != want {
            let first = text
                .lines()
                .zip(want.lines())
                .position(|(a, b)| a != b)
                .unwrap_or(text.lines().count().min(want.lines().count()));
            panic!(
                "{name} differs from the committed reference at line {} (got {:?}, reference {:?}); a change \
                 meant to change results regenerates it with SAARTI_BLESS=1 together with docs/RESULTS.md",
                first + 1,
                text.lines().nth(first),
                want.lines().nth(first)
            );
        }
    }
}
