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
