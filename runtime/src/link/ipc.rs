//! The iceoryx2 link of `--mode ipc`, through the `transport` crate: one [`IpcLink`] per process (its
//! iceoryx2 node), ports that loan samples in shared memory and read them in place.

use model::Candidate;
use msg::{CandidateBatchHeader, Payload};
use transport::{
    BatchConfig, BatchInbox, BatchOutbox, Endpoint, Inbox, Namespace, Outbox, Received as IpcReceived,
    ReceivedBatch, WaitMode,
};

use super::{BatchInlet, BatchOutlet, HeldBatch, Inlet, Link, LinkError, Outlet, Received};

/// One participant's view of a namespace's services (its iceoryx2 node).
pub struct IpcLink {
    endpoint: Endpoint,
}

impl IpcLink {
    /// Open the node `<namespace>/<name>`, removing what dead nodes left behind first.
    pub fn open(namespace: &Namespace, name: &str, wait_mode: WaitMode) -> Result<Self, LinkError> {
        let (endpoint, cleanup) = Endpoint::open(namespace, name, wait_mode)?;
        if cleanup.removed > 0 || cleanup.failed > 0 {
            tracing::info!(
                removed = cleanup.removed,
                failed = cleanup.failed,
                "removed the resources of dead iceoryx2 nodes"
            );
        }
        Ok(Self { endpoint })
    }

    /// Open the node `<namespace>/<name>` of the run `run`: its ports open only services the run's runner
    /// created, and never create one.
    pub fn open_for_run(
        namespace: &Namespace,
        name: &str,
        wait_mode: WaitMode,
        run: &transport::RunIdentity,
    ) -> Result<Self, LinkError> {
        let link = Self::open(namespace, name, wait_mode)?;
        Ok(Self {
            endpoint: link.endpoint.for_run(run),
        })
    }

    /// Open the node `<namespace>/<name>` of an observer: its ports open the services that exist (whoever
    /// created them) and never create one, so an observer started before a run cannot take the runner's
    /// services.
    pub fn open_observer(namespace: &Namespace, name: &str, wait_mode: WaitMode) -> Result<Self, LinkError> {
        let link = Self::open(namespace, name, wait_mode)?;
        Ok(Self {
            endpoint: link.endpoint.observer(),
        })
    }

    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }
}

impl<T: Payload> Outlet<T> for Outbox<T> {
    fn publish<R>(&self, fill: impl FnOnce(&mut T) -> R) -> Result<R, LinkError> {
        let mut loan = self.loan()?;
        let result = fill(&mut loan);
        loan.send()?;
        Ok(result)
    }
}

impl<T: Payload> Inlet<T> for Inbox<T> {
    type Held = IpcReceived<T>;

    fn try_receive(&self) -> Result<Option<Received<IpcReceived<T>>>, LinkError> {
        Ok(Inbox::try_receive(self)?.map(|message| Received {
            hop_ns: message.hop_ns(),
            message,
        }))
    }
}

impl BatchOutlet for BatchOutbox {
    fn publish<R>(
        &self,
        len: usize,
        fill: impl FnOnce(&mut CandidateBatchHeader, &mut [Candidate]) -> R,
    ) -> Result<R, LinkError> {
        let loan = self.loan_uninit(len)?;
        // SAFETY: the publisher's segment is zero-filled when its pages are first touched and afterwards only
        // ever holds candidates written through this function, and every bit pattern of Candidate's plain
        // u32/f64 fields is valid, so every slot is initialised; `fill` then overwrites each candidate's
        // in-horizon data. This spares the 4 KB memset per candidate that a zeroed loan costs.
        let mut loan = unsafe { loan.assume_init() };
        let mut header = CandidateBatchHeader::default();
        let result = fill(&mut header, &mut loan);
        *loan.header_mut() = header;
        loan.send()?;
        Ok(result)
    }
}

impl HeldBatch for ReceivedBatch {
    fn header(&self) -> &CandidateBatchHeader {
        ReceivedBatch::header(self)
    }
}

impl BatchInlet for BatchInbox {
    type Held = ReceivedBatch;

    fn try_receive(&self) -> Result<Option<Received<ReceivedBatch>>, LinkError> {
        Ok(BatchInbox::try_receive(self)?.map(|message| Received {
            hop_ns: message.hop_ns(),
            message,
        }))
    }
}

impl Link for IpcLink {
    type Outlet<T: Payload> = Outbox<T>;
    type Inlet<T: Payload> = Inbox<T>;
    type BatchOutlet = BatchOutbox;
    type BatchInlet = BatchInbox;

    fn outlet<T: Payload>(&self) -> Result<Outbox<T>, LinkError> {
        Ok(self.endpoint.outbox::<T>()?)
    }

    fn inlet<T: Payload>(&self) -> Result<Inbox<T>, LinkError> {
        Ok(self.endpoint.inbox::<T>()?)
    }

    fn deep_inlet<T: Payload>(&self) -> Result<Inbox<T>, LinkError> {
        Ok(self.endpoint.deep_inbox::<T>()?)
    }

    fn batch_outlet(&self, max_len: usize) -> Result<BatchOutbox, LinkError> {
        let outbox = self.endpoint.batch_outbox(BatchConfig::new(max_len))?;
        // the batches' pages faulted in at start-up rather than over the first ticks (the issue 12 budgets)
        let bytes = outbox.prefault()?;
        tracing::debug!(bytes, "the candidate segment is resident");
        Ok(outbox)
    }

    fn batch_inlet(&self) -> Result<BatchInbox, LinkError> {
        Ok(self.endpoint.batch_inbox()?)
    }
}
