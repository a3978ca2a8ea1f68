//! The in-memory link of `--mode inproc`: the same message types as shared memory, passed by handle.
//!
//! Each topic is a [`Channel`]: a pool of message samples and one queue per reader. A writer takes a free
//! sample (one no reader holds), fills it in place and puts a handle to it in every reader's queue; a reader
//! takes the handle and reads the sample in place. Samples are reused, so after the first ticks nothing is
//! allocated, and a 1 MB batch of candidates is written once and read where it was written, as in shared
//! memory. Queues are bounded like the iceoryx2 services (a full queue drops its oldest message) and the
//! channel is thread-safe, so readers may live on other threads.

use core::ops::Deref;
use std::any::Any;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

use model::Candidate;
use msg::{CandidateBatchHeader, LAYOUT_VERSION, Payload, Topic};
use transport::monotonic_ns;

use super::{BatchInlet, BatchOutlet, HeldBatch, Inlet, Link, LinkError, Outlet, Received};

/// A sample of a channel: a message and the fill its writer stamps.
trait Stamped: Send + Sync + 'static {
    fn stamp(&mut self, publish_time_ns: u64);
    fn publish_time_ns(&self) -> u64;
}

/// A fixed-size message in a box.
struct Boxed<T>(Box<T>);

impl<T: Payload> Stamped for Boxed<T> {
    fn stamp(&mut self, publish_time_ns: u64) {
        let header = self.0.header_mut();
        header.publish_time_ns = publish_time_ns;
        header.layout_version = LAYOUT_VERSION;
    }
    fn publish_time_ns(&self) -> u64 {
        self.0.header().publish_time_ns
    }
}

/// A candidate batch: its header and a slice of which `len` are in use.
pub struct Batch {
    header: CandidateBatchHeader,
    candidates: Box<[Candidate]>,
    len: usize,
}

impl Batch {
    fn new(capacity: usize) -> Self {
        Self {
            header: CandidateBatchHeader::default(),
            candidates: vec![Candidate::zeroed(); capacity].into_boxed_slice(),
            len: 0,
        }
    }
}

impl Stamped for Batch {
    fn stamp(&mut self, publish_time_ns: u64) {
        self.header.header.publish_time_ns = publish_time_ns;
        self.header.header.layout_version = LAYOUT_VERSION;
    }
    fn publish_time_ns(&self) -> u64 {
        self.header.header.publish_time_ns
    }
}

struct ChannelState<S> {
    /// Every sample made so far; one is free when only the pool holds it.
    pool: Vec<Arc<S>>,
    /// One queue per reader, with its bound.
    queues: Vec<(VecDeque<Arc<S>>, usize)>,
}

/// One topic: the samples and the readers' queues.
struct Channel<S> {
    state: Mutex<ChannelState<S>>,
}

impl<S: Stamped> Channel<S> {
    fn new() -> Self {
        Self {
            state: Mutex::new(ChannelState {
                pool: Vec::new(),
                queues: Vec::new(),
            }),
        }
    }

    fn lock(&self) -> MutexGuard<'_, ChannelState<S>> {
        // A reader or writer that panicked while holding the lock left a consistent state (every update is
        // a single push or pop), so the poison flag carries no information here.
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    fn subscribe(&self, queue: usize) -> usize {
        let mut state = self.lock();
        state.queues.push((VecDeque::with_capacity(queue), queue));
        state.queues.len() - 1
    }

    /// Make samples until the pool has `readers + spare` of them (`readers`: the queues subscribed so far),
    /// so that publishing finds a free one instead of allocating.
    fn reserve(&self, spare: usize, make: impl Fn() -> S) {
        let mut state = self.lock();
        let want = state.queues.len() + spare;
        while state.pool.len() < want {
            state.pool.push(Arc::new(make()));
        }
    }

    /// Fill a free sample (or a new one, `make`) and queue it for every reader.
    fn publish<R>(&self, make: impl Fn() -> S, fill: impl FnOnce(&mut S) -> R) -> R {
        let mut state = self.lock();
        let free = state.pool.iter().position(|s| Arc::strong_count(s) == 1);
        let index = match free {
            Some(i) => i,
            None => {
                state.pool.push(Arc::new(make()));
                state.pool.len() - 1
            }
        };
        let sample = Arc::get_mut(&mut state.pool[index]);
        // The pool holds the only handle to a free sample, so get_mut succeeds; the fallback keeps a broken
        // invariant from panicking on the tick path.
        let result = match sample {
            Some(sample) => {
                let result = fill(sample);
                sample.stamp(monotonic_ns());
                result
            }
            None => {
                let mut fresh = make();
                let result = fill(&mut fresh);
                fresh.stamp(monotonic_ns());
                state.pool[index] = Arc::new(fresh);
                result
            }
        };
        let handle = Arc::clone(&state.pool[index]);
        for (queue, bound) in &mut state.queues {
            if queue.len() >= *bound {
                queue.pop_front();
            }
            queue.push_back(Arc::clone(&handle));
        }
        result
    }

