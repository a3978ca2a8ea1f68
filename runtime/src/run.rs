//! Running a scenario, in this process or across processes: both run the same nodes ([`crate::node`]),
//! recorded by the same recorder, and give the same [`RunOutcome`].

pub use crate::error::RunError;
use crate::options::{Mode, RunOptions};
pub use crate::outcome::RunOutcome;
use crate::scenario::Scenario;

/// Run the scenario with the given options.
pub fn run(scenario: &Scenario, options: &RunOptions) -> Result<RunOutcome, RunError> {
    match options.mode {
        Mode::Inproc => crate::inproc::run_inproc(scenario, options),
        Mode::Ipc => {
            let recording = crate::launcher::run_pipeline(scenario, options)?;
            RunOutcome::new(scenario, options, recording)
        }
    }
}
