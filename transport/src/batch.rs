//! The `sampler/candidates` ports: slices of [`Candidate`]s with a [`CandidateBatchHeader`], written in
//! place by the sampler and read in place by the checker.
//!
//! A tick's candidates travel in `batch_count` batches (e.g. 1009 candidates as 4 batches of at most 253);
//! the header says which tick, which batch and where the slice starts in the tick's set. The checker's
//! queue holds [`MAX_BATCHES_PER_TICK`] batches: when it falls behind by more, the oldest batches are
//! dropped (safe overflow), so a reader must check that it saw all batches of a tick.

use core::mem::MaybeUninit;
use core::ops::{Deref, DerefMut};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::port_factory::PortFactory as _;

use crate::clock::monotonic_ns;
use crate::error::IpcError;
use crate::port::{check_layout_version, notify};
use crate::service::{Channel, Ipc};
use crate::wait::{Waitable, sealed};
use model::Candidate;
use msg::Topic;
use msg::{CandidateBatchHeader, LAYOUT_VERSION};
use msg::{MAX_BATCHES_PER_TICK, MAX_CANDIDATES_PER_BATCH};

pub(crate) type CandidateSlice = [Candidate];

/// What a candidate publisher preallocates for: the longest slice it sends and how many batches it may
/// have loaned at once. See [`crate::publisher_memory`] for the bytes this costs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BatchConfig {
    /// Longest slice, candidates (1 to [`MAX_CANDIDATES_PER_BATCH`]).
    pub max_slice_len: usize,
    /// Batches loaned at the same time (1 to [`MAX_BATCHES_PER_TICK`]); default 4, so a sampler can fill
    /// a whole tick's batches in parallel before sending them.
    pub max_loaned: usize,
}

impl BatchConfig {
    /// Slices of up to `max_slice_len` candidates, with the default loans.
    pub const fn new(max_slice_len: usize) -> Self {
        Self {
            max_slice_len,
            max_loaned: Topic::Candidates.qos().publisher_max_loaned,
        }
    }

    /// The slice length that sends `candidates` per tick in `batches` batches (e.g. 1009 in 4: 253).
    pub const fn split(candidates: usize, batches: usize) -> Self {
        let batches = if batches == 0 { 1 } else { batches };
        Self::new(candidates.div_ceil(batches))
    }

    pub(crate) fn check(&self, service: &str) -> Result<(), IpcError> {
        let bad = |detail: String| {
            Err(IpcError::Batch {
                service: service.to_owned(),
                detail,
            })
        };
        if !(1..=MAX_CANDIDATES_PER_BATCH).contains(&self.max_slice_len) {
            return bad(format!(
                "max_slice_len {} is outside 1..={MAX_CANDIDATES_PER_BATCH}",
                self.max_slice_len
            ));
        }
        if !(1..=MAX_BATCHES_PER_TICK).contains(&self.max_loaned) {
            return bad(format!(
                "max_loaned {} is outside 1..={MAX_BATCHES_PER_TICK}",
                self.max_loaned
            ));
        }
        Ok(())
    }
}

impl Default for BatchConfig {
    /// Batches of at most 256 candidates (the pipeline sizes its own from the scenario with
    /// [`BatchConfig::split`]: 4 batches of at most 266 for the default 1064).
    fn default() -> Self {
        Self::new(256)
    }
}

/// Publisher of candidate batches plus the notifier that wakes the checker.
pub struct BatchOutbox {
    publisher: Publisher<Ipc, CandidateSlice, CandidateBatchHeader>,
    notifier: Notifier<Ipc>,
    channel: Channel<CandidateSlice, CandidateBatchHeader>,
    config: BatchConfig,
}

impl BatchOutbox {
    pub(crate) fn new(
        publisher: Publisher<Ipc, CandidateSlice, CandidateBatchHeader>,
        notifier: Notifier<Ipc>,
        channel: Channel<CandidateSlice, CandidateBatchHeader>,
        config: BatchConfig,
    ) -> Self {
        Self {
            publisher,
            notifier,
            channel,
            config,
        }
    }

    pub fn config(&self) -> BatchConfig {
        self.config
    }

