//! The quality of service of every topic, explicit and bounded, and the shared memory it costs.
//!
//! iceoryx2 preallocates, per publisher, one data segment of
//! `max_subscribers * (subscriber_buffer + subscriber_max_borrowed) + history + max_loaned` chunks, each
//! holding iceoryx2's header, the user header and the payload (times the slice length for candidates). The
//! segment is zeroed when the publisher is created, so these bytes are resident in `/dev/shm` for the
//! publisher's life. Subscribers, listeners and notifiers cost a few hundred bytes each.
//!
//! Every service has safe overflow: when a subscriber's buffer is full the publisher replaces the oldest
//! sample in it, so a slow, stalled or dead subscriber never blocks the pipeline; it only misses samples.

use core::mem::{align_of, size_of};

use iceoryx2::service::header::publish_subscribe::Header as IoxHeader;

use super::batch::BatchConfig;
use super::names::Topic;
use crate::msg::{CandidateBatchHeader, PlanMsg, PlantStateMsg, SceneMsg, WarmStartMsg};
use crate::trajectory::Candidate;

/// Most batches one tick may split its candidates into: the checker's buffer holds a whole tick and the
/// checker may hold all of a tick's batches in place at once.
pub const MAX_BATCHES_PER_TICK: usize = 8;

/// Largest candidate slice a batch publisher may be opened with (the sampler's grid capacity,
/// `sampler::config::MAX_CANDIDATES`).
pub const MAX_CANDIDATES_PER_BATCH: usize = 4096;

/// Largest event id on the event services (only id 0, "new sample", is sent).
pub const EVENT_ID_MAX: usize = 1;

/// Nodes (processes or in-process stages) that may open one service at a time: the five stages, observers
/// and tests with room to spare.
const MAX_NODES: usize = 16;

/// The QoS of one topic: the same values are requested by every process (open or create), so whichever
/// process creates the service, all agree, and a service left by another build is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Publishers the service admits: one writer per topic and namespace (a second one is refused).
    pub max_publishers: usize,
    /// Subscribers the service admits: the pipeline's readers plus spare slots for observers and tests.
    /// Every slot costs `subscriber_buffer + subscriber_max_borrowed` chunks of the publisher's segment.
    pub max_subscribers: usize,
    /// Nodes that may open the service at the same time.
    pub max_nodes: usize,
    /// Samples a subscriber's queue holds before the publisher overwrites the oldest (safe overflow).
    pub subscriber_buffer: usize,
    /// Newest samples the publisher keeps for a subscriber that connects late (delivered on connect).
    pub history: usize,
    /// Samples a subscriber may hold (read in place) at the same time.
    pub subscriber_max_borrowed: usize,
    /// Samples a publisher may have loaned at the same time (for candidates the default of
    /// [`BatchConfig::max_loaned`]; the batch publisher chooses its own).
    pub publisher_max_loaned: usize,
    /// Always true: a full subscriber queue drops its oldest sample instead of blocking the publisher.
    pub safe_overflow: bool,
}

impl Topic {
    /// The QoS of the topic's publish-subscribe service; its event service admits as many notifiers and
    /// listeners as the service has publishers and subscribers.
    pub const fn qos(self) -> Qos {
        // One message per tick per topic: a queue of 4 rides out a late reader, history 1 lets a reader that
        // starts late (an observer, a restarted stage) see the last message at once.
        let small = Qos {
            max_publishers: 1,
            max_subscribers: 2,
            max_nodes: MAX_NODES,
            subscriber_buffer: 4,
            history: 1,
            subscriber_max_borrowed: 2,
            publisher_max_loaned: 2,
            safe_overflow: true,
        };
        match self {
            // publisher, sampler + 2 observers
            Topic::PlantState => Qos {
                max_subscribers: 4,
                ..small
            },
            // sampler, checker, optimizer + 1 observer
            Topic::Scene => Qos {
                max_subscribers: 4,
                ..small
            },
            // checker + 1 observer; a whole tick (up to MAX_BATCHES_PER_TICK batches) queued and held; no
            // history (a stray batch of an old tick is of no use to a late reader).
            Topic::Candidates => Qos {
                max_subscribers: 2,
                subscriber_buffer: MAX_BATCHES_PER_TICK,
                history: 0,
                subscriber_max_borrowed: MAX_BATCHES_PER_TICK,
                publisher_max_loaned: 4,
                ..small
            },
            // optimizer + 1 observer
            Topic::WarmStart => Qos {
                max_subscribers: 2,
                ..small
            },
            // plant, sampler + 2 observers (the Python example, test subscribers)
            Topic::Plan => Qos {
                max_subscribers: 4,
                ..small
            },
        }
    }

