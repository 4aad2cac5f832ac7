//! ethercrab's clock: an embassy-time driver on CLOCK_MONOTONIC.
//!
//! ethercrab 0.7 is built here without its `std` feature, so its timeouts are `embassy_time`
//! timers instead of `async_io` ones: an `async_io` timer registers with a reactor thread and
//! writes to its eventfd at every PDU (a syscall on the RT thread, and a second thread woken every
//! cycle). With this driver a timer is a comparison with the clock; the executor in [`crate::pdu`]
//! asks [`next_wake_ns`] how long it may sleep on the socket.

use core::task::Waker;
use std::cell::Cell;

/// CLOCK_MONOTONIC in ns (vDSO: no syscall).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

const NS_PER_TICK: u64 = 1_000_000_000 / embassy_time_driver::TICK_HZ;

thread_local! {
    /// The earliest instant (ns) a timer polled on this thread asked to be woken at since the
    /// last [`take_next_wake_ns`] (per thread: each master polls its own futures).
    static NEXT_WAKE_NS: Cell<u64> = const { Cell::new(u64::MAX) };
}

/// The earliest wake-up a timer polled on this thread asked for (u64::MAX: none), forgotten
/// now: the caller polls its future again by then, and a timer still pending asks anew.
pub fn take_next_wake_ns() -> u64 {
    NEXT_WAKE_NS.with(|c| c.replace(u64::MAX))
}

struct MonotonicDriver;

impl embassy_time_driver::Driver for MonotonicDriver {
    fn now(&self) -> u64 {
        monotonic_ns() / NS_PER_TICK
    }
    fn schedule_wake(&self, at: u64, _waker: &Waker) {
        let at_ns = at.saturating_mul(NS_PER_TICK);
        NEXT_WAKE_NS.with(|c| c.set(c.get().min(at_ns)));
    }
}

embassy_time_driver::time_driver_impl!(static DRIVER: MonotonicDriver = MonotonicDriver);
