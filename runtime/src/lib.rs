//! The saarti runtime: the five stages of Algorithm 1 over the pipeline's payloads, the one tick protocol
//! that drives them, over an in-memory link (`--mode inproc`) or iceoryx2 (`--mode ipc`), the recorder that
//! assembles each tick's record by reading what the stages publish, the stage processes and the runner that
//! launches them. docs/ARCHITECTURE.md draws the whole.
//!
//! - [`stages`]: each stage as a [`stages::Stage`]: allocated in `new`, then `step(input, &mut output)`;
//! - [`link`]: the [`link::Link`] abstraction and its two implementations, [`link::mem`] and [`link::ipc`];
//! - [`node`]: the tick protocol of each stage (which messages pair up, when a stage runs, its telemetry)
//!   and the [`node::Recorder`];
//! - [`inproc`]: every node polled in pipeline order in this process;
//! - [`process`]: one node in one process; [`launcher`]: starting, watching and stopping the five;
//! - [`run`]: [`run::run`] and its [`outcome::RunOutcome`] or [`error::RunError`]; [`summary`] the run's
//!   JSON contract;
//! - [`scenario`], [`options`]: what a run is asked to do;
//! - [`threads`]: the rayon pools of the tick path (in process, and per stage process).

pub mod draws;
pub mod episodes;
pub mod error;
pub mod fault;
pub mod inproc;
pub mod launcher;
pub mod link;
pub mod node;
pub mod options;
pub mod outcome;
pub mod process;
pub mod progress;
pub mod record;
pub mod run;
pub mod scenario;
pub mod soak;
pub mod stages;
pub mod summary;
pub mod threads;

pub use options::{Clock, Mode, OnFailure, RunOptions, Strategy, Waiting};
pub use run::{RunError, RunOutcome, run, run_with};
pub use scenario::{Preset, Scenario};