    /// A slice of `len` zeroed candidates in shared memory to fill in place, with a header carrying this
    /// build's layout version. Zeroing costs about 4 KB of memset per candidate; [`Self::loan_uninit`]
    /// skips it for writers that initialise every element.
    pub fn loan(&self, len: usize) -> Result<BatchLoan<'_>, IpcError> {
        let mut loan = self.loan_uninit(len)?;
        let slots = loan.candidates_mut();
        // SAFETY: all-zero bytes are a valid Candidate (plain u32/f64 fields); `slots` is `len` elements.
        unsafe {
            slots.as_mut_ptr().write_bytes(0, slots.len());
            Ok(loan.assume_init())
        }
    }

    /// Make every page of this publisher's data segment resident and writable now, bytes: the kernel's
    /// `MADV_POPULATE_WRITE` over the mapping of the segment (found in `/proc/self/maps` from a loaned
    /// slice's address; the contents do not change). A fresh segment's pages are faulted in as they are
    /// first written, about a megabyte per batch, so without this the first ticks (until every chunk of the
    /// pool has been used once: 44 in the default QoS) take about a thousand page faults more than the
    /// others. Call once after start-up, before the first tick; the segment then occupies its reserved size
    /// in `/dev/shm` (checked against the free space before a run starts, docs/PIPELINE.md).
    pub fn prefault(&self) -> Result<usize, IpcError> {
        let segment = self.segment_mapping()?;
        // SAFETY: `segment` is a mapping of this process (from /proc/self/maps, holding the publisher's
        // data segment, which lives as long as `self`); MADV_POPULATE_WRITE only faults its pages in.
        let rc = unsafe {
            libc::madvise(
                segment.start as *mut libc::c_void,
                segment.len(),
                libc::MADV_POPULATE_WRITE,
            )
        };
        if rc != 0 {
            return Err(self.segment_error(format!("madvise: {}", std::io::Error::last_os_error())));
        }
        Ok(segment.len())
    }

    /// The address range of this process's mapping of the publisher's data segment: the line of
    /// `/proc/self/maps` holding a loaned (and returned) slice.
    pub fn segment_mapping(&self) -> Result<std::ops::Range<usize>, IpcError> {
        let mut probe = self.loan_uninit(1)?;
        let address = probe.candidates_mut().as_mut_ptr() as usize;
        drop(probe);
        let maps = std::fs::read_to_string("/proc/self/maps")
            .map_err(|e| self.segment_error(format!("/proc/self/maps: {e}")))?;
        maps.lines()
            .filter_map(|line| {
                let (lo, hi) = line.split_whitespace().next()?.split_once('-')?;
                Some(usize::from_str_radix(lo, 16).ok()?..usize::from_str_radix(hi, 16).ok()?)
            })
            .find(|range| range.contains(&address))
            .ok_or_else(|| self.segment_error(format!("no mapping holds the loaned slice at {address:#x}")))
    }

    fn segment_error(&self, detail: String) -> IpcError {
        IpcError::Batch {
            service: self.channel.name.clone(),
            detail: format!("the data segment: {detail}"),
        }
    }

    /// A slice of `len` uninitialised candidates; initialise them with
    /// [`BatchLoanUninit::write_from_fn`] or write each and call [`BatchLoanUninit::assume_init`].
    pub fn loan_uninit(&self, len: usize) -> Result<BatchLoanUninit<'_>, IpcError> {
        if len > self.config.max_slice_len {
            return Err(IpcError::Batch {
                service: self.channel.name.clone(),
                detail: format!(
                    "a batch of {len} candidates exceeds the publisher's max slice length {}",
                    self.config.max_slice_len
                ),
            });
        }
        let mut sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| IpcError::Loan {
                service: self.channel.name.clone(),
                detail: format!("{e:?}"),
            })?;
        sample.user_header_mut().header.layout_version = LAYOUT_VERSION;
        Ok(BatchLoanUninit { sample, outbox: self })
    }

    /// The full service name, e.g. `saarti/sampler/candidates`.
    pub fn service(&self) -> &str {
        &self.channel.name
    }

    /// Connects subscribers that appeared since the last send and hands them the history (the last tick's
    /// batches), as [`crate::Outbox::update_connections`] does for the fixed-size messages.
    pub fn update_connections(&self) -> Result<(), IpcError> {
        use iceoryx2::port::update_connections::UpdateConnections as _;
        self.publisher.update_connections().map_err(|e| IpcError::Send {
            service: self.channel.name.clone(),
            detail: format!("cannot connect to new subscribers: {e:?}"),
        })
    }

    /// Subscribers currently connected.
    pub fn subscriber_count(&self) -> usize {
        self.channel.pubsub.dynamic_config().number_of_subscribers()
    }

    #[doc(hidden)]
    pub fn __publisher_id(&self) -> u128 {
        self.publisher.id().value()
    }

    fn send(
        &self,
        mut sample: SampleMut<Ipc, CandidateSlice, CandidateBatchHeader>,
        version: u32,
    ) -> Result<usize, IpcError> {
        let header = &mut sample.user_header_mut().header;
        header.layout_version = version;
        header.publish_time_ns = monotonic_ns();
        let delivered = sample.send().map_err(|e| IpcError::Send {
            service: self.channel.name.clone(),
            detail: format!("{e:?}"),
        })?;
        notify(&self.notifier, &self.channel.name)?;
        Ok(delivered)
    }
}

/// A loaned batch whose candidates are not initialised yet.
pub struct BatchLoanUninit<'a> {
    sample: SampleMutUninit<Ipc, [MaybeUninit<Candidate>], CandidateBatchHeader>,
    outbox: &'a BatchOutbox,
}

impl<'a> BatchLoanUninit<'a> {
    pub fn header_mut(&mut self) -> &mut CandidateBatchHeader {
        self.sample.user_header_mut()
    }

    /// The slots, in shared memory.
    pub fn candidates_mut(&mut self) -> &mut [MaybeUninit<Candidate>] {
        self.sample.payload_mut()
    }