    /// Size and alignment of the payload element and of the user header of the topic.
    const fn layout(self) -> PayloadLayout {
        const NO_HEADER: (usize, usize) = (0, 1);
        let (payload, user_header) = match self {
            Topic::PlantState => (of::<PlantStateMsg>(), NO_HEADER),
            Topic::Scene => (of::<SceneMsg>(), NO_HEADER),
            Topic::Candidates => (of::<Candidate>(), of::<CandidateBatchHeader>()),
            Topic::WarmStart => (of::<WarmStartMsg>(), NO_HEADER),
            Topic::Plan => (of::<PlanMsg>(), NO_HEADER),
        };
        PayloadLayout {
            header: of::<IoxHeader>(),
            user_header,
            payload,
        }
    }

    /// Shared memory the topic's publisher preallocates. `batch` matters only for
    /// [`Topic::Candidates`] (its slice length and loans); the other topics carry one message per sample.
    pub fn publisher_memory(self, batch: BatchConfig) -> PublisherMemory {
        let qos = self.qos();
        let (slice_len, loans) = match self {
            Topic::Candidates => (batch.max_slice_len, batch.max_loaned),
            _ => (1, qos.publisher_max_loaned),
        };
        let chunks =
            qos.max_subscribers * (qos.subscriber_buffer + qos.subscriber_max_borrowed) + qos.history + loans;
        let layout = self.layout();
        let chunk_bytes = layout.chunk_bytes(slice_len);
        PublisherMemory {
            chunk_bytes,
            chunks,
            bytes: chunk_bytes * chunks + layout.max_align() - 1,
        }
    }
}

/// The data segment of one publisher, as iceoryx2 0.10 sizes it (plus a few hundred bytes of allocator
/// bookkeeping that the `/dev/shm` file holds on top).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PublisherMemory {
    /// One sample: iceoryx2 header, user header and payload, aligned.
    pub chunk_bytes: usize,
    /// Samples preallocated.
    pub chunks: usize,
    /// Bytes of the segment.
    pub bytes: usize,
}

/// Every topic with its publisher's memory, in pipeline order.
pub fn memory_table(batch: BatchConfig) -> [(Topic, PublisherMemory); 5] {
    Topic::ALL.map(|t| (t, t.publisher_memory(batch)))
}

/// The QoS and memory of every topic as a Markdown table (for the docs and `--help` texts).
pub fn qos_table_markdown(batch: BatchConfig) -> String {
    let mut out = String::from(
        "| service | pubs | subs | nodes | buffer | history | borrowed | loans | chunk B | chunks | segment B |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (topic, mem) in memory_table(batch) {
        let q = topic.qos();
        let loans = match topic {
            Topic::Candidates => batch.max_loaned,
            _ => q.publisher_max_loaned,
        };
        out.push_str(&format!(
            "| `<ns>/{}` | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            topic.path(),
            q.max_publishers,
            q.max_subscribers,
            q.max_nodes,
            q.subscriber_buffer,
            q.history,
            q.subscriber_max_borrowed,
            loans,
            mem.chunk_bytes,
            mem.chunks,
            mem.bytes
        ));
    }
    out
}

const fn of<T>() -> (usize, usize) {
    (size_of::<T>(), align_of::<T>())
}

const fn align_up(value: usize, alignment: usize) -> usize {
    value.div_ceil(alignment) * alignment
}

/// Mirror of iceoryx2's `MessageTypeDetails::chunk_layout` (service/static_config/message_type_details.rs).
struct PayloadLayout {
    header: (usize, usize),
    user_header: (usize, usize),
    payload: (usize, usize),
}

impl PayloadLayout {
    fn max_align(&self) -> usize {
        self.header.1.max(self.user_header.1).max(self.payload.1)
    }

    fn chunk_bytes(&self, elements: usize) -> usize {
        let headers = align_up(
            align_up(self.header.0, self.user_header.1) + self.user_header.0,
            self.payload.1,
        );
        align_up(
            headers + align_up(self.payload.0, self.payload.1) * elements,
            self.max_align(),
        )
    }
}
