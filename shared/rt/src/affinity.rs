//! CPU pinning of the calling thread.

/// Pin the calling thread to `cpu` alone.
pub(super) fn pin_to(cpu: usize) -> Result<(), String> {
    pin_thread_to(0, cpu)
}

/// Pin thread `tid` of this process (0: the calling thread) to `cpu` alone.
pub(super) fn pin_thread_to(tid: libc::pid_t, cpu: usize) -> Result<(), String> {
    let max_cpus = 8 * std::mem::size_of::<libc::cpu_set_t>();
    if cpu >= max_cpus {
        return Err(format!(
            "CPU index {cpu} beyond the {max_cpus} a cpu_set_t holds"
        ));
    }
    // SAFETY: an all-zero cpu_set_t is the empty set; CPU_SET stays in bounds (checked above).
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Ok(())
    } else {
        let e = std::io::Error::last_os_error();
        let online = online_cpus();
        Err(format!("{e} (CPUs online: {online})"))
    }
}

/// The CPUs the calling thread may run on, ascending. Empty if the kernel would not say.
pub(super) fn get() -> Vec<usize> {
    // SAFETY: `set` is a valid, writable cpu_set_t of the size passed.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..8 * std::mem::size_of::<libc::cpu_set_t>())
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

fn online_cpus() -> String {
    std::fs::read_to_string("/sys/devices/system/cpu/online")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".to_string())
}
