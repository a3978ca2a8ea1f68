//! Why a run failed.

use crate::launcher::PipelineError;
use crate::link::LinkError;
use crate::node::NodeError;
use crate::stages::StageError;

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Stage(#[from] StageError),
    #[error(transparent)]
    Node(#[from] NodeError),
    #[error(transparent)]
    Link(#[from] LinkError),
    /// In-process lockstep: a pass over the nodes produced nothing, so nothing will ever come.
    #[error("the in-process pipeline stalled at tick {tick}: no stage could proceed")]
    Stalled { tick: u64 },
    /// The multi-process pipeline failed (a child, the start-up, the namespace).
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// The thread that writes the records (`--out`) could not be started.
    #[error("cannot start the record writer thread: {0}")]
    Writer(std::io::Error),
    /// The recording ended without the run's final state.
    #[error("the recording of the run is incomplete: {0}")]
    Incomplete(&'static str),
}

impl RunError {
    /// Whether the scenario itself is the problem (bad input: exit code 2) rather than the run.
    pub fn is_bad_scenario(&self) -> bool {
        matches!(self, RunError::Stage(StageError::Trim(_) | StageError::Config(_)))
    }
}
