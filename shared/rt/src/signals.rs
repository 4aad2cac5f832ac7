//! Our own handling of every terminating signal a process can catch, for the daemon and the
//! emulators: a flag their loops read once per cycle or wake-up, so any stop is orderly (joints to
//! SAFE-OP, log finished, the bus left in order) instead of the default action killing the process
//! mid-cycle, or iceoryx2 swallowing the signal (nodes are built with `SignalHandlingMode::Disabled`).
//!
//! Which signals, and why:
//! - stop like SIGTERM: SIGTERM, SIGINT, SIGHUP (terminal or session gone), SIGQUIT, SIGUSR1,
//!   SIGUSR2, SIGALRM, SIGVTALRM, SIGPROF, SIGXCPU (CPU-time limit: the soft limit warns before
//!   SIGKILL), SIGIO, SIGPWR, SIGSTKFLT — each would otherwise end the process at once;
//! - ignored: SIGPIPE (Rust's runtime ignores it already; a closed pipe becomes an `EPIPE` error
//!   the writer handles) and SIGXFSZ (a file-size limit becomes an `EFBIG` write error, which the
//!   logger reports as its ALARM and survives, instead of killing the daemon);
//! - left alone: SIGKILL and SIGSTOP (cannot be caught), the fault signals SIGSEGV, SIGBUS, SIGFPE,
//!   SIGILL, SIGTRAP, SIGABRT and SIGSYS (raised by the faulting instruction itself: returning from a
//!   handler would re-execute it), and the real-time signals SIGRTMIN..SIGRTMAX (libraries may use
//!   them for their own purposes).

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// The signals that stop the process in order.
pub const STOP_SIGNALS: [libc::c_int; 13] = [
    libc::SIGTERM,
    libc::SIGINT,
    libc::SIGHUP,
    libc::SIGQUIT,
    libc::SIGUSR1,
    libc::SIGUSR2,
    libc::SIGALRM,
    libc::SIGVTALRM,
    libc::SIGPROF,
    libc::SIGXCPU,
    libc::SIGIO,
    libc::SIGPWR,
    libc::SIGSTKFLT,
];

/// The signals turned into error returns of the call that caused them.
pub const IGNORED_SIGNALS: [libc::c_int; 2] = [libc::SIGPIPE, libc::SIGXFSZ];

extern "C" fn on_signal(_sig: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Install the handler without SA_RESTART, so a blocking sleep or ppoll returns at once.
pub fn install_signal_handlers() {
    for sig in STOP_SIGNALS {
        // SAFETY: an async-signal-safe handler that stores an atomic.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
    for sig in IGNORED_SIGNALS {
        // SAFETY: setting a disposition to SIG_IGN.
        unsafe { libc::signal(sig, libc::SIG_IGN) };
    }
}

/// True once a stop signal arrived (one atomic load: fine on the cyclic path).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}
