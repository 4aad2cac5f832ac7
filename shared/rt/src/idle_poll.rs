//! Keeping the run's CPUs out of halt where the kernel cannot (issue 14.2).
//!
//! Why: `cpu_latency_limit_us = 0` (`pm_qos`) asks that no CPU sleep in a state slower than 0 µs to
//! leave. Only a cpuidle driver chooses idle states; a kernel without one (sysfs says `none`, as
//! on the Firecracker VMs of 2026-12-25, kernel 7.3) idles every CPU with HLT whatever the limit,
//! and on a VM each HLT is a VM exit. There, a SCHED_OTHER busy loop on the RT CPU took the
//! master's wake-up p50 from 26 to 8 µs and its cycle compute from 14 to 7–8 µs
//! (docs/performance.md, "A kernel without a cpuidle driver"). A poller does the same, at the lowest
//! class: one SCHED_IDLE thread per CPU the run uses, spinning while nothing else is runnable, so
//! the CPU is awake when the timer fires. The price is the one the limit already has where it is
//! honoured (an idle CPU spins in POLL): the host sees the CPU 100 % busy, and on the shared VMs
//! it stalls such a vCPU more often, which is why the daemon polls only when asked
//! (`realtime.idle_poll`).
//!
//! A poller spins only once it runs SCHED_IDLE on its CPU, and it is the creating thread that
//! makes it so (`sched_setscheduler`/`sched_setaffinity` on the poller's tid): the poller waits,
//! blocked, until then. Set-up therefore never waits for an idle-class thread to get CPU time (on a
//! busy or RT-held CPU it may get none), and a daemon started SCHED_FIFO by systemd never has a
//! FIFO thread spinning. It spins on a plain load, not on `PAUSE`, which a hypervisor's
//! pause-loop exiting takes for a spinning lock and answers with a VM exit. Stopping does not
//! wait either: a poller sees the flag the next time it runs and ends.

use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::mpsc;

/// The kernel's cpuidle driver.
pub const CPUIDLE_DRIVER: &str = "/sys/devices/system/cpu/cpuidle/current_driver";

/// Whether this kernel can honour a CPU latency limit: it has a cpuidle driver. Without one (the
/// file says `none`, or cpuidle is absent) an idle CPU always halts.
pub fn kernel_honours_latency_limit() -> bool {
    match std::fs::read_to_string(CPUIDLE_DRIVER) {
        Ok(driver) => !matches!(driver.trim(), "" | "none"),
        Err(_) => false,
    }
}

/// Pollers running; dropping this stops them (each ends the next time it gets the CPU).
#[derive(Debug)]
pub struct IdlePollers {
    stop: Arc<AtomicBool>,
    /// The CPUs kept awake, ascending.
    pub cpus: Vec<usize>,
}

/// One SCHED_IDLE poller pinned to each of `cpus` (duplicates ignored). Fails, with every poller
/// started so far stopped, if a thread cannot be created, made SCHED_IDLE or pinned.
pub fn start(cpus: &[usize]) -> io::Result<IdlePollers> {
    let mut cpus = cpus.to_vec();
    cpus.sort_unstable();
    cpus.dedup();
    let mut pollers = IdlePollers {
        stop: Arc::new(AtomicBool::new(false)),
        cpus: Vec::new(),
    };
    for &cpu in &cpus {
        start_one(cpu, &pollers.stop)
            .map_err(|e| io::Error::other(format!("idle poller for CPU {cpu}: {e}")))?;
        pollers.cpus.push(cpu);
    }
    Ok(pollers)
}

fn start_one(cpu: usize, stop: &Arc<AtomicBool>) -> Result<(), String> {
    // A bounded channel's slot is allocated here, by the creator: the poller itself never calls
    // malloc, so it gets no allocator arena of its own (64 MiB of address space that `mlockall`
    // would count).
    let (tid_tx, tid_rx) = mpsc::sync_channel::<libc::pid_t>(1);
    let released = Arc::new(AtomicBool::new(false));
    let (stop_child, released_child) = (stop.clone(), released.clone());
    let thread = std::thread::Builder::new()
        .name(format!("rtmaster-idle-poll-{cpu}"))
        .stack_size(64 * 1024)
        .spawn(move || {
            // SAFETY: gettid has no preconditions.
            let _ = tid_tx.send(unsafe { libc::gettid() });
            while !released_child.load(Relaxed) {
                std::thread::park();
            }
            while !stop_child.load(Relaxed) {}
        })
        .map_err(|e| e.to_string())?;
    let release = |r: Result<(), String>| {
        if r.is_err() {
            stop.store(true, Relaxed);
        }
        released.store(true, Relaxed);
        thread.thread().unpark();
        r
    };
    let Ok(tid) = tid_rx.recv() else {
        return release(Err("died before it started".into()));
    };
    let set_up = super::sched::set_unprioritised(tid, libc::SCHED_IDLE)
        .map_err(|e| format!("SCHED_IDLE refused: {e}"))
        .and_then(|()| super::affinity::pin_thread_to(tid, cpu));
    release(set_up)
}

impl Drop for IdlePollers {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
    }
}
