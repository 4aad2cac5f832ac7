//! Process set-up: SCHED_FIFO, CPU pinning, locked memory, and our own SIGTERM/SIGINT handler.
//! A refused setting is reported once and the emulator carries on (a CI VM may refuse them).

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_sig: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Install the handler without SA_RESTART, so a blocking ppoll returns at once.
pub fn install_signal_handlers() {
    for sig in [libc::SIGTERM, libc::SIGINT] {
        // SAFETY: a plain async-signal-safe handler that stores an atomic.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Returns the settings that were refused, for the start-up message.
pub fn setup(priority: u8, cpu: usize, lock_memory: bool) -> Vec<String> {
    let mut refused = Vec::new();
    // SAFETY: plain libc calls on the calling thread / process with valid arguments.
    unsafe {
        let ncpu = libc::sysconf(libc::_SC_NPROCESSORS_ONLN).max(1) as usize;
        if cpu < ncpu {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                refused.push(format!(
                    "CPU affinity {cpu}: {}",
                    std::io::Error::last_os_error()
                ));
            }
        } else {
            refused.push(format!("CPU affinity {cpu}: only {ncpu} CPUs online"));
        }
        let param = libc::sched_param {
            sched_priority: priority as i32,
        };
        if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) != 0 {
            refused.push(format!(
                "SCHED_FIFO {priority}: {}",
                std::io::Error::last_os_error()
            ));
        }
        if lock_memory && libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            refused.push(format!("mlockall: {}", std::io::Error::last_os_error()));
        }
    }
    refused
}
