//! Typed ports for the fixed-size messages ([`msg::Payload`]): [`Outbox`] (publisher + notifier) and
//! [`Inbox`] (subscriber + listener). Samples are written and read in place in shared memory; nothing is copied by the API.

use core::ops::{Deref, DerefMut};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::service::port_factory::PortFactory as _;

use crate::clock::monotonic_ns;
use crate::error::IpcError;
use crate::service::{Channel, Ipc};
use crate::wait::{Waitable, sealed};
use msg::{LAYOUT_VERSION, MsgHeader, Payload};

/// Publisher of one topic plus the notifier that wakes its subscribers.
///
/// Two iceoryx2 behaviours to plan for at start and end of a run:
/// - the history (the last message) reaches a subscriber that connected after the last send only when the
///   publisher next sends or calls [`Outbox::update_connections`]; a writer that must not depend on it
///   waits for its readers first ([`Outbox::subscriber_count`]);
/// - a subscriber connects to a new publisher on its next receive, `has_data` or wait; what a publisher
///   sends and then drops before that moment is lost to that subscriber.
pub struct Outbox<T: Payload> {
    publisher: Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    channel: Channel<T, ()>,
}

impl<T: Payload> Outbox<T> {
    pub(crate) fn new(
        publisher: Publisher<Ipc, T, ()>,
        notifier: Notifier<Ipc>,
        channel: Channel<T, ()>,
    ) -> Self {
        Self {
            publisher,
            notifier,
            channel,
        }
    }

    /// A zeroed sample in shared memory to fill in place; its header has this build's layout version.
    /// Fails with [`IpcError::Loan`] when [`crate::Qos::publisher_max_loaned`] loans are outstanding.
    pub fn loan(&self) -> Result<Loan<'_, T>, IpcError> {
        let mut sample = self.publisher.loan_uninit().map_err(|e| IpcError::Loan {
            service: self.channel.name.clone(),
            detail: format!("{e:?}"),
        })?;
        // SAFETY: `Payload` guarantees that all-zero bytes are a valid `T`.
        let mut sample = unsafe {
            sample.payload_mut().as_mut_ptr().write_bytes(0, 1);
            sample.assume_init()
        };
        sample.payload_mut().header_mut().layout_version = LAYOUT_VERSION;
        Ok(Loan { sample, outbox: self })
    }

    /// Copies `message` into a sample and sends it (stamping the header like [`Loan::send`]).
    pub fn send_copy(&self, message: &T) -> Result<usize, IpcError> {
        let sample = self.publisher.loan_uninit().map_err(|e| IpcError::Loan {
            service: self.channel.name.clone(),
            detail: format!("{e:?}"),
        })?;
        Loan {
            sample: sample.write_payload(*message),
            outbox: self,
        }
        .send()
    }

    /// The full service name, e.g. `saarti/optimizer/plan`.
    pub fn service(&self) -> &str {
        &self.channel.name
    }

    /// Subscribers currently connected to the service (for start-up barriers and tests).
    pub fn subscriber_count(&self) -> usize {
        self.channel.pubsub.dynamic_config().number_of_subscribers()
    }

    /// Connects subscribers that appeared since the last send and hands them the history (the last
    /// message). iceoryx2 does this only from the publisher's side, on send or here: a reader that connects
    /// after the last send of a stalled writer sees nothing until the writer calls this or sends again.
    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.publisher.update_connections().map_err(|e| IpcError::Send {
            service: self.channel.name.clone(),
            detail: format!("cannot connect to new subscribers: {e:?}"),
        })
    }

    #[doc(hidden)]
    pub fn __publisher_id(&self) -> u128 {
        self.publisher.id().value()
    }
}

/// A loaned, writable sample of an [`Outbox`]; dereferences to the message. Dropping it without
/// [`Loan::send`] returns the memory.
pub struct Loan<'a, T: Payload> {
    sample: SampleMut<Ipc, T, ()>,
    outbox: &'a Outbox<T>,
}

impl<T: Payload> Loan<'_, T> {
    /// Stamps `header.publish_time_ns` ([`monotonic_ns`]) and `header.layout_version`, delivers the sample
    /// and wakes the subscribers. Returns the number of subscribers that received it. Never blocks: a full
    /// subscriber queue loses its oldest sample.
    pub fn send(self) -> Result<usize, IpcError> {
        self.send_with_layout_version(LAYOUT_VERSION)
    }

    /// Test hook: sends with a wrong layout version, to exercise the readers' check.
    #[doc(hidden)]
    pub fn __send_with_layout_version(self, version: u32) -> Result<usize, IpcError> {
        self.send_with_layout_version(version)
    }

    fn send_with_layout_version(mut self, version: u32) -> Result<usize, IpcError> {
        let header = self.sample.payload_mut().header_mut();
        header.layout_version = version;
        header.publish_time_ns = monotonic_ns();
        let service = &self.outbox.channel.name;
        let delivered = self.sample.send().map_err(|e| IpcError::Send {
            service: service.clone(),
            detail: format!("{e:?}"),
        })?;
        notify(&self.outbox.notifier, service)?;
        Ok(delivered)
    }
}

