//! The daemon's SIGINT/SIGTERM handling: a flag the RT loop reads once per cycle, so shutdown is
//! orderly (joints to SAFE-OP, log finished) instead of iceoryx2 swallowing the signal.
//! The real-time setup itself is `rtmaster_shared::rt`, shared with the joint emulators.

use std::sync::atomic::{AtomicBool, Ordering};

static SIGNALLED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_sig: libc::c_int) {
    SIGNALLED.store(true, Ordering::SeqCst);
}

/// SIGINT/SIGTERM set a flag (no SA_RESTART: sleeps return early and the loop sees it at once).
pub fn install_signal_handlers() {
    for sig in [libc::SIGTERM, libc::SIGINT] {
        // SAFETY: an async-signal-safe handler storing an atomic.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

pub fn signalled() -> bool {
    SIGNALLED.load(Ordering::SeqCst)
}
