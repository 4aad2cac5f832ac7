//! Timer slack of the calling thread: how late the kernel may fire a sleeper's timer to batch wake-ups.
//!
//! The default is 50 µs, which would show up as wake-up latency. Recent kernels ignore the slack of
//! SCHED_FIFO threads and report 0 for them (measured on 6.18); the request of 1 ns still matters
//! when FIFO is refused and the loop runs as SCHED_OTHER.

/// Set the calling thread's timer slack.
pub(super) fn set(slack_ns: u64) -> Result<(), String> {
    let value = libc::c_ulong::try_from(slack_ns).map_err(|e| e.to_string())?;
    // SAFETY: PR_SET_TIMERSLACK takes one unsigned long; the other arguments are ignored.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, value, 0, 0, 0) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().to_string())
    }
}

/// The calling thread's timer slack, `None` if the kernel would not say.
pub(super) fn get_ns() -> Option<u64> {
    // SAFETY: PR_GET_TIMERSLACK takes no arguments and returns the slack.
    let rc = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
    u64::try_from(rc).ok()
}
