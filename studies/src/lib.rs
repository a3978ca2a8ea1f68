//! The studies around the runtime: what a run leaves under `--out` ([`output`]), the Monte Carlo study of
//! the paper's Table II ([`montecarlo`]), the SAA-RTI vs SSS-MPC comparison and the local-minima experiment
//! ([`experiments`]), their statistics ([`stats`]) and pictures ([`render`], [`svg`]), the MCAP recording of
//! a run ([`recording`]), its replay ([`replay`]) and the recorder beside a live pipeline ([`live`]). Every
//! run of a study is an in-process closed loop of the runtime; only [`live`] reads iceoryx2 services
//! (through the runtime's link), to record a pipeline it did not start.

pub mod experiments;
pub mod feasibility;
pub mod live;
pub mod manifest;
pub mod montecarlo;
pub mod output;
pub mod recording;
pub mod render;
pub mod replay;
pub mod stats;
pub mod svg;

/// Why a study could not run.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A flag or an input file of the study is wrong (exit code 2).
    #[error("{0}")]
    BadInput(String),
    /// A shard's runs.csv cannot be read or holds a bad row.
    #[error("{path}: {message}")]
    Shard { path: String, message: String },
    #[error(transparent)]
    Run(#[from] runtime::RunError),
    #[error(transparent)]
    Stage(#[from] runtime::stages::StageError),
    #[error("initial condition: {0}")]
    Trim(#[from] plant::TrimError),
    #[error(transparent)]
    Config(#[from] model::ConfigError),
    #[error("sampler: {0}")]
    Sampler(#[from] sampler::SamplerError),
    /// The local-minima experiment found no candidate on one side of the obstacle to start the SQP from.
    #[error("the sampler produced no candidate on one side of the obstacle")]
    NoGuess,
    #[error("cannot set up the worker pool: {0}")]
    Pool(#[from] rayon::ThreadPoolBuildError),
}

impl StudyError {
    /// Whether the study's input is at fault (a flag, a shard file) rather than a run.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, StudyError::BadInput(_) | StudyError::Shard { .. })
    }
}
