//! SIGINT / SIGTERM end the wait loops of the process cleanly.
//!
//! iceoryx2 records signals in a single "last signal" slot that every `termination_requested()` check
//! *consumes* (and any later SIGCONT or SIGUSR1 overwrites), so a loop cannot rely on it. We install our own
//! async-signal-safe handler for SIGINT and SIGTERM that sets a sticky, process-wide flag and then chains to
//! iceoryx2's handler, so iceoryx2's own checks keep working. iceoryx2 installs its handlers lazily on first
//! use, which would replace ours, so we make it install them first. A second SIGINT or SIGTERM while the
//! flag is already set restores the default action and re-raises the signal: pressing Ctrl+C twice kills a
//! process that is stuck outside a wait.

use std::sync::Once;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicUsize, Ordering};

use iceoryx2_bb_posix::signal::{NonFatalFetchableSignal, SignalHandler};

static SHUTDOWN: AtomicBool = AtomicBool::new(false);
/// The signal that requested the shutdown (0: none, or [`request_shutdown`]).
static SIGNAL: AtomicI32 = AtomicI32::new(0);
static PREVIOUS_SIGINT: AtomicUsize = AtomicUsize::new(libc::SIG_DFL);
static PREVIOUS_SIGTERM: AtomicUsize = AtomicUsize::new(libc::SIG_DFL);
static INSTALL: Once = Once::new();

/// True once SIGINT or SIGTERM was received (or [`request_shutdown`] was called) in this process.
#[inline]
pub fn shutdown_requested() -> bool {
    SHUTDOWN.load(Ordering::Relaxed)
}

/// The signal (SIGINT 2, SIGTERM 15) that requested the shutdown, if a signal did.
pub fn shutdown_signal() -> Option<i32> {
    let signal = SIGNAL.load(Ordering::Relaxed);
    (signal != 0).then_some(signal)
}

/// Makes every wait of this process return [`crate::Wake::Shutdown`], as a signal would. Process-wide:
/// meant for a stage process that decides to end (e.g. on `run_over`), not for one of several in-process
/// stages.
pub fn request_shutdown() {
    SHUTDOWN.store(true, Ordering::Relaxed);
}

/// Installs the SIGINT/SIGTERM handler once per process ([`crate::Endpoint::open`] calls it).
pub fn install_termination_handler() {
    INSTALL.call_once(|| {
        // Let iceoryx2 install its capture handlers now (its singleton is created on first use); a signal
        // it already recorded is taken over.
        if let Some(sig) = SignalHandler::last_signal() {
            let number = match sig {
                NonFatalFetchableSignal::Interrupt => libc::SIGINT,
                NonFatalFetchableSignal::Terminate => libc::SIGTERM,
                _ => 0,
            };
            if number != 0 {
                SIGNAL.store(number, Ordering::Relaxed);
                SHUTDOWN.store(true, Ordering::Relaxed);
            }
        }
        for (signal, previous) in [
            (libc::SIGINT, &PREVIOUS_SIGINT),
            (libc::SIGTERM, &PREVIOUS_SIGTERM),
        ] {
            // SAFETY: plain sigaction calls with zero-initialised, then filled structs; the handler only
            // touches atomics and async-signal-safe functions.
            unsafe {
                let mut action: libc::sigaction = core::mem::zeroed();
                action.sa_sigaction = on_termination as *const () as libc::sighandler_t;
                libc::sigemptyset(&mut action.sa_mask);
                action.sa_flags = 0;
                let mut old: libc::sigaction = core::mem::zeroed();
                if libc::sigaction(signal, &action, &mut old) == 0 && old.sa_flags & libc::SA_SIGINFO == 0 {
                    previous.store(old.sa_sigaction, Ordering::SeqCst);
                }
            }
        }
    });
}

extern "C" fn on_termination(signal: libc::c_int) {
    let _ = SIGNAL.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
    if SHUTDOWN.swap(true, Ordering::SeqCst) {
        // Second request: give up on a clean shutdown.
        // SAFETY: signal() and raise() are async-signal-safe.
        unsafe {
            libc::signal(signal, libc::SIG_DFL);
            libc::raise(signal);
        }
        return;
    }
    let previous = match signal {
        libc::SIGINT => PREVIOUS_SIGINT.load(Ordering::SeqCst),
        libc::SIGTERM => PREVIOUS_SIGTERM.load(Ordering::SeqCst),
        _ => libc::SIG_DFL,
    };
    if previous != libc::SIG_DFL && previous != libc::SIG_IGN && previous != libc::SIG_ERR {
        // SAFETY: `previous` is a plain (non-SA_SIGINFO) handler that was installed for this signal.
        let chained: extern "C" fn(libc::c_int) = unsafe { core::mem::transmute(previous) };
        chained(signal);
    }
}
