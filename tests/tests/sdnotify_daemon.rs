//! The real daemon under a fake systemd: `NOTIFY_SOCKET` names a datagram socket this test binds,
//! `WATCHDOG_USEC` asks for a watchdog. `READY=1` comes first (before the joints are up: under
//! systemd they start only after it), `WATCHDOG=1` arrives periodically while the RT loop beats,
//! stops while an injected stall holds the loop (the supervisor says so with a `STATUS=` naming
//! the cycle the loop stopped at) and resumes after it; `STOPPING=1` closes the run.
//!
//! Judged on the order and content of the datagrams and the cycle numbers in the log, never on
//! how long anything took.

use rtmaster_system_tests::*;
use std::os::unix::net::UnixDatagram;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Every datagram until `done` is set and the socket is quiet.
fn collect(socket: UnixDatagram, done: Arc<AtomicBool>) -> std::thread::JoinHandle<Vec<String>> {
    socket
        .set_read_timeout(Some(Duration::from_millis(50)))
        .expect("timeout");
    std::thread::spawn(move || {
        let mut out = Vec::new();
        let mut buf = [0u8; 4096];
        loop {
            match socket.recv(&mut buf) {
                Ok(n) => out.push(String::from_utf8_lossy(&buf[..n]).into_owned()),
                Err(_) if done.load(Ordering::SeqCst) => break,
                Err(_) => {}
            }
        }
        out
    })
}

#[test]
fn ready_status_watchdog_while_beating_silence_during_a_stall_and_stopping() {
    let dir = temp_dir("sdnotify");
    let path = dir.join("notify");
    let socket = UnixDatagram::bind(&path).expect("bind fake NOTIFY_SOCKET");
    let done = Arc::new(AtomicBool::new(false));
    let collector = collect(socket, done.clone());
    // WatchdogSec = 100 ms: fed every 50 ms. The stall (300 periods of 1 ms) spans several feeds.
    let prefix = unique_prefix("sdnotify");
    let mut daemon = Proc::spawn(
        "launch",
        Command::new(rtmaster_bin())
            .args(["launch", "--clock", "realtime", "--duration", "1.0"])
            .args(["--inject-stall", "300:300.3"])
            .arg("--prefix")
            .arg(&prefix)
            .arg("--log-dir")
            .arg(dir.join("runs"))
            .env("NOTIFY_SOCKET", &path)
            .env("WATCHDOG_USEC", "100000")
            .env_remove("WATCHDOG_PID"),
    );
    // `rtmaster status` while the trajectory runs: the RT settings in force and the steady-state
    // page faults of the RT thread, and each emulator's settings as launch collected them.
    let status = poll(Duration::from_secs(20), || {
        status_raw(&prefix).filter(|s| s.contains("phase=running"))
    });
    let out = daemon.wait_timeout(Duration::from_secs(60));
    done.store(true, Ordering::SeqCst);
    let msgs = collector.join().expect("collector");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let ctx = format!("{msgs:#?}\n{stdout}\n{stderr}");
    // The 300-ms stall outlasts the drives' 100-ms watchdog: they fault, the others quick-stop,
    // and the run completes but says control was interrupted (exit status 5).
    assert_eq!(out.status.code(), Some(5), "launch: {ctx}");
    let status = status.unwrap_or_else(|| panic!("no status while running: {ctx}"));
    let rt = status
        .lines()
        .find_map(|l| l.strip_prefix("rt="))
        .unwrap_or_else(|| panic!("{status}"));
    assert!(
        rt.starts_with("policy=") && rt.contains(" warnings="),
        "{status}"
    );
    // The run's summary wraps its rt line at 80 columns: compare with runs of spaces as one.
    let flat_stdout = stdout.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(
        flat_stdout.contains(&format!("rt: {rt}")),
        "status reports the line the run printed: {status}\n{ctx}"
    );
    assert!(
        status.contains(" page_faults_minor=") && status.contains(" page_faults_major="),
        "{status}"
    );
    for name in joint_names() {
        let line = status
            .lines()
            .find_map(|l| l.strip_prefix(&format!("joint_rt={name} ")))
            .unwrap_or_else(|| panic!("{name}: {status}"));
        assert!(
            line.starts_with("policy="),
            "{name}'s emulator settings: {status}"
        );
    }
    assert!(
        stderr.contains("systemd watchdog: WATCHDOG=1 every 50 ms"),
        "{ctx}"
    );

    // READY=1 first, then the phase lines; the joints were not up yet when it was sent.
    assert_eq!(msgs.first().map(String::as_str), Some("READY=1"), "{ctx}");
    assert!(
        msgs[1].starts_with("STATUS=bus up, waiting for 6 joints; rt: policy="),
        "{ctx}"
    );
    let pos = |pred: &dyn Fn(&str) -> bool| msgs.iter().position(|m| pred(m));
    let running = pos(&|m| m.starts_with("STATUS=running: control phase")).expect("running line");
    // The cycle the supervisor must name is the one the loop stalled in: the daemon reports the
    // stall's DeadlineMissed (300 deadlines skipped) at stall cycle + 300; its heartbeat last beat
    // at the end of the cycle before the stall. (A stall of the VM's own could add another
    // "stalled" line elsewhere; only this one is looked for.)
    let resumed: u64 = stdout
        .lines()
        .find(|l| l.contains("kind=DeadlineMissed") && l.contains(" value=300 "))
        .and_then(|l| l.split_whitespace().find_map(|t| t.strip_prefix("cycle=")))
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("the 300-period stall's event: {ctx}"));
    let expected = format!(
        "STATUS=RT loop stalled at cycle {}: watchdog no longer fed",
        resumed - 301
    );
    let stalled = pos(&|m| m == expected).unwrap_or_else(|| {
        panic!("the supervisor saw the heartbeat stop at the stall ({expected}): {ctx}")
    });
    let stopping = pos(&|m| m == "STOPPING=1").expect("STOPPING=1");
    assert!(running < stalled && stalled < stopping, "{ctx}");

    // Periodic feeds while the loop runs, none between the stalled check and the loop's return
    // (the next feed needs the heartbeat to move), and feeding resumed after the stall.
    let feeds_before = msgs[..stalled]
        .iter()
        .filter(|m| *m == "WATCHDOG=1")
        .count();
    let feeds_after = msgs[stalled..stopping]
        .iter()
        .filter(|m| *m == "WATCHDOG=1")
        .count();
    assert!(feeds_before >= 2, "fed while the loop beats: {ctx}");
    assert!(feeds_after >= 2, "feeding resumed after the stall: {ctx}");
}
