//! The records of a run reach its sink through the writer thread (`runtime::record::WriterThread`, off the
//! tick's path): every record, in tick order, the same as the run's own; a sink that fails ends the run as
//! failed with the records before the failure kept.

use std::sync::{Arc, Mutex};

use runtime::record::{RecordSink, TickRecord};
use runtime::scenario::Scenario;
use runtime::summary::End;
use runtime::{RunOptions, Strategy};

/// Keeps the ticks it is given; fails at `fail_at` if set.
struct Collect {
    ticks: Arc<Mutex<Vec<u64>>>,
    fail_at: Option<u64>,
}

impl RecordSink for Collect {
    fn record(&mut self, record: &TickRecord) -> std::io::Result<()> {
        if self.fail_at == Some(record.tick) {
            return Err(std::io::Error::other("disk full"));
        }
        self.ticks.lock().unwrap().push(record.tick);
        Ok(())
    }
}

#[test]
fn every_record_reaches_the_sink_in_order() {
    let ticks = Arc::new(Mutex::new(Vec::new()));
    let sink = Collect {
        ticks: Arc::clone(&ticks),
        fail_at: None,
    };
    let scenario = Scenario::default();
    let outcome = runtime::run_with(
        &scenario,
        &RunOptions::inproc(Strategy::SaaRti),
        Some(Box::new(sink)),
    )
    .expect("the default scenario runs");
    let written = ticks.lock().unwrap().clone();
    let recorded: Vec<u64> = outcome.records.iter().map(|r| r.tick).collect();
    assert!(recorded.len() > 10);
    assert_eq!(written, recorded);
}

#[test]
fn a_failing_sink_fails_the_run_and_keeps_the_records_before() {
    let ticks = Arc::new(Mutex::new(Vec::new()));
    let sink = Collect {
        ticks: Arc::clone(&ticks),
        fail_at: Some(5),
    };
    let scenario = Scenario::default();
    let outcome = runtime::run_with(
        &scenario,
        &RunOptions::inproc(Strategy::SaaRti),
        Some(Box::new(sink)),
    )
    .expect("a sink's failure is an ending, not an error");
    assert_eq!(outcome.summary.end, End::Failed, "{:?}", outcome.summary.failure);
    assert!(
        outcome.summary.failure.contains("disk full"),
        "{}",
        outcome.summary.failure
    );
    assert_eq!(*ticks.lock().unwrap(), vec![0, 1, 2, 3, 4]);
}
