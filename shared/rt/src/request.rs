//! What a thread asks for. Built from `[realtime]` so the daemon and the emulators agree.

use crate::config::RealtimeConfig;

/// Stack the RT loop may touch without a page fault (deep enough for the controller and the codecs).
pub const DEFAULT_PREFAULT_STACK_KIB: usize = 512;
/// Heap touched once and kept by the allocator, for buffers allocated before the loop.
pub const DEFAULT_PREFAULT_HEAP_KIB: usize = 8 * 1024;

/// The real-time settings one thread asks for. `None` fields leave that setting as it is, except
/// [`fifo_priority`](Self::fifo_priority), where `None` asks for plain `SCHED_OTHER`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtRequest {
    /// `Some(p)`: SCHED_FIFO at priority `p` (1..=99). `None`: SCHED_OTHER, so a housekeeping thread
    /// does not inherit the FIFO priority systemd gave the whole process.
    pub fifo_priority: Option<u8>,
    /// Pin the thread to this one CPU.
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` and keep freed heap in the process (no trim, no mmap).
    pub lock_memory: bool,
    /// Touch this much stack below the caller's frame so the loop never faults on it.
    pub prefault_stack_kib: usize,
    /// Allocate, touch and free this much heap so later allocations reuse resident pages.
    pub prefault_heap_kib: usize,
    /// Timer slack for `clock_nanosleep` wake-ups (the default 50 µs would add jitter).
    pub timer_slack_ns: Option<u64>,
}

impl RtRequest {
    /// The master's RT thread: `master_priority` on `master_cpu`.
    pub fn master(rt: &RealtimeConfig) -> RtRequest {
        RtRequest::rt_thread(rt.master_priority, rt.master_cpu, rt.lock_memory)
    }

    /// A joint emulator's loop thread: `emulator_priority` on `emulator_cpu`.
    pub fn emulator(rt: &RealtimeConfig) -> RtRequest {
        RtRequest::rt_thread(rt.emulator_priority, rt.emulator_cpu, rt.lock_memory)
    }

    /// A non-RT thread (logger, supervisor): SCHED_OTHER on `cpu`, nothing else. Under the systemd
    /// unit every thread starts as SCHED_FIFO on the RT CPU, so these threads must step down.
    pub fn housekeeping(cpu: usize) -> RtRequest {
        RtRequest {
            fifo_priority: None,
            cpu: Some(cpu),
            lock_memory: false,
            prefault_stack_kib: 0,
            prefault_heap_kib: 0,
            timer_slack_ns: None,
        }
    }

    fn rt_thread(priority: u8, cpu: usize, lock_memory: bool) -> RtRequest {
        RtRequest {
            fifo_priority: Some(priority),
            cpu: Some(cpu),
            lock_memory,
            prefault_stack_kib: DEFAULT_PREFAULT_STACK_KIB,
            prefault_heap_kib: if lock_memory {
                DEFAULT_PREFAULT_HEAP_KIB
            } else {
                0
            },
            timer_slack_ns: Some(1),
        }
    }
}
