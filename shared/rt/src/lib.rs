//! rtmaster-rt: real-time setup for the one thread that must meet deadlines, and the report of what is in force.
//!
//! Both the daemon's RT thread and every joint emulator call [`apply`] with an [`RtRequest`] built from
//! `[realtime]`. Each step (scheduling policy, CPU pinning, memory locking, stack and heap prefault,
//! timer slack) is attempted on its own; a refused step adds one warning to the report and the
//! others still run, because a run on a laptop without privileges is still worth doing as long as its
//! metadata says so. The report is read back from the kernel, never echoed from the request: what
//! the log records is what was in force.
//!
//! Scheduling, affinity and timer slack are per *thread* on Linux; memory locking and the allocator
//! settings are per *process*. Call [`apply`] on the thread that runs the loop.

use rtmaster_config as config;

mod affinity;
mod faults;
pub mod idle_poll;
pub mod limits;
mod memory;
pub mod pm_qos;
mod report;
mod request;
mod sched;
pub mod signals;
mod slack;
#[cfg(test)]
mod tests;

pub use faults::{PageFaults, page_faults};
pub use pm_qos::CpuLatencyLimit;
pub use report::{RtReport, SchedPolicy, read_report};
pub use request::RtRequest;

/// Apply every setting of `request` to the calling thread (and, for memory, the process), then read
/// back what is in force. Never fails: each setting that is refused, or accepted but not in force when
/// read back, becomes exactly one warning in the report.
pub fn apply(request: &RtRequest) -> RtReport {
    let mut warnings = Vec::new();
    // Memory first: with mlockall(MCL_FUTURE) in force the prefaulted pages stay resident.
    let mut locked = false;
    if request.lock_memory {
        memory::configure_allocator(&mut warnings);
        match memory::lock_all() {
            Ok(()) => locked = true,
            Err(e) => warnings.push(format!("mlockall(MCL_CURRENT|MCL_FUTURE) refused: {e}")),
        }
    }
    if request.prefault_heap_kib > 0 {
        memory::prefault_heap(request.prefault_heap_kib);
    }
    if request.prefault_stack_kib > 0 {
        memory::prefault_stack(request.prefault_stack_kib, &mut warnings);
    }
    let pinned = match request.cpu {
        Some(cpu) => match affinity::pin_to(cpu) {
            Ok(()) => Some(cpu),
            Err(e) => {
                warnings.push(format!("pinning to CPU {cpu} refused: {e}"));
                None
            }
        },
        None => None,
    };
    let scheduled = match sched::set(request.fifo_priority) {
        Ok(()) => true,
        Err(e) => {
            warnings.push(format!(
                "{} refused: {e}",
                describe_policy(request.fifo_priority)
            ));
            false
        }
    };
    let slack_set = match request.timer_slack_ns {
        Some(ns) => match slack::set(ns) {
            Ok(()) => Some(ns),
            Err(e) => {
                warnings.push(format!("timer slack {ns} ns refused: {e}"));
                None
            }
        },
        None => None,
    };

    let mut report = read_report();
    // Accepted is not the same as in force: compare with what the kernel now reports.
    if scheduled && !policy_in_force(&report, request.fifo_priority) {
        warnings.push(format!(
            "{} accepted but {} priority {} in force",
            describe_policy(request.fifo_priority),
            report.policy,
            report.priority
        ));
    }
    if let Some(cpu) = pinned
        && report.cpus != [cpu]
    {
        warnings.push(format!(
            "pinned to CPU {cpu} but CPUs {:?} in force",
            report.cpus
        ));
    }
    if locked && report.memory_locked_kib == 0 {
        warnings.push("mlockall accepted but VmLck reads 0 kB".to_string());
    }
    if let Some(ns) = slack_set
        && report.timer_slack_ns > ns
    {
        warnings.push(format!(
            "timer slack {ns} ns accepted but {} ns in force",
            report.timer_slack_ns
        ));
    }
    warnings.append(&mut report.warnings);
    report.warnings = warnings;
    report
}

fn describe_policy(fifo_priority: Option<u8>) -> String {
    match fifo_priority {
        Some(p) => format!("SCHED_FIFO priority {p}"),
        None => "SCHED_OTHER".to_string(),
    }
}

fn policy_in_force(report: &RtReport, fifo_priority: Option<u8>) -> bool {
    match fifo_priority {
        Some(p) => report.policy == SchedPolicy::Fifo && report.priority == i32::from(p),
        None => report.policy == SchedPolicy::Other,
    }
}
