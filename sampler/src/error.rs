//! Errors of the per-tick calls (configuration errors are [`model::ConfigError`]).

use thiserror::Error;

/// Why a per-tick call of the [`Sampler`](crate::Sampler) refused its input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SamplerError {
    /// The measured state holds a NaN or an infinity.
    #[error("the measured state is not finite: {0:?}")]
    NonFiniteState([f64; 6]),
    /// The last applied input holds a NaN or an infinity.
    #[error("the last applied input is not finite: {0:?}")]
    NonFiniteInput([f64; 2]),
    /// The scene's friction value cannot drive the model.
    #[error("the scene's friction coefficient must be finite and > 0, got {0}")]
    InvalidFriction(f64),
    /// The scene's road has an edge that is not a finite number.
    #[error("the scene's road band [{0}, {1}] m is not finite")]
    InvalidRoad(f64, f64),
    /// `generate` was called before `prepare`.
    #[error("generate was called before prepare")]
    NotPrepared,
    /// The requested candidates are not all in this tick's set.
    #[error("candidates {first}..{end} requested, but this tick has {count}")]
    OutOfRange { first: usize, end: usize, count: usize },
}
