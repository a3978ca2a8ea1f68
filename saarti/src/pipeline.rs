//! `--mode ipc`: the five stages as processes over iceoryx2 shared memory.

use crate::run::{RunError, RunOptions, RunOutcome};
use crate::scenario::Scenario;

/// Until the process pipeline lands (issue 5) ipc mode is refused with a clear message.
pub fn run_ipc(_scenario: &Scenario, _options: &RunOptions) -> Result<RunOutcome, RunError> {
    Err(RunError::Pipeline(
        "--mode ipc is not available in this build yet; use --mode inproc".to_string(),
    ))
}
