//! The link between the stages: the same node code ([`crate::node`]) runs over an in-memory link
//! ([`mem`], `--mode inproc`) and over iceoryx2 shared memory ([`ipc`], `--mode ipc`). A link hands out
//! typed ports; writers fill a message in place and send it, readers read it in place, every message is
//! stamped with its publish time so a reader can measure the hop. No port copies a message.

use core::ops::Deref;

use model::Candidate;
use msg::{CandidateBatchHeader, Payload, Topic};

pub mod ipc;
pub mod mem;

/// A link failed (transport error, or a message that cannot be read).
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    Ipc(#[from] transport::IpcError),
    /// A batch longer than the writer was opened for.
    #[error("{topic}: a batch of {len} candidates exceeds the writer's capacity {capacity}")]
    BatchTooLong {
        topic: Topic,
        len: usize,
        capacity: usize,
    },
}

/// A message held in place with the one-way latency it had, ns.
pub struct Received<H> {
    pub message: H,
    pub hop_ns: u64,
}

/// Writes the messages of one topic.
pub trait Outlet<T: Payload> {
    /// Loan a message (zeroed, this build's layout version), let `fill` write it in place, stamp the publish
    /// time and deliver it to every reader. Never blocks: a full reader queue loses its oldest message.
    fn publish<R>(&self, fill: impl FnOnce(&mut T) -> R) -> Result<R, LinkError>;
}

/// Reads the messages of one topic, oldest first.
pub trait Inlet<T: Payload> {
    /// A message held in place; dropping it returns the memory to the writer.
    type Held: Deref<Target = T>;
    /// The oldest queued message, or `None`.
    fn try_receive(&self) -> Result<Option<Received<Self::Held>>, LinkError>;
}

/// A batch of candidates held in place.
pub trait HeldBatch: Deref<Target = [Candidate]> {
    fn header(&self) -> &CandidateBatchHeader;
}

/// Writes the candidate batches of a tick.
pub trait BatchOutlet {
    /// Loan a batch of `len` candidates, let `fill` write the header and every candidate in place, stamp and
    /// deliver it.
    fn publish<R>(
        &self,
        len: usize,
        fill: impl FnOnce(&mut CandidateBatchHeader, &mut [Candidate]) -> R,
    ) -> Result<R, LinkError>;
}

/// Reads candidate batches, oldest first.
pub trait BatchInlet {
    type Held: HeldBatch;
    fn try_receive(&self) -> Result<Option<Received<Self::Held>>, LinkError>;
}

/// A kind of link: how ports of every topic are made.
pub trait Link {
    type Outlet<T: Payload>: Outlet<T>;
    type Inlet<T: Payload>: Inlet<T>;
    type BatchOutlet: BatchOutlet;
    type BatchInlet: BatchInlet;

    fn outlet<T: Payload>(&self) -> Result<Self::Outlet<T>, LinkError>;
    /// A reader with a stage's queue.
    fn inlet<T: Payload>(&self) -> Result<Self::Inlet<T>, LinkError>;
    /// A reader with the deepest queue the topic admits (the recorder's).
    fn deep_inlet<T: Payload>(&self) -> Result<Self::Inlet<T>, LinkError>;
    /// The candidate writer, for batches of up to `max_len` candidates.
    fn batch_outlet(&self, max_len: usize) -> Result<Self::BatchOutlet, LinkError>;
    fn batch_inlet(&self) -> Result<Self::BatchInlet, LinkError>;
}
