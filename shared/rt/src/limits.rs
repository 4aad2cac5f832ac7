//! Why a start-up stalled, when the cause is a resource limit: a process out of file descriptors
//! cannot map a peer's shared memory or open an event socket, and iceoryx2 then reports a port
//! that never connects rather than `EMFILE`. Checked only off the cyclic path (it reads /proc).

/// Descriptors this process may still open before `RLIMIT_NOFILE` refuses (`EMFILE`).
const HEADROOM_FDS: u64 = 8;

/// A sentence naming the descriptor limit if this process is at (or within a few descriptors of)
/// it, e.g. "117 of 120 file descriptors open (RLIMIT_NOFILE, `ulimit -n`): …". `None` otherwise.
pub fn descriptor_pressure() -> Option<String> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes only into `lim`.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } != 0 {
        return None;
    }
    let soft = lim.rlim_cur;
    let open = match std::fs::read_dir("/proc/self/fd") {
        // Listing them needs one descriptor more: while there is none left, that is the answer.
        Err(e) if e.raw_os_error() == Some(libc::EMFILE) => soft,
        Err(_) => return None,
        // Less the one the listing itself holds.
        Ok(d) => (d.count() as u64).saturating_sub(1),
    };
    pressure_message(open, soft)
}

fn pressure_message(open: u64, soft: u64) -> Option<String> {
    (soft != libc::RLIM_INFINITY && open + HEADROOM_FDS >= soft).then(|| {
        format!(
            "{open} of {soft} file descriptors open (RLIMIT_NOFILE, `ulimit -n`): opening more \
             fails with EMFILE (\"Too many open files\"); raise the limit (a 6-joint daemon holds \
             about 130)"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_process_near_its_limit_is_told_about_it() {
        assert_eq!(pressure_message(40, 1024), None);
        let m = pressure_message(117, 120).expect("near the limit");
        assert!(m.contains("117 of 120") && m.contains("EMFILE"), "{m}");
        assert!(pressure_message(120, 120).is_some());
        assert_eq!(pressure_message(10_000, libc::RLIM_INFINITY), None);
    }
}
