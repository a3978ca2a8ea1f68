//! What every node shares: the [`Node`] contract, its [`Poll`] outcome and errors, the slot that holds an
//! input's newest message in place, and the telemetry a stage publishes per tick.

use std::time::Instant;

use msg::{MAX_BATCHES_PER_TICK, MsgHeader, Payload, StageId, TelemetryMsg, Topic};

use crate::link::{Inlet, Link, LinkError, Outlet, Received};
use crate::stages::StageError;

/// What a poll did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// Published something: poll again.
    Busy,
    /// Waiting for an input, or until `wake_at` (a deadline), whichever comes first.
    Idle { wake_at: Option<Instant> },
    /// The run is over for this node.
    Done,
}

/// Why a node stopped.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error(transparent)]
    Stage(#[from] StageError),
    /// The lockstep plant waited too long for a tick's plan.
    #[error("no plan for tick {tick} within {seconds} s (newest plan: {newest})")]
    NoPlan { tick: u64, seconds: u64, newest: String },
    /// A tick's candidates did not all arrive.
    #[error("tick {tick}: checked {seen} of {total} candidates (a batch was lost)")]
    LostBatch { tick: u64, seen: usize, total: usize },
    /// The recorder fell so far behind that a reader queue overflowed.
    #[error("recorder: {0}")]
    Recording(String),
    /// The recorder could not write a record where it was told to.
    #[error("cannot write the records: {0}")]
    Sink(String),
}

/// A stage's node over link `L`: its ports and its part of the tick protocol. The ports are apart from the
/// node's state so a driver can wait on them while the node changes.
pub trait Node<L: Link> {
    type Ports;
    /// Its name in logs and errors (the stage's name, or `recorder`).
    const NAME: &'static str;
    fn open(&self, link: &L) -> Result<Self::Ports, LinkError>;
    fn poll(&mut self, ports: &Self::Ports) -> Result<Poll, NodeError>;
}

/// A message of topic `T` held in place by a reader of link `L`.
pub(crate) type Held<L, T> = <<L as Link>::Inlet<T> as Inlet<T>>::Held;

/// Largest jump of ticks between two messages of one topic a reader accepts: a reader may miss that many
/// (its queue overflowed, a realtime stage skipped ticks); a larger jump is a corrupt tick.
pub(crate) const MAX_TICK_JUMP: u64 = msg::RECORDER_BUFFER as u64;

/// Messages a node refused (invalid content, implausible tick), with a log line for the first few.
#[derive(Debug, Default)]
pub(crate) struct Refusals {
    count: u32,
    /// Per topic ([`msg::Topic::index`]), the tick of the last message refused for a jump: a writer back
    /// from a long absence is believed when its next message agrees with it.
    jumped: [Option<u64>; 6],
}

impl Refusals {
    /// Logs the first ten refusals of a node and counts all of them.
    pub fn note(&mut self, node: &str, what: &dyn core::fmt::Display) {
        self.count = self.count.saturating_add(1);
        if self.count <= 10 {
            tracing::warn!(node, "refused a message: {what}");
        }
    }

    pub fn count(&self) -> u32 {
        self.count
    }
}

/// Whether `message` is valid and its tick plausible after `newest` (the newest tick accepted so far on the
/// topic); counts and logs a refusal.
pub(crate) fn accept<T: Payload>(
    message: &T,
    newest: Option<u64>,
    node: &str,
    refusals: &mut Refusals,
) -> bool {
    if let Err(e) = message.validate() {
        refusals.note(node, &e);
        return false;
    }
    let tick = message.header().tick;
    if newest.is_some_and(|n| tick > n.saturating_add(MAX_TICK_JUMP)) {
        // A writer that was away longer than the jump (a stage down and restarted while a realtime plant went
        // on) comes back far ahead: two valid messages in a row that agree (the second not older than the
        // first and within the jump of it) resynchronise the reader; a lone corrupt tick does not.
        let jumped = &mut refusals.jumped[T::TOPIC.index()];
        if jumped.is_some_and(|j| tick >= j && tick <= j.saturating_add(MAX_TICK_JUMP)) {
            *jumped = None;
            return true;
        }
        *jumped = Some(tick);
        refusals.note(
            node,
            &format!(
                "{} of tick {tick} after tick {}: an implausible jump",
                T::TOPIC,
                newest.unwrap_or(0)
            ),
        );
        return false;
    }
    true
}