    fn take(&self, reader: usize) -> Option<Received<Arc<S>>> {
        let sample = self.lock().queues.get_mut(reader)?.0.pop_front()?;
        let hop_ns = monotonic_ns().saturating_sub(sample.publish_time_ns());
        Some(Received {
            message: sample,
            hop_ns,
        })
    }
}

/// The channels of one in-process pipeline, one per topic, made when first asked for.
#[derive(Default)]
pub struct MemLink {
    channels: [OnceLock<Arc<dyn Any + Send + Sync>>; 6],
}

impl MemLink {
    pub fn new() -> Self {
        Self::default()
    }

    /// Make, before the first tick, every sample a lockstep tick of the pipeline needs, once every node has
    /// opened its ports: per topic, one held by each reader plus the one being written (two spare: the
    /// telemetry topic has a writer per stage), and `batches_per_tick` candidate batches of `batch_len`
    /// (the checker holds a tick's batches until it finishes the tick, before the next tick's are made).
    /// The samples are zeroed as they are made, so their pages are touched here too, not on the tick path.
    pub fn reserve_samples(&self, batches_per_tick: usize, batch_len: usize) {
        fn small<T: Payload>(link: &MemLink, spare: usize) {
            link.channel::<Boxed<T>>(T::TOPIC)
                .reserve(spare, || Boxed(Box::new(T::zeroed())));
        }
        small::<msg::PlantStateMsg>(self, 2);
        small::<msg::SceneMsg>(self, 2);
        small::<msg::WarmStartMsg>(self, 2);
        small::<msg::PlanMsg>(self, 2);
        small::<msg::TelemetryMsg>(self, msg::StageId::ALL.len() + 1);
        self.channel::<Batch>(Topic::Candidates)
            .reserve(batches_per_tick, || Batch::new(batch_len));
    }

    fn channel<S: Stamped>(&self, topic: Topic) -> Arc<Channel<S>> {
        let erased = self.channels[topic.index()].get_or_init(|| Arc::new(Channel::<S>::new()));
        match Arc::clone(erased).downcast::<Channel<S>>() {
            Ok(channel) => channel,
            // Each topic has one sample type (the payload's, or Batch for candidates), fixed by the types of
            // the methods below; a mismatch is a programming error in this module.
            Err(_) => unreachable!("topic {topic} holds another sample type"),
        }
    }
}

/// The writer of one topic.
pub struct MemOutlet<T: Payload> {
    channel: Arc<Channel<Boxed<T>>>,
}

impl<T: Payload> Outlet<T> for MemOutlet<T> {
    fn publish<R>(&self, fill: impl FnOnce(&mut T) -> R) -> Result<R, LinkError> {
        Ok(self.channel.publish(
            || Boxed(Box::new(T::zeroed())),
            |sample| {
                // Loans are zeroed, as from shared memory, so no field of an earlier message leaks through.
                *sample.0 = T::zeroed();
                fill(&mut sample.0)
            },
        ))
    }
}

/// A message of the in-memory link, held in place.
pub struct MemHeld<T: Payload>(Arc<Boxed<T>>);

impl<T: Payload> Deref for MemHeld<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &(self.0).0
    }
}

/// The reader of one topic.
pub struct MemInlet<T: Payload> {
    channel: Arc<Channel<Boxed<T>>>,
    reader: usize,
}

impl<T: Payload> Inlet<T> for MemInlet<T> {
    type Held = MemHeld<T>;

    fn try_receive(&self) -> Result<Option<Received<MemHeld<T>>>, LinkError> {
        Ok(self.channel.take(self.reader).map(|r| Received {
            message: MemHeld(r.message),
            hop_ns: r.hop_ns,
        }))
    }
}

/// The candidate writer.
pub struct MemBatchOutlet {
    channel: Arc<Channel<Batch>>,
    max_len: usize,
}

impl BatchOutlet for MemBatchOutlet {
    fn publish<R>(
        &self,
        len: usize,
        fill: impl FnOnce(&mut CandidateBatchHeader, &mut [Candidate]) -> R,
    ) -> Result<R, LinkError> {
        if len > self.max_len {
            return Err(LinkError::BatchTooLong {
                topic: Topic::Candidates,
                len,
                capacity: self.max_len,
            });
        }
        let max_len = self.max_len;
        Ok(self.channel.publish(
            || Batch::new(max_len),
            |batch| {
                batch.len = len;
                batch.header = CandidateBatchHeader::default();
                fill(&mut batch.header, &mut batch.candidates[..len])
            },
        ))
    }
}

/// A batch of the in-memory link, held in place.
pub struct MemBatch(Arc<Batch>);

