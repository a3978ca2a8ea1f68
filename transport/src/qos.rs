//! The shared memory every topic's QoS ([`msg::Topic::qos`]) costs, as iceoryx2 0.10 allocates it.
//!
//! iceoryx2 reserves, per publisher, one data segment of
//! `max_subscribers * (subscriber_max_buffer + subscriber_max_borrowed) + history + max_loaned` chunks, each
//! holding iceoryx2's header, the user header and the payload (times the slice length for candidates).
//! The segment is a tmpfs file in `/dev/shm`: its pages become resident as they are first written, not when
//! the publisher is created, so a full `/dev/shm` shows up later, as SIGBUS in the writer; the runner checks
//! the reserved total against the free space before it starts. Subscribers, listeners and notifiers cost a
//! few hundred bytes each.
//!
//! Every service has safe overflow: when a subscriber's buffer is full the publisher replaces the oldest
//! sample in it, so a slow, stalled or dead subscriber never blocks the pipeline; it only misses samples.

use core::mem::{align_of, size_of};

use iceoryx2::service::header::publish_subscribe::Header as IoxHeader;
use model::Candidate;
use msg::{CandidateBatchHeader, PlanMsg, PlantStateMsg, SceneMsg, TelemetryMsg, Topic, WarmStartMsg};

use crate::batch::BatchConfig;

/// Largest event id on the event services (only id 0, "new sample", is sent).
pub const EVENT_ID_MAX: usize = 1;

/// Size and alignment of the payload element and of the user header of the topic.
const fn layout(topic: Topic) -> PayloadLayout {
    const NO_HEADER: (usize, usize) = (0, 1);
    let (payload, user_header) = match topic {
        Topic::PlantState => (of::<PlantStateMsg>(), NO_HEADER),
        Topic::Scene => (of::<SceneMsg>(), NO_HEADER),
        Topic::Candidates => (of::<Candidate>(), of::<CandidateBatchHeader>()),
        Topic::WarmStart => (of::<WarmStartMsg>(), NO_HEADER),
        Topic::Plan => (of::<PlanMsg>(), NO_HEADER),
        Topic::Telemetry => (of::<TelemetryMsg>(), NO_HEADER),
    };
    PayloadLayout {
        header: of::<IoxHeader>(),
        user_header,
        payload,
    }
}

/// Shared memory one publisher of `topic` preallocates. `batch` matters only for [`Topic::Candidates`]
/// (its slice length and loans); the other topics carry one message per sample.
pub fn publisher_memory(topic: Topic, batch: BatchConfig) -> PublisherMemory {
    let qos = topic.qos();
    let (slice_len, loans) = match topic {
        Topic::Candidates => (batch.max_slice_len, batch.max_loaned),
        _ => (1, qos.publisher_max_loaned),
    };
    let chunks =
        qos.max_subscribers * (qos.subscriber_max_buffer + qos.subscriber_max_borrowed) + qos.history + loans;
    let layout = layout(topic);
    let chunk_bytes = layout.chunk_bytes(slice_len);
    PublisherMemory {
        chunk_bytes,
        chunks,
        bytes: chunk_bytes * chunks + layout.max_align() - 1,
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

/// Every topic with one publisher's memory, in pipeline order (telemetry has one publisher per stage).
pub fn memory_table(batch: BatchConfig) -> [(Topic, PublisherMemory); 6] {
    Topic::ALL.map(|t| (t, publisher_memory(t, batch)))
}

/// The shared memory all publishers of a pipeline preallocate, bytes.
pub fn pipeline_memory(batch: BatchConfig) -> usize {
    memory_table(batch)
        .iter()
        .map(|(topic, mem)| mem.bytes * topic.qos().max_publishers)
        .sum()
}

/// The QoS and memory of every topic as a Markdown table (for the docs and `--help` texts).
pub fn qos_table_markdown(batch: BatchConfig) -> String {
    let mut out = String::from(
        "| service | pubs | subs | nodes | buffer (max) | history | borrowed | loans | chunk B | chunks | segment B |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (topic, mem) in memory_table(batch) {
        let q = topic.qos();
        let loans = match topic {
            Topic::Candidates => batch.max_loaned,
            _ => q.publisher_max_loaned,
        };
        out.push_str(&format!(
            "| `<ns>/{}` | {} | {} | {} | {} ({}) | {} | {} | {} | {} | {} | {} |\n",
            topic.path(),
            q.max_publishers,
            q.max_subscribers,
            q.max_nodes,
            q.subscriber_buffer,
            q.subscriber_max_buffer,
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
