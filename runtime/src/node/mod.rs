//! The tick protocol, written once: each stage's node waits for the inputs of a tick on its ports, calls
//! its [`crate::stages::Stage`], publishes the output and its telemetry. The same nodes run over the
//! in-memory link (every node polled in pipeline order on one thread, [`crate::inproc`]) and over iceoryx2
//! (one node per process, woken by the transport, [`crate::process`]); only the link differs.
//!
//! A node never blocks: [`Node::poll`] does what the messages queued so far allow and says whether it did
//! something, is waiting (until when, if a deadline matters), or is done with the run.
//!
//! Pairing of messages by tick: each input keeps the newest message received; a tick is processed when all
//! inputs carry the same tick. In lockstep the inputs of a tick always line up; in realtime an input that
//! falls behind is overtaken by newer ones, so a stage always works on the newest complete set. The checker
//! and the optimizer, whose inputs of one tick come from stages a tick's work apart, also keep the last few
//! scenes and states by tick ([`recent`]), so a chain slower than a tick still completes ticks, late.

mod checker;
mod optimizer;
mod plant;
mod protocol;
mod publisher;
mod recent;
mod recorder;
mod sampler;

pub use checker::{CheckerNode, CheckerPorts};
pub use optimizer::{OptimizerNode, OptimizerPorts};
pub use plant::{LOCKSTEP_STALL, PlantNode, PlantPorts};
pub use publisher::{PublisherNode, PublisherPorts};
pub use recorder::{Messages, Recorder, RecorderPorts, Recording};
pub use sampler::{SamplerNode, SamplerPorts};

pub use protocol::{Node, NodeError, Poll};
