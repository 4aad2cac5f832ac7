//! Real-time set-up of the calling thread, and the process's signal handling.
//! Every refusal is returned as text: said loudly once, recorded, and the run carries on.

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

/// SCHED_FIFO `priority` and affinity to `cpu` for the calling thread; memory locked.
pub fn setup_thread(priority: u8, cpu: usize, lock_memory: bool) -> Vec<String> {
    let mut refused = Vec::new();
    // SAFETY: libc calls on the calling thread with valid arguments.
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
            refused.push(format!("CPU affinity {cpu}: only {ncpu} CPU(s) online"));
        }
        let param = libc::sched_param {
            sched_priority: priority as i32,
        };
        let rc = libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param);
        if rc != 0 {
            refused.push(format!(
                "SCHED_FIFO {priority}: {}",
                std::io::Error::from_raw_os_error(rc)
            ));
        }
        if lock_memory && libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            refused.push(format!("mlockall: {}", std::io::Error::last_os_error()));
        }
    }
    prefault_stack();
    refused
}

/// Touch the stack the loop will use, so its pages are resident (and locked) before the first cycle.
#[inline(never)]
fn prefault_stack() {
    let mut buf = [0u8; 256 * 1024];
    for i in (0..buf.len()).step_by(4096) {
        buf[i] = 1;
    }
    std::hint::black_box(&buf);
}
