//! Every payload that crosses a process boundary in the saarti pipeline (DESIGN section 9), defined once,
//! one file per message, with the topics that carry them and their quality of service.
//!
//! Each type is `#[repr(C)]`, `ZeroCopySend` with an explicit `#[type_name]` that carries the layout version,
//! made of plain numbers only (every all-zero value is valid, so [`Payload::zeroed`] is a valid message), and
//! has fixed capacities with the length in use inside. Every message starts with a [`MsgHeader`]: the tick
//! it belongs to, a monotonic publish time (CLOCK_MONOTONIC, shared by all processes of the machine), the
//! compute time of the stage that wrote it, the layout version and flags, so a reader can measure the hop,
//! refuse a writer built from another layout, and see the end of the run ([`FLAG_RUN_OVER`]).
//!
//! In-process runs (`--mode inproc`) pass the very same structs through an in-memory link, which is what
//! makes the two modes give identical records. This crate depends on the vehicle model (whose shared types
//! derive the zero-copy marker with its `zero-copy` feature) and on iceoryx2's derive only: the transport
//! is the `transport` crate's.
//!
//! | topic | payload | from -> to |
//! |---|---|---|
//! | `plant/state` | [`PlantStateMsg`] | plant -> publisher, sampler, optimizer, recorder |
//! | `scene` | [`SceneMsg`] | publisher -> sampler, checker, optimizer, recorder |
//! | `sampler/candidates` | slices of [`model::Candidate`] with a [`CandidateBatchHeader`] | sampler -> checker |
//! | `checker/warm_start` | [`WarmStartMsg`] | checker -> optimizer, recorder |
//! | `optimizer/plan` | [`PlanMsg`] | optimizer -> plant, sampler, recorder |
//! | `telemetry` | [`TelemetryMsg`] | every stage -> recorder |

pub mod bytes;
mod candidates;
mod header;
pub mod layout;
mod plan;
mod plant_state;
mod scene;
mod stage;
mod telemetry;
mod topic;
mod warm_start;

pub use candidates::{CandidateBatchHeader, CandidatePayload};
pub use header::{FLAG_RUN_OVER, Invalid, LAYOUT_VERSION, MsgHeader, Payload};
pub use plan::{PlanMsg, QpSolverCode, QpStatusCode};
pub use plant_state::{CommandSource, PlantStateMsg};
pub use scene::SceneMsg;
pub use stage::StageId;
pub use telemetry::TelemetryMsg;
pub use topic::{MAX_BATCHES_PER_TICK, MAX_CANDIDATES_PER_BATCH, Qos, RECORDER_BUFFER, STATE_HISTORY, Topic};
pub use warm_start::WarmStartMsg;

/// The zero-copy marker (trait and derive) the payloads implement, re-exported for the transport.
pub use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Import of the derive and the trait under one name inside this crate.
mod zero_copy {
    pub use iceoryx2_bb_derive_macros::ZeroCopySend;
    pub use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
}
