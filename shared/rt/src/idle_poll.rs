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
//! honoured (an idle CPU spins in POLL): the host sees the CPU 100 % busy.
//!
//! A poller spins only once it runs SCHED_IDLE: a daemon started FIFO by systemd would otherwise
//! spin at the RT priority for a moment. It spins on a plain load, not on `PAUSE`, which a
//! hypervisor's pause-loop exiting takes for a spinning lock and answers with a VM exit.

use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::mpsc;
use std::thread::JoinHandle;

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

/// One poller on each CPU the calling thread may run on. The latency limit it stands in for is
/// system-wide, so are the pollers: on the 2-CPU rig both the master's and the joints' CPU.
/// Call it before the thread pins itself.
pub fn start_on_allowed_cpus() -> io::Result<IdlePollers> {
    start(&super::affinity::get())
}

/// Pollers running; dropping this stops and joins them.
#[derive(Debug)]
pub struct IdlePollers {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    /// The CPUs kept awake, ascending.
    pub cpus: Vec<usize>,
}

/// One SCHED_IDLE poller pinned to each of `cpus` (duplicates ignored). Fails, with no poller left
/// running, if a thread cannot be made SCHED_IDLE or pinned.
pub fn start(cpus: &[usize]) -> io::Result<IdlePollers> {
    let mut cpus = cpus.to_vec();
    cpus.sort_unstable();
    cpus.dedup();
    let mut pollers = IdlePollers {
        stop: Arc::new(AtomicBool::new(false)),
        threads: Vec::new(),
        cpus: Vec::new(),
    };
    for &cpu in &cpus {
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), String>>();
        let stop = pollers.stop.clone();
        let thread = std::thread::Builder::new()
            .name(format!("rtmaster-idle-poll-{cpu}"))
            .stack_size(64 * 1024)
            .spawn(move || {
                let set_up = become_idle().and_then(|()| super::affinity::pin_to(cpu));
                let ok = set_up.is_ok();
                let _ = ready_tx.send(set_up);
                if ok {
                    while !stop.load(Relaxed) {}
                }
            })?;
        pollers.threads.push(thread);
        match ready_rx.recv() {
            Ok(Ok(())) => pollers.cpus.push(cpu),
            Ok(Err(e)) => return Err(io::Error::other(format!("idle poller for CPU {cpu}: {e}"))),
            Err(_) => return Err(io::Error::other(format!("idle poller for CPU {cpu} died"))),
        }
    }
    Ok(pollers)
}

fn become_idle() -> Result<(), String> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } == 0 {
        Ok(())
    } else {
        Err(format!(
            "SCHED_IDLE refused: {}",
            io::Error::last_os_error()
        ))
    }
}

impl Drop for IdlePollers {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