impl Deref for MemBatch {
    type Target = [Candidate];
    fn deref(&self) -> &[Candidate] {
        &self.0.candidates[..self.0.len]
    }
}

impl HeldBatch for MemBatch {
    fn header(&self) -> &CandidateBatchHeader {
        &self.0.header
    }
}

/// The candidate reader.
pub struct MemBatchInlet {
    channel: Arc<Channel<Batch>>,
    reader: usize,
}

impl BatchInlet for MemBatchInlet {
    type Held = MemBatch;

    fn try_receive(&self) -> Result<Option<Received<MemBatch>>, LinkError> {
        Ok(self.channel.take(self.reader).map(|r| Received {
            message: MemBatch(r.message),
            hop_ns: r.hop_ns,
        }))
    }
}

impl Link for MemLink {
    type Outlet<T: Payload> = MemOutlet<T>;
    type Inlet<T: Payload> = MemInlet<T>;
    type BatchOutlet = MemBatchOutlet;
    type BatchInlet = MemBatchInlet;

    fn outlet<T: Payload>(&self) -> Result<MemOutlet<T>, LinkError> {
        Ok(MemOutlet {
            channel: self.channel(T::TOPIC),
        })
    }

    fn inlet<T: Payload>(&self) -> Result<MemInlet<T>, LinkError> {
        let channel = self.channel::<Boxed<T>>(T::TOPIC);
        let reader = channel.subscribe(T::TOPIC.qos().subscriber_buffer);
        Ok(MemInlet { channel, reader })
    }

    fn deep_inlet<T: Payload>(&self) -> Result<MemInlet<T>, LinkError> {
        let channel = self.channel::<Boxed<T>>(T::TOPIC);
        let reader = channel.subscribe(T::TOPIC.qos().subscriber_max_buffer);
        Ok(MemInlet { channel, reader })
    }

    fn batch_outlet(&self, max_len: usize) -> Result<MemBatchOutlet, LinkError> {
        Ok(MemBatchOutlet {
            channel: self.channel(Topic::Candidates),
            max_len,
        })
    }

    fn batch_inlet(&self) -> Result<MemBatchInlet, LinkError> {
        let channel = self.channel::<Batch>(Topic::Candidates);
        let reader = channel.subscribe(Topic::Candidates.qos().subscriber_buffer);
        Ok(MemBatchInlet { channel, reader })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msg::{PlanMsg, SceneMsg};

    #[test]
    fn every_reader_sees_every_message_in_order_and_samples_are_reused() {
        let link = MemLink::new();
        let out = link.outlet::<PlanMsg>().unwrap();
        let a = link.inlet::<PlanMsg>().unwrap();
        let b = link.inlet::<PlanMsg>().unwrap();
        for tick in 0..3 {
            out.publish(|m| m.header.tick = tick).unwrap();
        }
        for tick in 0..3 {
            assert_eq!(a.try_receive().unwrap().unwrap().message.header.tick, tick);
        }
        let held = b.try_receive().unwrap().unwrap();
        assert_eq!(held.message.header.layout_version, LAYOUT_VERSION);
        assert!(held.message.header.publish_time_ns > 0);
        drop(held);
        // b still holds ticks 1 and 2; everything else is free again
        for _ in 0..10 {
            out.publish(|m| m.header.tick = 9).unwrap();
            a.try_receive().unwrap();
        }
        let pool = out.channel.lock().pool.len();
        assert!(pool <= 6, "{pool} samples for two readers");
    }

    #[test]
    fn a_full_queue_drops_its_oldest_message_and_loans_are_zeroed() {
        let link = MemLink::new();
        let out = link.outlet::<SceneMsg>().unwrap();
        let reader = link.inlet::<SceneMsg>().unwrap();
        let queue = Topic::Scene.qos().subscriber_buffer as u64;
        for tick in 0..queue + 2 {
            out.publish(|m| {
                assert_eq!(m.scene.mu, 0.0, "a loan carries no earlier message");
                m.scene.mu = 0.5;
                m.header.tick = tick;
            })
            .unwrap();
        }
        assert_eq!(reader.try_receive().unwrap().unwrap().message.header.tick, 2);
    }

    #[test]
    fn batches_are_read_where_they_were_written() {
        let link = MemLink::new();
        let out = link.batch_outlet(8).unwrap();
        let reader = link.batch_inlet().unwrap();
        assert!(out.publish(9, |_, _| ()).is_err());
        out.publish(3, |header, candidates| {
            header.total_candidates = 3;
            for (i, c) in candidates.iter_mut().enumerate() {
                c.index = i as u32;
            }
        })
        .unwrap();
        let batch = reader.try_receive().unwrap().unwrap().message;
        assert_eq!(batch.len(), 3);
        assert_eq!(batch.header().total_candidates, 3);
        assert_eq!(batch[2].index, 2);
    }
}
