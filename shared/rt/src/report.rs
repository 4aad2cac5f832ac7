//! What is in force, read back from the kernel, and its one-line form for the run's metadata.

use std::fmt;

use super::{affinity, memory, sched, slack};

/// A thread's scheduling policy as the kernel reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SchedPolicy {
    Other,
    Fifo,
    RoundRobin,
    Batch,
    Idle,
    Deadline,
    /// A value this build does not know, or -1 if the kernel would not say.
    Unknown(i32),
}

impl SchedPolicy {
    fn from_raw(policy: i32) -> SchedPolicy {
        match policy {
            libc::SCHED_OTHER => SchedPolicy::Other,
            libc::SCHED_FIFO => SchedPolicy::Fifo,
            libc::SCHED_RR => SchedPolicy::RoundRobin,
            libc::SCHED_BATCH => SchedPolicy::Batch,
            libc::SCHED_IDLE => SchedPolicy::Idle,
            6 => SchedPolicy::Deadline,
            other => SchedPolicy::Unknown(other),
        }
    }
}

impl fmt::Display for SchedPolicy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SchedPolicy::Other => f.write_str("SCHED_OTHER"),
            SchedPolicy::Fifo => f.write_str("SCHED_FIFO"),
            SchedPolicy::RoundRobin => f.write_str("SCHED_RR"),
            SchedPolicy::Batch => f.write_str("SCHED_BATCH"),
            SchedPolicy::Idle => f.write_str("SCHED_IDLE"),
            SchedPolicy::Deadline => f.write_str("SCHED_DEADLINE"),
            SchedPolicy::Unknown(v) => write!(f, "SCHED_?({v})"),
        }
    }
}

/// The real-time settings in force for one thread (and its process, for memory), as read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtReport {
    pub policy: SchedPolicy,
    /// `sched_priority` (0 under SCHED_OTHER, -1 if unreadable).
    pub priority: i32,
    /// CPUs the thread may run on, ascending.
    pub cpus: Vec<usize>,
    /// `VmLck` of the process (0 if nothing is locked or it could not be read; a warning says which).
    pub memory_locked_kib: u64,
    /// Timer slack of the thread (`PR_GET_TIMERSLACK`).
    pub timer_slack_ns: u64,
    /// The system-wide CPU wake-up latency limit in force (`pm_qos`), µs; `None` if unreadable.
    pub cpu_latency_limit_us: Option<i32>,
    /// CPUs an `idle_poll` poller keeps out of halt for this run (set by the caller that started
    /// them; empty: none).
    pub idle_poll_cpus: Vec<usize>,
    /// One line per requested setting that is not in force, and why.
    pub warnings: Vec<String>,
}

impl RtReport {
    /// True if the thread runs SCHED_FIFO at `priority` on exactly `cpu`.
    pub fn is_fifo_on(&self, priority: u8, cpu: usize) -> bool {
        self.policy == SchedPolicy::Fifo
            && self.priority == i32::from(priority)
            && self.cpus == [cpu]
    }
}

/// Read the calling thread's settings without changing anything. Values the kernel would not give
/// become warnings.
pub fn read_report() -> RtReport {
    let mut warnings = Vec::new();
    let (raw_policy, priority) = sched::get();
    let cpus = affinity::get();
    if cpus.is_empty() {
        warnings.push("sched_getaffinity failed: CPUs unknown".to_string());
    }
    let memory_locked_kib = memory::locked_kib().unwrap_or_else(|| {
        warnings.push("VmLck unreadable from /proc/self/status".to_string());
        0
    });
    let timer_slack_ns = slack::get_ns().unwrap_or_else(|| {
        warnings.push("PR_GET_TIMERSLACK failed".to_string());
        0
    });
    RtReport {
        policy: SchedPolicy::from_raw(raw_policy),
        priority,
        cpus,
        memory_locked_kib,
        timer_slack_ns,
        cpu_latency_limit_us: crate::pm_qos::in_force_us(),
        idle_poll_cpus: Vec::new(),
        warnings,
    }
}

impl fmt::Display for RtReport {
    /// One line, `key=value` separated by spaces, for the log metadata and the start-up message.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "policy={} priority={} cpus={} memory_locked_kib={} timer_slack_ns={} \
             cpu_latency_limit_us={} ",
            self.policy,
            self.priority,
            if self.cpus.is_empty() {
                "unknown".to_string()
            } else {
                cpu_list(&self.cpus)
            },
            self.memory_locked_kib,
            self.timer_slack_ns,
            match self.cpu_latency_limit_us {
                Some(us) => us.to_string(),
                None => "unknown".to_string(),
            },
        )?;
        // Only where pollers run (the daemon's RT thread on a kernel without a cpuidle driver):
        // the joints' line must fit the status reply's 128-byte field with its warnings.
        if !self.idle_poll_cpus.is_empty() {
            write!(f, "idle_poll_cpus={} ", cpu_list(&self.idle_poll_cpus))?;
        }
        f.write_str("warnings=")?;
        if self.warnings.is_empty() {
            f.write_str("none")
        } else {
            write!(f, "[{}]", self.warnings.join("; "))
        }
    }
}

/// `0,1`: CPU numbers as the kernel's lists write them.
fn cpu_list(cpus: &[usize]) -> String {
    let cpus: Vec<String> = cpus.iter().map(ToString::to_string).collect();
    cpus.join(",")
}
