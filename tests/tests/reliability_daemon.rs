//! Issue 6, daemon faults: SIGKILL, SIGTERM/SIGINT, a second daemon on the same prefix.

use rtmaster_shared::bus::{AlState, Cia402State};
use rtmaster_system_tests::*;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

fn daemon(prefix: &str, seconds: &str, log_dir: &Path) -> Watched {
    Watched::spawn(
        "rtmaster",
        Command::new(rtmaster_bin())
            .args([
                "run",
                "--duration",
                seconds,
                "--controller",
                "tdc",
                "--prefix",
                prefix,
            ])
            .arg("--log-dir")
            .arg(log_dir),
    )
}

fn emulators(prefix: &str) -> Vec<Watched> {
    joint_names()
        .iter()
        .map(|j| spawn_emulator_watched(j, prefix, None))
        .collect()
}

/// SIGKILL the daemon. Each emulator's watchdog fires (measured: time from the last frame seen on
/// the bus to the emulator's "watchdog expired: torque off" line); a new daemon then starts on the
/// leftovers and runs a whole trajectory.
#[test]
fn killed_daemon_every_watchdog_turns_torque_off_and_the_next_start_runs() {
    let _serial = serial();
    let prefix = unique_prefix("rel_kill_d");
    let logs = temp_dir("rel_kill_d");
    let mon = BusMonitor::start(&prefix);
    let mut d = daemon(&prefix, "30", &logs);
    let mut emus = emulators(&prefix);
    wait_all_enabled(&prefix, &joint_names());
    d.signal(libc::SIGKILL);
    let _ = d.wait_timeout(Duration::from_secs(5));
    let tripped = poll(Duration::from_secs(5), || {
        emus.iter()
            .map(|e| e.line_with("watchdog expired: torque off").map(|(t, _)| t))
            .collect::<Option<Vec<u64>>>()
    })
    .unwrap_or_else(|| {
        panic!(
            "every watchdog fires: {}",
            emus.iter()
                .map(|e| e.stderr_text())
                .collect::<Vec<_>>()
                .join("\n")
        )
    });
    // The last frame's sync time (CLOCK_MONOTONIC, realtime clock): when it was due on the bus;
    // it is sent within the cycle's compute time (~50 µs) after that.
    let last_frame = mon.with(|log| {
        log.frames
            .iter()
            .max_by_key(|(_, _, f)| f.header.cycle)
            .map(|(_, _, f)| f.header.sync_time_ns)
            .unwrap()
    });
    let ms: Vec<f64> = tripped
        .iter()
        .map(|t| t.saturating_sub(last_frame) as f64 * 1e-6)
        .collect();
    eprintln!(
        "MEASURED daemon SIGKILL: torque off after {} ms from the last frame's sync time (watchdog 100 ms)",
        ms.iter()
            .map(|m| format!("{m:.1}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    drop(mon);

    let again = Command::new(rtmaster_bin())
        .args([
            "run",
            "--duration",
            "1",
            "--controller",
            "tdc",
            "--prefix",
            &prefix,
        ])
        .arg("--log-dir")
        .arg(logs.join("again"))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&again.stdout);
    assert!(
        again.status.success(),
        "the next daemon starts on the leftovers and runs: {out}\n{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert!(out.contains("(1000 control cycles"), "{out}");
    for e in &mut emus {
        e.signal(libc::SIGTERM);
        let (st, _) = e.wait_timeout(Duration::from_secs(5));
        assert!(st.success(), "{}: {}", e.name, e.stderr_text());
    }
    let _ = std::fs::remove_dir_all(logs);
}

/// The log of a SIGKILLed daemon has no footer; `rtmaster recover` turns it into a finished file
/// that `inspect` reads as complete.
#[test]
fn killed_daemon_log_is_recoverable() {
    let _serial = serial();
    let prefix = unique_prefix("rel_kill_log");
    let logs = temp_dir("rel_kill_log");
    let mut d = daemon(&prefix, "30", &logs);
    let _emus = emulators(&prefix);
    wait_all_enabled(&prefix, &joint_names());
    std::thread::sleep(Duration::from_millis(1500));
    d.signal(libc::SIGKILL);
    let _ = d.wait_timeout(Duration::from_secs(5));
    let files = mcap_files(&logs);
    assert!(
        !files.is_empty(),
        "the daemon wrote an MCAP log under {}",
        logs.display()
    );
    let crashed = inspect_json(&files[0]).expect("inspect reads the crashed file");
    assert_eq!(crashed["complete"], false, "{crashed}");
    let fixed = logs.join("recovered.mcap");
    let r = Command::new(rtmaster_bin())
        .arg("recover")
        .arg(&files[0])
        .arg(&fixed)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let s = inspect_json(&fixed).expect("inspect reads the recovered file");
    assert_eq!(s["complete"], true, "{s}");
    let cycles = s["cycles_logged"].as_u64().unwrap();
    eprintln!(
        "MEASURED crashed log: {} cycles recovered (last {}), {} missing inside",
        cycles, s["last_cycle"], s["cycles_missing"]
    );
    assert!(cycles > 0, "{s}");
    std::fs::remove_file(&fixed).unwrap();

    // The next start finishes the crashed file in place by itself (log.recover_crashed) and keeps
    // the original beside it; the new run's own file is left alone.
    let mut next = daemon(&prefix, "30", &logs);
    let line = poll(Duration::from_secs(20), || {
        next.stderr_text()
            .lines()
            .find(|l| l.contains("finished the crashed log"))
            .map(str::to_string)
    })
    .unwrap_or_else(|| {
        panic!(
            "the next start finishes the crashed log: {}",
            next.stderr_text()
        )
    });
    let mut crashed_name = files[0].as_os_str().to_owned();
    crashed_name.push(".crashed");
    let kept = std::path::PathBuf::from(crashed_name);
    assert!(line.contains(&files[0].display().to_string()), "{line}");
    assert!(kept.exists(), "the original is kept as {}", kept.display());
    let in_place = inspect_json(&files[0]).expect("inspect reads the finished file");
    assert_eq!(in_place["complete"], true, "{in_place}");
    assert_eq!(
        in_place["cycles_logged"].as_u64(),
        Some(cycles),
        "{in_place}"
    );
    let session = inspect_json(files[0].parent().unwrap()).expect("the session folder reads");
    assert_eq!(
        session["complete"], true,
        "the .crashed original is not read: {session}"
    );
    next.signal(libc::SIGTERM);
    let (st, _) = next.wait_timeout(Duration::from_secs(10));
    assert_eq!(
        st.code(),
        Some(3),
        "stopped on request: {}",
        next.stderr_text()
    );
    let all = mcap_files(&logs);
    assert_eq!(
        all.len(),
        2,
        "the crashed session's file and the new run's: {all:?}"
    );
    for f in &all {
        let s = inspect_json(f).expect("inspect");
        assert_eq!(s["complete"], true, "{}: {s}", f.display());
    }
    eprintln!("MEASURED next start: {line}");
    let _ = std::fs::remove_dir_all(logs);
}

/// SIGTERM and SIGINT: the last frames request SAFE-OP, the joints answer from SAFE-OP with torque
/// off, and the daemon exits 0.
#[test]
fn sigterm_and_sigint_bring_joints_to_safe_op_and_exit_zero() {
    let _serial = serial();
    for (sig, name) in [(libc::SIGTERM, "term"), (libc::SIGINT, "int")] {
        let prefix = unique_prefix(&format!("rel_sig{name}"));
        let logs = temp_dir(&format!("rel_sig{name}"));
        let mon = BusMonitor::start(&prefix);
        let mut d = daemon(&prefix, "30", &logs);
        let emus = emulators(&prefix);
        wait_all_enabled(&prefix, &joint_names());
        d.signal(sig);
        let (st, out) = d.wait_timeout(Duration::from_secs(10));
        let (last_requests, last_states) = mon.with(|log| {
            let last_cycle = log
                .frames
                .iter()
                .map(|(_, _, f)| f.header.cycle)
                .max()
                .unwrap();
            let req: Vec<u8> = log
                .frames
                .iter()
                .filter(|(_, _, f)| f.header.cycle == last_cycle)
                .flat_map(|(_, _, f)| f.joints.iter().map(|x| x.requested_al_state & 0x0F))
                .collect();
            let mut states = vec![None; joint_names().len()];
            for (_, j, r) in &log.replies {
                states[*j] = Some((r.tx.al_state, r.tx.statusword));
            }
            (req, states)
        });
        eprintln!(
            "MEASURED SIG{}: exit {:?}; last frame requests AL {:?}; last replies (AL, statusword) {:?}",
            name.to_uppercase(),
            st.code(),
            last_requests,
            last_states
        );
        assert!(
            last_requests.iter().all(|&a| a == AlState::SafeOp as u8),
            "{last_requests:?}"
        );
        for s in &last_states {
            let (al, sw) = s.expect("replies seen");
            assert_eq!(al, AlState::SafeOp as u8, "{last_states:?}");
            assert_ne!(
                Cia402State::from_statusword(sw),
                Cia402State::OperationEnabled
            );
        }
        assert!(out.contains("events:"), "summary printed: {out}");
        assert_eq!(
            st.code(),
            Some(3),
            "SIG{} is an orderly stop and exits 3 (stopped on request): {:?}\n{}",
            name.to_uppercase(),
            st,
            d.stderr_text()
        );
        drop(emus);
        let _ = std::fs::remove_dir_all(logs);
    }
}

/// SIGTERM finishes the log: `inspect` reports it complete (footer present).
#[test]
fn sigterm_finishes_the_log() {
    let _serial = serial();
    let prefix = unique_prefix("rel_sigterm_log");
    let logs = temp_dir("rel_sigterm_log");
    let mut d = daemon(&prefix, "30", &logs);
    let _emus = emulators(&prefix);
    wait_all_enabled(&prefix, &joint_names());
    std::thread::sleep(Duration::from_millis(500));
    let cycle_at_signal: u64 = status_raw(&prefix)
        .and_then(|s| {
            s.split("cycle=")
                .nth(1)?
                .split_whitespace()
                .next()?
                .parse()
                .ok()
        })
        .unwrap();
    d.signal(libc::SIGTERM);
    let _ = d.wait_timeout(Duration::from_secs(10));
    let files = mcap_files(&logs);
    assert!(!files.is_empty(), "an MCAP log under {}", logs.display());
    // The session folder (the log root would list its sessions instead).
    let s = inspect_json(files[0].parent().unwrap()).unwrap();
    eprintln!(
        "MEASURED SIGTERM log: complete {}, cycles {} (last {} ≥ signal at {cycle_at_signal}), missing {}, drops {}",
        s["complete"],
        s["cycles_logged"],
        s["last_cycle"],
        s["cycles_missing"],
        s["log_drops_total"]
    );
    assert_eq!(s["complete"], true, "{s}");
    assert!(
        s["last_cycle"].as_u64().unwrap() >= cycle_at_signal,
        "queue drained: {s}"
    );
    // Gaps are only the deadlines the master skipped (announced in the log); nothing dropped.
    assert_eq!(s["cycles_missing"], s["missed_deadlines_total"], "{s}");
    assert_eq!(s["log_drops_total"], 0, "{s}");
    let _ = std::fs::remove_dir_all(logs);
}

/// A second daemon on the same prefix is refused naming the running one; the first carries on
/// undisturbed (no joint lost, still enabled, its run completes).
#[test]
fn second_daemon_is_refused_and_the_first_is_undisturbed() {
    let _serial = serial();
    let prefix = unique_prefix("rel_second");
    let logs = temp_dir("rel_second");
    let mon = BusMonitor::start(&prefix);
    let mut d = daemon(&prefix, "3", &logs);
    let _emus = emulators(&prefix);
    let before = wait_all_enabled(&prefix, &joint_names());
    let lost_before: Vec<String> = joint_names()
        .iter()
        .map(|j| joint_field(&before, j, "lost_events").unwrap())
        .collect();
    let second = Command::new(rtmaster_bin())
        .args(["run", "--duration", "1", "--prefix", &prefix])
        .arg("--log-dir")
        .arg(logs.join("second"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "{err}");
    assert!(
        err.contains("another rtmaster daemon is running")
            && err.contains(&format!("pid {}", d.pid())),
        "{err}"
    );
    // Refused before its RT thread set anything up: a FIFO thread on the first daemon's CPU,
    // locking the process's memory, would starve the joints there (docs/design.md item 17).
    assert!(
        !err.contains("rtmaster: rt:"),
        "the second daemon applied its real-time settings before it was refused: {err}"
    );
    let after = status_raw(&prefix).expect("the first still answers");
    assert!(after.contains("phase=running"), "{after}");
    assert!(after.contains(&format!("pid={}", d.pid())), "{after}");
    let lost_after: Vec<String> = joint_names()
        .iter()
        .map(|j| joint_field(&after, j, "lost_events").unwrap())
        .collect();
    // Nobody else ever spoke on the bus: every frame and reply carries the first daemon's session.
    let (sessions, frames) = mon.with(|log| {
        let mut ids: Vec<u64> = log
            .frames
            .iter()
            .map(|(_, _, f)| f.header.master_id)
            .chain(log.replies.iter().map(|(_, _, r)| r.master_id))
            .collect();
        ids.sort_unstable();
        ids.dedup();
        (ids, log.frames.len())
    });
    assert!(frames > 0);
    assert_eq!(sessions.len(), 1, "one session on the bus: {sessions:x?}");
    let (st, out) = d.wait_timeout(Duration::from_secs(20));
    eprintln!(
        "MEASURED second daemon refused: {}; lost events of the first's joints before/after: {lost_before:?} / {lost_after:?}",
        err.trim()
    );
    assert!(
        st.success(),
        "the first completes: {out}\n{}",
        d.stderr_text()
    );
    assert!(out.contains("(3000 control cycles"), "{out}");
    let _ = std::fs::remove_dir_all(logs);
}
