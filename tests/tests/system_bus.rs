//! The real system over iceoryx2: the daemon and one emulator process per joint, each test on its
//! own service prefix.

use rtmaster_system_tests::*;
use std::process::Command;
use std::time::Duration;

const QUICK_STOP_ACTIVE: &str = "5";

fn launch_lockstep(prefix: &str, csv: &std::path::Path) -> String {
    launch_lockstep_with(prefix, csv, &[])
}

fn launch_lockstep_with(prefix: &str, csv: &std::path::Path, extra: &[&str]) -> String {
    let out = rtmaster()
        .args([
            "launch",
            "--clock",
            "lockstep",
            "--duration",
            "0.6",
            "--controller",
            "st-tdc",
            "--prefix",
            prefix,
        ])
        .args(extra)
        .arg("--csv")
        .arg(csv)
        .output()
        .expect("launch");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "launch failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// Lockstep is deterministic and equals the single-process simulation bit for bit.
#[test]
fn lockstep_twice_is_identical_and_equals_sim() {
    let dir = temp_dir("lockstep");
    let (a, b, s) = (dir.join("a.csv"), dir.join("b.csv"), dir.join("sim.csv"));
    let out = launch_lockstep(&unique_prefix("ls_a"), &a);
    // The counting allocator around the steady-state loop: nothing reached the allocator.
    let line = out
        .lines()
        .find(|l| l.starts_with("steady-state loop over"))
        .unwrap_or_else(|| panic!("{out}"));
    let n: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|t| t.parse().ok())
        .collect();
    assert!(n[0] >= 300, "probe armed for the steady state: {line}");
    assert_eq!(n[1], 0, "allocations in the RT loop: {line}");
    launch_lockstep(&unique_prefix("ls_b"), &b);
    let st = Command::new(rtmaster_bin())
        .args([
            "sim",
            "--controller",
            "st-tdc",
            "--duration",
            "0.6",
            "--no-log",
            "--csv",
        ])
        .arg(&s)
        .output()
        .expect("sim");
    assert!(
        st.status.success(),
        "sim failed: {}",
        String::from_utf8_lossy(&st.stderr)
    );
    let (ta, tb, ts) = (
        std::fs::read_to_string(&a).unwrap(),
        std::fs::read_to_string(&b).unwrap(),
        std::fs::read_to_string(&s).unwrap(),
    );
    assert_eq!(ta.lines().count(), 601, "header + 600 control cycles");
    assert!(ta == tb, "two lockstep runs differ");
    assert!(ta == ts, "lockstep differs from sim");
    // The leg really moved (a trace of zeros would also be "identical").
    let last = ta.lines().last().unwrap();
    let q: f64 = last.split(',').nth(4).unwrap().parse().unwrap();
    assert!(q.abs() > 1e-4, "hip did not move: {last}");
}

/// A stall of the master in lockstep (`--inject-stall`, virtual time: the deadlines are skipped
/// while every emulator's replica runs through them with its torque held) equals `sim
/// --inject-gap` bit for bit: the deterministic twin of the realtime stall (issue 11).
#[test]
fn a_lockstep_stall_equals_the_sim_gap() {
    let dir = temp_dir("lockstep_gap");
    let (a, s) = (dir.join("a.csv"), dir.join("sim.csv"));
    let out = launch_lockstep_with(&unique_prefix("ls_gap"), &a, &["--inject-stall", "300:8.5"]);
    assert!(out.contains("missed deadlines 8"), "{out}");
    let st = Command::new(rtmaster_bin())
        .args([
            "sim",
            "--controller",
            "st-tdc",
            "--duration",
            "0.6",
            "--no-log",
            "--inject-gap",
            "300:8",
            "--csv",
        ])
        .arg(&s)
        .output()
        .expect("sim");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let (ta, ts) = (
        std::fs::read_to_string(&a).unwrap(),
        std::fs::read_to_string(&s).unwrap(),
    );
    assert_eq!(
        ta.lines().count(),
        601 - 8,
        "header + 600 control cycles − the gap"
    );
    assert!(
        ta == ts,
        "lockstep with a stall differs from sim with the gap"
    );
    assert!(
        !ta.contains(",300,") && ta.contains(",308,"),
        "the gap is 300..=307"
    );
}