    /// Writes `init(i)` into slot `i` for every slot.
    pub fn write_from_fn(self, init: impl FnMut(usize) -> Candidate) -> BatchLoan<'a> {
        BatchLoan {
            sample: self.sample.write_from_fn(init),
            outbox: self.outbox,
        }
    }

    /// # Safety
    ///
    /// Every slot of [`Self::candidates_mut`] must have been written.
    pub unsafe fn assume_init(self) -> BatchLoan<'a> {
        BatchLoan {
            // SAFETY: forwarded to the caller.
            sample: unsafe { self.sample.assume_init() },
            outbox: self.outbox,
        }
    }
}

/// A loaned batch of candidates, writable in place (dereferences to the slice).
pub struct BatchLoan<'a> {
    sample: SampleMut<Ipc, CandidateSlice, CandidateBatchHeader>,
    outbox: &'a BatchOutbox,
}

impl BatchLoan<'_> {
    pub fn header(&self) -> &CandidateBatchHeader {
        self.sample.user_header()
    }

    /// Tick, batch index and count, first index and total: the caller fills these (`publish_time_ns` and
    /// `layout_version` are stamped by [`Self::send`]).
    pub fn header_mut(&mut self) -> &mut CandidateBatchHeader {
        self.sample.user_header_mut()
    }

    /// Stamps the header's publish time and layout version, delivers the batch and wakes the checker.
    /// Returns the number of subscribers that received it; never blocks.
    pub fn send(self) -> Result<usize, IpcError> {
        self.outbox.send(self.sample, LAYOUT_VERSION)
    }

    /// Test hook: sends with a wrong layout version.
    #[doc(hidden)]
    pub fn __send_with_layout_version(self, version: u32) -> Result<usize, IpcError> {
        self.outbox.send(self.sample, version)
    }
}

impl Deref for BatchLoan<'_> {
    type Target = [Candidate];
    fn deref(&self) -> &[Candidate] {
        self.sample.payload()
    }
}

impl DerefMut for BatchLoan<'_> {
    fn deref_mut(&mut self) -> &mut [Candidate] {
        self.sample.payload_mut()
    }
}

/// Subscriber of candidate batches plus its listener.
pub struct BatchInbox {
    subscriber: Subscriber<Ipc, CandidateSlice, CandidateBatchHeader>,
    listener: Listener<Ipc>,
    channel: Channel<CandidateSlice, CandidateBatchHeader>,
}

impl BatchInbox {
    pub(crate) fn new(
        subscriber: Subscriber<Ipc, CandidateSlice, CandidateBatchHeader>,
        listener: Listener<Ipc>,
        channel: Channel<CandidateSlice, CandidateBatchHeader>,
    ) -> Self {
        Self {
            subscriber,
            listener,
            channel,
        }
    }

    /// The oldest queued batch, read in place, or `None`; a batch of another layout version is reported
    /// as [`IpcError::LayoutVersion`]. Up to [`MAX_BATCHES_PER_TICK`] batches may be held at once.
    pub fn try_receive(&self) -> Result<Option<ReceivedBatch>, IpcError> {
        let Some(sample) = self.subscriber.receive().map_err(|e| IpcError::Receive {
            service: self.channel.name.clone(),
            detail: format!("{e:?}"),
        })?
        else {
            return Ok(None);
        };
        let received_ns = monotonic_ns();
        check_layout_version(&self.channel.name, &sample.user_header().header)?;
        Ok(Some(ReceivedBatch { sample, received_ns }))
    }

    /// Whether a batch is queued.
    pub fn has_data(&self) -> Result<bool, IpcError> {
        self.subscriber.has_samples().map_err(|e| IpcError::Receive {
            service: self.channel.name.clone(),
            detail: format!("{e:?}"),
        })
    }

    /// The full service name, e.g. `saarti/sampler/candidates`.
    pub fn service(&self) -> &str {
        &self.channel.name
    }

    /// Publishers currently connected.
    pub fn publisher_count(&self) -> usize {
        self.channel.pubsub.dynamic_config().number_of_publishers()
    }
}

impl sealed::Sealed for BatchInbox {}

impl Waitable for BatchInbox {
    fn __listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    fn __has_data(&self) -> Result<bool, IpcError> {
        self.has_data()
    }
}

/// A received batch, borrowed in place from shared memory (dereferences to the candidate slice).
pub struct ReceivedBatch {
    sample: Sample<Ipc, CandidateSlice, CandidateBatchHeader>,
    received_ns: u64,
}

impl ReceivedBatch {
    pub fn header(&self) -> &CandidateBatchHeader {
        self.sample.user_header()
    }

    /// [`monotonic_ns`] when this process took the batch from the queue.
    pub fn received_ns(&self) -> u64 {
        self.received_ns
    }

    /// Hop latency, ns (saturates at 0).
    pub fn hop_ns(&self) -> u64 {
        self.received_ns
            .saturating_sub(self.header().header.publish_time_ns)
    }
}

impl Deref for ReceivedBatch {
    type Target = [Candidate];
    fn deref(&self) -> &[Candidate] {
        self.sample.payload()
    }
}