impl<T: Payload> Deref for Loan<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.sample.payload()
    }
}

impl<T: Payload> DerefMut for Loan<'_, T> {
    fn deref_mut(&mut self) -> &mut T {
        self.sample.payload_mut()
    }
}

pub(crate) fn notify(notifier: &Notifier<Ipc>, service: &str) -> Result<(), IpcError> {
    // A gone or full listener is not an error here (iceoryx2 skips it); only a misuse of the event id is.
    notifier.notify().map(drop).map_err(|e| IpcError::Send {
        service: service.to_owned(),
        detail: format!("notification failed: {e:?}"),
    })
}

/// Subscriber of one topic plus the listener its publisher's notifications arrive on.
pub struct Inbox<T: Payload> {
    subscriber: Subscriber<Ipc, T, ()>,
    listener: Listener<Ipc>,
    channel: Channel<T, ()>,
}

impl<T: Payload> Inbox<T> {
    pub(crate) fn new(
        subscriber: Subscriber<Ipc, T, ()>,
        listener: Listener<Ipc>,
        channel: Channel<T, ()>,
    ) -> Self {
        Self {
            subscriber,
            listener,
            channel,
        }
    }

    /// The oldest queued message, read in place, or `None`. A message of another layout version is
    /// returned to the publisher and reported as [`IpcError::LayoutVersion`].
    pub fn try_receive(&self) -> Result<Option<Received<T>>, IpcError> {
        let Some(sample) = self.subscriber.receive().map_err(|e| IpcError::Receive {
            service: self.channel.name.clone(),
            detail: format!("{e:?}"),
        })?
        else {
            return Ok(None);
        };
        let received_ns = monotonic_ns();
        check_layout_version(&self.channel.name, sample.payload().header())?;
        Ok(Some(Received {
            sample,
            received_ns,
            skipped: 0,
        }))
    }

    /// The newest queued message; older queued ones are released unread and counted in
    /// [`Received::skipped`] (for `--clock realtime`, where only the newest plan matters).
    pub fn receive_latest(&self) -> Result<Option<Received<T>>, IpcError> {
        let mut skipped = 0;
        loop {
            let Some(mut received) = self.try_receive()? else {
                return Ok(None);
            };
            if !self.has_data()? {
                received.skipped = skipped;
                return Ok(Some(received));
            }
            skipped += 1;
        }
    }

    /// Whether a message is queued.
    pub fn has_data(&self) -> Result<bool, IpcError> {
        self.subscriber.has_samples().map_err(|e| IpcError::Receive {
            service: self.channel.name.clone(),
            detail: format!("{e:?}"),
        })
    }

    /// The full service name, e.g. `saarti/optimizer/plan`.
    pub fn service(&self) -> &str {
        &self.channel.name
    }

    /// Publishers currently connected to the service.
    pub fn publisher_count(&self) -> usize {
        self.channel.pubsub.dynamic_config().number_of_publishers()
    }
}

impl<T: Payload> sealed::Sealed for Inbox<T> {}

impl<T: Payload> Waitable for Inbox<T> {
    fn __listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    fn __has_data(&self) -> Result<bool, IpcError> {
        self.has_data()
    }
}

pub(crate) fn check_layout_version(service: &str, header: &MsgHeader) -> Result<(), IpcError> {
    if header.layout_version == LAYOUT_VERSION {
        Ok(())
    } else {
        Err(IpcError::LayoutVersion {
            service: service.to_owned(),
            found: header.layout_version,
            expected: LAYOUT_VERSION,
        })
    }
}

/// A received message, borrowed in place from shared memory (dereferences to it); the memory returns to
/// the publisher when this is dropped.
pub struct Received<T: Payload> {
    sample: Sample<Ipc, T, ()>,
    received_ns: u64,
    skipped: usize,
}

impl<T: Payload> Received<T> {
    /// [`monotonic_ns`] when this process took the message from the queue.
    pub fn received_ns(&self) -> u64 {
        self.received_ns
    }

    /// Hop latency, ns: receive time minus the publisher's `publish_time_ns` (same clock in every
    /// process; saturates at 0).
    pub fn hop_ns(&self) -> u64 {
        self.received_ns.saturating_sub(self.header().publish_time_ns)
    }

    /// Older messages [`Inbox::receive_latest`] released unread to get to this one.
    pub fn skipped(&self) -> usize {
        self.skipped
    }
}

impl<T: Payload> Deref for Received<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.sample.payload()
    }
}