/// SIGKILL one joint: it is declared lost, the others quick-stop, and its restart brings everyone
/// back to operation enabled without restarting anything else.
#[test]
fn killed_joint_is_lost_others_quick_stop_and_restart_recovers() {
    let prefix = unique_prefix("kill_joint");
    let mut daemon = Proc::spawn(
        "rtmaster",
        rtmaster().args([
            "run",
            "--duration",
            "30",
            "--controller",
            "tdc",
            "--prefix",
            &prefix,
        ]),
    );
    let joints = joint_names();
    let mut emus: Vec<Proc> = joints.iter().map(|j| spawn_emulator(j, &prefix)).collect();
    let victim = 1; // r_knee_pitch
    wait_all_enabled(&prefix, &joints);

    emus[victim].kill();
    let s = poll(Duration::from_secs(5), || {
        status_raw(&prefix)
            .filter(|s| joint_field(s, &joints[victim], "lost").as_deref() == Some("1"))
    })
    .expect("the killed joint is declared lost");
    let s = poll(Duration::from_secs(5), || {
        status_raw(&prefix).filter(|s| {
            joints
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != victim)
                .all(|(_, j)| joint_field(s, j, "cia").as_deref() == Some(QUICK_STOP_ACTIVE))
        })
    })
    .unwrap_or_else(|| panic!("the others quick-stop; status:\n{s}"));
    let lost: u32 = joint_field(&s, &joints[victim], "lost_events")
        .unwrap()
        .parse()
        .unwrap();
    assert!(lost >= 1, "{s}");

    emus[victim] = spawn_emulator(&joints[victim], &prefix);
    let s = poll(Duration::from_secs(10), || {
        status_raw(&prefix).filter(|s| {
            all_enabled(s, &joints)
                && joint_field(s, &joints[victim], "lost").as_deref() == Some("0")
        })
    })
    .expect("the restarted joint and the others return to operation enabled");
    let recovered: u32 = joint_field(&s, &joints[victim], "recoveries")
        .unwrap()
        .parse()
        .unwrap();
    assert!(recovered >= 1, "{s}");

    let st = Command::new(rtmaster_bin())
        .args(["stop", "--prefix", &prefix])
        .output()
        .unwrap();
    assert!(st.status.success());
    let out = daemon.wait_timeout(Duration::from_secs(10));
    let text = String::from_utf8_lossy(&out.stdout);
    // A loaded CI machine may lose a joint for a few cycles on its own: count, don't pin.
    let events = text
        .lines()
        .find(|l| l.starts_with("events: "))
        .unwrap_or_else(|| panic!("{text}"));
    let n: Vec<u64> = events
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|t| t.parse().ok())
        .collect();
    assert!(
        n[0] >= 1 && n[1] >= 1 && n[2] >= 1,
        "lost, recovered and quick-stop events recorded: {events}"
    );
}

/// SIGKILL the daemon: every joint's watchdog turns its torque off; a second daemon is refused while
/// the first runs, and a new daemon starts cleanly on the leftovers once it is gone.
#[test]
fn killed_daemon_trips_every_watchdog_and_a_new_daemon_takes_over() {
    let prefix = unique_prefix("kill_daemon");
    let mut daemon = Proc::spawn(
        "rtmaster",
        rtmaster().args(["run", "--duration", "30", "--prefix", &prefix]),
    );
    let joints = joint_names();
    let mut emus: Vec<Proc> = joints.iter().map(|j| spawn_emulator(j, &prefix)).collect();
    wait_all_enabled(&prefix, &joints);

    let second = rtmaster()
        .args(["run", "--duration", "1", "--prefix", &prefix])
        .output()
        .unwrap();
    assert!(
        !second.status.success(),
        "a second daemon on the same prefix must be refused"
    );
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains("another rtmaster daemon is running")
            && err.contains(&format!("pid {}", daemon.pid())),
        "{err}"
    );

    daemon.kill();
    // Watchdog 100 ms; the emulators say when it fires. Give the (noisy) machine ample time.
    std::thread::sleep(Duration::from_millis(1500));
    let again = rtmaster()
        .args([
            "run",
            "--duration",
            "1",
            "--controller",
            "tdc",
            "--prefix",
            &prefix,
        ])
        .output()
        .unwrap();
    let again_out = String::from_utf8_lossy(&again.stdout).into_owned();
    assert!(
        again.status.success(),
        "new daemon: {again_out}\n{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let control: u64 = again_out
        .split(" control cycles")
        .next()
        .and_then(|h| h.rsplit('(').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(
        control >= 1000,
        "the new daemon ran the whole 1 s trajectory: {again_out}"
    );
    for e in &mut emus {
        e.signal(libc::SIGTERM);
        let out = e.wait_timeout(Duration::from_secs(5));
        let log = String::from_utf8_lossy(&out.stderr);
        assert!(
            log.contains("watchdog expired: torque off"),
            "{}: {log}",
            e.name
        );
        assert!(
            out.status.success(),
            "{} exits cleanly on SIGTERM: {log}",
            e.name
        );
    }
}

/// `launch` knows each emulator's real-time settings (their start-up line): the log records them
/// in a `rtmaster_emulators` metadata record and `inspect` shows them.
#[test]
fn launch_records_every_emulators_rt_settings_in_the_log() {
    let logs = temp_dir("emu_rt");
    let out = Command::new(rtmaster_bin())
        .args(["launch", "--clock", "lockstep", "--duration", "0.5"])
        .args(["--prefix", &unique_prefix("emu_rt")])
        .arg("--log-dir")
        .arg(&logs)
        .output()
        .expect("launch");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let files = mcap_files(&logs);
    assert_eq!(files.len(), 1, "{files:?}");
    let s = inspect_json(files[0].parent().unwrap()).expect("inspect");
    let rt = s["emulator_rt"]
        .as_object()
        .expect("emulator_rt in the summary");
    let mut joints: Vec<&str> = rt.keys().map(String::as_str).collect();
    joints.sort_unstable();
    let mut want = joint_names();
    want.sort_unstable();
    assert_eq!(joints, want, "{s}");
    for (joint, line) in rt {
        let line = line.as_str().unwrap();
        assert!(line.contains("policy="), "{joint}: {line}");
    }
    eprintln!(
        "MEASURED emulator rt in the log: {}",
        rt.values().next().unwrap()
    );
    let _ = std::fs::remove_dir_all(logs);
}
