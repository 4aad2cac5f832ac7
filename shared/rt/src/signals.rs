//! Our own SIGTERM/SIGINT handling for the daemon and the emulators: a flag their loops read once per
//! cycle or wake-up, so shutdown is orderly (joints to SAFE-OP, log finished, the bus left in order)
//! instead of iceoryx2 swallowing the signal (nodes are built with `SignalHandlingMode::Disabled`).

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_sig: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Install the handler without SA_RESTART, so a blocking sleep or ppoll returns at once.
pub fn install_signal_handlers() {
    for sig in [libc::SIGTERM, libc::SIGINT] {
        // SAFETY: an async-signal-safe handler that stores an atomic.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

/// True once SIGTERM or SIGINT arrived (one atomic load: fine on the cyclic path).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}
