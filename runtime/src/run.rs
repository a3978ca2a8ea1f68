//! Running a scenario, in this process or across processes: both run the same nodes ([`crate::node`]),
//! recorded by the same recorder, and give the same [`RunOutcome`].

pub use crate::error::RunError;
use crate::options::{Mode, RunOptions};
pub use crate::outcome::RunOutcome;
use crate::record::{RecordSink, WriterThread};
use crate::scenario::Scenario;

/// Run the scenario with the given options.
pub fn run(scenario: &Scenario, options: &RunOptions) -> Result<RunOutcome, RunError> {
    run_with(scenario, options, None)
}

/// Run the scenario, handing every record to `sink` as soon as it is complete (so a failed or interrupted
/// run keeps every tick before its end), on a writer thread of its own ([`WriterThread`]), so the sink's
/// writes are not in the tick's time.
pub fn run_with(
    scenario: &Scenario,
    options: &RunOptions,
    sink: Option<Box<dyn RecordSink>>,
) -> Result<RunOutcome, RunError> {
    let sink = match sink {
        Some(sink) => {
            Some(Box::new(WriterThread::spawn(sink).map_err(RunError::Writer)?) as Box<dyn RecordSink>)
        }
        None => None,
    };
    match options.mode {
        Mode::Inproc => crate::inproc::run_inproc_with(scenario, options, sink),
        Mode::Ipc => {
            let run = crate::launcher::run_pipeline(scenario, options, sink)?;
            RunOutcome::ended(scenario, options, run.recording, run.ending)
        }
    }
}
