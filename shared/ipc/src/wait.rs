//! The only syscalls the cyclic exchange makes besides iceoryx2's own: reading the monotonic clock,
//! sleeping to an absolute deadline, and waiting on a listener's descriptor with a sub-ms bound
//! (iceoryx2's own timed waits round up to whole milliseconds or jiffies, docs/iceoryx2.md).

/// CLOCK_MONOTONIC in ns (vDSO: no kernel entry).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid out-pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

/// Sleep until CLOCK_MONOTONIC reaches `deadline_ns` (absolute, so the schedule never drifts).
/// Returns early (false) on a signal, so a stop request is seen at once.
pub fn sleep_until(deadline_ns: u64) -> bool {
    let ts = timespec(deadline_ns);
    // SAFETY: valid pointers; TIMER_ABSTIME with a monotonic clock.
    let rc = unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
    rc == 0
}

/// Sleep until `spin_ns` before `deadline_ns`, then read the clock until the deadline.
///
/// Why: on this project's VMs a timer interrupt reaches the guest 10–35 µs after its expiry, and a
/// few times per minute several ms late (docs/performance.md). A thread that is already running
/// when the deadline comes needs no interrupt: reading the vDSO clock is not a system call, so the
/// cyclic path keeps its one `clock_nanosleep`. The cost is `spin_ns` of CPU per cycle on the RT
/// CPU. `spin_ns == 0` is a plain [`sleep_until`]. Returns false if the sleep was interrupted by a
/// signal (the spin is then skipped, so a stop request is still seen at once).
pub fn sleep_until_then_spin(deadline_ns: u64, spin_ns: u64) -> bool {
    if spin_ns == 0 {
        return sleep_until(deadline_ns);
    }
    if !sleep_until(deadline_ns.saturating_sub(spin_ns)) {
        return false;
    }
    while monotonic_ns() < deadline_ns {
        std::hint::spin_loop();
    }
    true
}

/// Outcome of waiting on a descriptor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FdWait {
    Ready,
    TimedOut,
    Interrupted,
}

/// Wait until `fd` is readable or `timeout_ns` has passed (ppoll has ns resolution).
pub fn wait_readable(fd: i32, timeout_ns: u64) -> FdWait {
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = timespec(timeout_ns);
    // SAFETY: one valid pollfd, valid timeout, no signal mask change.
    let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    match rc {
        0 => FdWait::TimedOut,
        n if n > 0 => FdWait::Ready,
        _ => FdWait::Interrupted,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whatever the spin, the call never returns before the deadline (the property the cycle's
    /// timing rests on), and a deadline already passed returns at once.
    #[test]
    fn sleeping_then_spinning_never_returns_before_the_deadline() {
        for spin_ns in [0, 50_000, 2_000_000] {
            let deadline = monotonic_ns() + 1_000_000;
            assert!(sleep_until_then_spin(deadline, spin_ns));
            assert!(
                monotonic_ns() >= deadline,
                "spin {spin_ns} ns returned early"
            );
        }
        let passed = monotonic_ns().saturating_sub(5_000_000);
        assert!(sleep_until_then_spin(passed, 200_000));
    }
}
