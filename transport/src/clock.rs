//! The clock every message is stamped with.

/// `CLOCK_MONOTONIC` in nanoseconds. All processes of a machine share this clock, so a publish time taken
/// in one process and a receive time taken in another give the hop latency. (It is not `std::time::Instant`,
/// whose value cannot be sent to another process.)
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC is always supported on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0, "clock_gettime(CLOCK_MONOTONIC) failed");
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
