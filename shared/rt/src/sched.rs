//! Scheduling policy and priority of the calling thread (or, for the policies without a priority,
//! of another thread of this process).

use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
    set_thread_priority_and_policy, thread_native_id,
};

/// `Some(p)`: SCHED_FIFO at `p`; `None`: SCHED_OTHER (nice unchanged).
pub(super) fn set(fifo_priority: Option<u8>) -> Result<(), String> {
    match fifo_priority {
        Some(p) => {
            let value = p.try_into().map_err(|e| format!("priority {p}: {e:?}"))?;
            set_thread_priority_and_policy(
                thread_native_id(),
                ThreadPriority::Crossplatform(value),
                ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
            )
            .map_err(describe)
        }
        // sched_setscheduler directly: thread-priority would also change the nice value.
        None => set_unprioritised(0, libc::SCHED_OTHER),
    }
}

/// Put thread `tid` of this process (0: the calling thread) under `policy`, one of the policies
/// without a priority (SCHED_OTHER, SCHED_BATCH, SCHED_IDLE).
pub(super) fn set_unprioritised(tid: libc::pid_t, policy: libc::c_int) -> Result<(), String> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `tid` is 0 or a thread of this process; `param` is a valid sched_param.
    if unsafe { libc::sched_setscheduler(tid, policy, &param) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().to_string())
    }
}

fn describe(e: thread_priority::Error) -> String {
    match e {
        thread_priority::Error::OS(errno) => std::io::Error::from_raw_os_error(errno).to_string(),
        other => format!("{other:?}"),
    }
}

/// The calling thread's policy (raw `SCHED_*` value, reset-on-fork flag removed) and priority.
pub(super) fn get() -> (i32, i32) {
    // SAFETY: pid 0 is the calling thread.
    let policy = unsafe { libc::sched_getscheduler(0) };
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid, writable sched_param.
    let rc = unsafe { libc::sched_getparam(0, &mut param) };
    let priority = if rc == 0 { param.sched_priority } else { -1 };
    (policy & !libc::SCHED_RESET_ON_FORK, priority)
}