/// The newest message of an input, held in place, with its hop.
pub(crate) struct Slot<L: Link, T: Payload> {
    held: Option<Received<Held<L, T>>>,
    /// The newest tick accepted (also after the held message was released).
    newest: Option<u64>,
}

impl<L: Link, T: Payload> Slot<L, T> {
    pub fn new() -> Self {
        Self {
            held: None,
            newest: None,
        }
    }

    /// Take everything queued, keeping the newest valid message; invalid ones are refused (counted in
    /// `refusals`, logged by `node`).
    pub fn drain(
        &mut self,
        inlet: &L::Inlet<T>,
        node: &str,
        refusals: &mut Refusals,
    ) -> Result<(), LinkError> {
        self.drain_each(inlet, node, refusals, |_| {})
    }

    /// [`Slot::drain`], showing `each` every accepted message in arrival order.
    pub fn drain_each(
        &mut self,
        inlet: &L::Inlet<T>,
        node: &str,
        refusals: &mut Refusals,
        mut each: impl FnMut(&T),
    ) -> Result<(), LinkError> {
        while let Some(received) = inlet.try_receive()? {
            if !accept(&*received.message, self.newest, node, refusals) {
                continue;
            }
            each(&received.message);
            let tick = received.message.header().tick;
            self.newest = Some(self.newest.map_or(tick, |n| n.max(tick)));
            if self.held.as_ref().is_none_or(|h| tick >= h.message.header().tick) {
                self.held = Some(received);
            }
        }
        Ok(())
    }

    pub fn tick(&self) -> Option<u64> {
        self.held.as_ref().map(|m| m.message.header().tick)
    }

    /// The newest tick accepted on this input so far.
    pub fn newest_tick(&self) -> Option<u64> {
        self.newest
    }

    pub fn get(&self) -> Option<&T> {
        self.held.as_ref().map(|m| &*m.message)
    }

    pub fn hop_ns(&self) -> u64 {
        self.held.as_ref().map_or(0, |m| m.hop_ns)
    }

    pub fn release(&mut self) {
        self.held = None;
    }
}

/// What a stage measured for one tick; published on [`Topic::Telemetry`] before the stage's output.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Measured {
    pub compute_ns: u64,
    pub hops_ns: [u64; 6],
    pub batch_hops_ns: [u64; MAX_BATCHES_PER_TICK],
    pub batches: u32,
    pub cycle_ns: u64,
    pub refused: u32,
}

impl Measured {
    pub fn new() -> Self {
        Self {
            compute_ns: 0,
            hops_ns: [0; 6],
            batch_hops_ns: [0; MAX_BATCHES_PER_TICK],
            batches: 0,
            cycle_ns: 0,
            refused: 0,
        }
    }

    pub fn hop(&mut self, topic: Topic, hop_ns: u64) {
        self.hops_ns[topic.index()] = hop_ns;
    }

    pub fn publish<O: Outlet<TelemetryMsg>>(
        &self,
        outlet: &O,
        stage: StageId,
        tick: u64,
    ) -> Result<(), LinkError> {
        outlet.publish(|t| {
            t.header = MsgHeader {
                compute_time_ns: self.compute_ns,
                ..MsgHeader::new(tick)
            };
            t.stage = stage as u32;
            t.batches = self.batches;
            t.hops_ns = self.hops_ns;
            t.batch_hops_ns = self.batch_hops_ns;
            t.cycle_ns = self.cycle_ns;
            t.refused = self.refused;
        })
    }
}

/// Nanoseconds since `start`.
pub(crate) fn ns_since(start: Instant) -> u64 {
    start.elapsed().as_nanos() as u64
}
