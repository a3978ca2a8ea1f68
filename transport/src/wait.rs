//! Waiting for the next message: event-driven (a WaitSet on the inboxes' listeners, so an idle stage
//! sleeps in `epoll_wait`) or busy-polling the queues (`--spin`, for isolated cores).

use core::time::Duration;
use std::time::Instant;

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{CallbackProgression, SignalHandlingMode, WaitSet, WaitSetBuilder, WaitSetGuard};

use crate::error::IpcError;
use crate::service::Ipc;
use crate::signal::shutdown_requested;

/// Longest single sleep in the event-driven wait: a SIGINT/SIGTERM delivered to another thread of the
/// process (which does not interrupt this thread's `epoll_wait`) is noticed within this time.
pub const SHUTDOWN_POLL: Duration = Duration::from_millis(100);

/// How a stage waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitMode {
    /// Sleep until a publisher's notification arrives (the default; an idle stage uses no CPU).
    #[default]
    Event,
    /// Busy-poll the subscriber queues (`--spin`): lowest latency, one core at 100 %.
    Spin,
}

/// Why [`Attached::wait`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// At least one attached inbox has a message queued.
    Ready,
    /// The timeout passed without a message.
    Timeout,
    /// SIGINT or SIGTERM was received (or [`crate::request_shutdown`] called): end the loop.
    Shutdown,
}

pub(crate) mod sealed {
    pub trait Sealed {}
}

/// An inbox a [`Waiter`] can wait on ([`crate::Inbox`] and [`crate::BatchInbox`]).
pub trait Waitable: sealed::Sealed {
    #[doc(hidden)]
    fn __listener(&self) -> &Listener<Ipc>;
    #[doc(hidden)]
    fn __has_data(&self) -> Result<bool, IpcError>;
}

/// Owns the WaitSet of a stage (none in [`WaitMode::Spin`]). Attach the inboxes once with
/// [`Waiter::attach`] and wait on the result in the loop.
pub struct Waiter {
    mode: WaitMode,
    waitset: Option<WaitSet<Ipc>>,
}

impl Waiter {
    pub fn new(mode: WaitMode) -> Result<Self, IpcError> {
        let waitset = match mode {
            WaitMode::Spin => None,
            // Signals are handled by our own flag (see `signal`), not by the WaitSet's check, which would
            // consume iceoryx2's record of the signal and lock a global mutex on every wait.
            WaitMode::Event => Some(
                WaitSetBuilder::new()
                    .signal_handling_mode(SignalHandlingMode::Disabled)
                    .create::<Ipc>()
                    .map_err(|e| IpcError::Wait {
                        detail: format!("cannot create the wait set: {e:?}"),
                    })?,
            ),
        };
        Ok(Self { mode, waitset })
    }

    pub fn mode(&self) -> WaitMode {
        self.mode
    }

    /// Attaches `inboxes` (at least one); the result waits for any of them.
    pub fn attach<'w, 'a>(&'w self, inboxes: &[&'a dyn Waitable]) -> Result<Attached<'w, 'a>, IpcError> {
        if inboxes.is_empty() {
            return Err(IpcError::Wait {
                detail: "nothing to wait on: attach at least one inbox".into(),
            });
        }
        let mut guards = Vec::with_capacity(inboxes.len());
        if let Some(waitset) = &self.waitset {
            for inbox in inboxes {
                guards.push(
                    waitset
                        .attach_notification(inbox.__listener())
                        .map_err(|e| IpcError::Wait {
                            detail: format!("cannot attach a listener: {e:?}"),
                        })?,
                );
            }
        }
        Ok(Attached {
            waiter: self,
            guards,
            sources: inboxes.to_vec(),
        })
    }
}

/// Inboxes attached to a [`Waiter`].
pub struct Attached<'w, 'a> {
    waiter: &'w Waiter,
    guards: Vec<WaitSetGuard<'w, 'a, Ipc>>,
    sources: Vec<&'a dyn Waitable>,
}

impl Attached<'_, '_> {
    /// Returns [`Wake::Ready`] as soon as any attached inbox has a message queued (at once if one is queued
    /// already), [`Wake::Timeout`] after `timeout` (`Duration::MAX`: never), [`Wake::Shutdown`] after
    /// SIGINT/SIGTERM. Shutdown wins over data.
    pub fn wait(&self, timeout: Duration) -> Result<Wake, IpcError> {
        let start = Instant::now();
        loop {
            if shutdown_requested() {
                return Ok(Wake::Shutdown);
            }
            if self.any_ready()? {
                return Ok(Wake::Ready);
            }
            let remaining = timeout.saturating_sub(start.elapsed());
            if remaining.is_zero() {
                return Ok(Wake::Timeout);
            }
            match &self.waiter.waitset {
                None => core::hint::spin_loop(),
                Some(waitset) => {
                    // Wake on a notification, consume it (a WaitSet keeps reporting an undrained
                    // listener), then re-check the queues: Ready means a message is really there.
                    let on_event = |id: iceoryx2::prelude::WaitSetAttachmentId<Ipc>| {
                        for (guard, source) in self.guards.iter().zip(&self.sources) {
                            if id.has_event_from(guard) {
                                // Draining only fails on a broken listener; the queue check decides.
                                let _ = source.__listener().try_wait(|_| {});
                            }
                        }
                        CallbackProgression::Continue
                    };
                    waitset
                        .wait_and_process_once_with_timeout(on_event, remaining.min(SHUTDOWN_POLL))
                        .map_err(|e| IpcError::Wait {
                            detail: format!("{e:?}"),
                        })?;
                }
            }
        }
    }

    fn any_ready(&self) -> Result<bool, IpcError> {
        for source in &self.sources {
            if source.__has_data()? {
                return Ok(true);
            }
        }
        Ok(false)
    }
}
