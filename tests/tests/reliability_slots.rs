//! Issue 13.1, "a slot has one owner": a second emulator for a joint that is served is refused
//! naming the owner's pid, a dead owner's claim is taken over, and an emulator whose configuration
//! would put it on another slot is refused by the master's identity check, naming the field.

use rtmaster_shared::bus::Cia402State;
use rtmaster_system_tests::*;
use std::collections::BTreeSet;
use std::time::Duration;

fn daemon(prefix: &str, seconds: &str, log_dir: &std::path::Path) -> Watched {
    let mut cmd = rtmaster();
    cmd.args(["run", "--duration", seconds, "--controller", "tdc"])
        .args(["--prefix", prefix, "--log-dir"])
        .arg(log_dir);
    Watched::spawn("rtmaster", &mut cmd)
}

fn all_enabled(prefix: &str, joints: &[String]) -> bool {
    status_raw(prefix).is_some_and(|s| {
        joints
            .iter()
            .all(|j| joint_field(&s, j, "cia").as_deref() == Some("4"))
    })
}

/// The instance ids the bus carried in `joint`'s replies, in order of first appearance.
fn instances(mon: &BusMonitor, joint: usize) -> Vec<u64> {
    mon.with(|log| {
        let mut seen = Vec::new();
        for (_, j, r) in &log.replies {
            if *j == joint && !seen.contains(&r.instance_id) {
                seen.push(r.instance_id);
            }
        }
        seen
    })
}

#[test]
fn second_emulator_for_a_served_slot_is_refused_and_a_dead_owners_slot_is_taken_over() {
    let _serial = serial();
    let prefix = unique_prefix("rel_slot");
    let dir = temp_dir("rel_slot");
    let joints = joint_names();
    let knee = 1usize; // r_knee_pitch
    let mon = BusMonitor::start(&prefix);
    let mut d = daemon(&prefix, "30", &dir);
    let mut emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    assert!(
        poll(Duration::from_secs(20), || all_enabled(&prefix, &joints)
            .then_some(()))
        .is_some(),
        "every joint enabled: {:?}",
        status_raw(&prefix)
    );
    let owner = emus[knee].pid();

    // The seventh process, for a joint that is served: refused before it touches the bus.
    let mut intruder = spawn_emulator_watched(&joints[knee], &prefix, None);
    let (st, _) = intruder.wait_timeout(Duration::from_secs(10));
    let err = intruder.stderr_text();
    assert!(!st.success(), "a second owner must be refused: {err}");
    assert!(
        err.contains(&format!("pid {owner}")) && err.contains(&joints[knee]),
        "the refusal names the joint and the owner's pid: {err}"
    );
    assert!(!err.contains(": ready"), "it never joined: {err}");
    std::thread::sleep(Duration::from_millis(300));
    let s = status_raw(&prefix).expect("daemon still answers");
    assert!(all_enabled(&prefix, &joints), "nobody disturbed: {s}");
    let before = instances(&mon, knee);
    assert_eq!(
        before.len(),
        1,
        "one process answered for the knee: {before:x?}"
    );

    // The owner dies without any clean-up: the next start takes the slot over.
    emus[knee].signal(libc::SIGKILL);
    let _ = emus[knee].wait_timeout(Duration::from_secs(5));
    emus[knee] = spawn_emulator_watched(&joints[knee], &prefix, None);
    let ready = poll(Duration::from_secs(10), || emus[knee].line_with(": ready"));
    assert!(
        ready.is_some(),
        "a dead owner's claim is taken over: {}",
        emus[knee].stderr_text()
    );
    assert!(
        poll(Duration::from_secs(20), || all_enabled(&prefix, &joints)
            .then_some(()))
        .is_some(),
        "the new owner is walked to operation enabled: {:?}",
        status_raw(&prefix)
    );
    let after = instances(&mon, knee);
    let distinct: BTreeSet<u64> = after.iter().copied().collect();
    eprintln!(
        "MEASURED slot claim: intruder refused ({}); instance ids on the bus for {}: {after:x?}",
        err.lines().last().unwrap_or(""),
        joints[knee]
    );
    assert!(
        after.len() == 2 && distinct.len() == 2 && !distinct.contains(&0),
        "the restarted process answers with a new, non-zero instance id: {after:x?}"
    );
    let _ = rtmaster().args(["stop", "--prefix", &prefix]).output();
    let (st, _) = d.wait_timeout(Duration::from_secs(10));
    assert_eq!(
        st.code(),
        Some(3),
        "stopped on request: {}",
        d.stderr_text()
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// Issue 13.2's case: `l_hip_pitch`'s emulator reads a configuration whose left leg lists
/// l_knee, l_hip, l_ankle, so it would apply l_knee's torque to slot 1. The master refuses it at
/// PRE-OP naming the joint and `slot_in_leg`; no joint ever gets torque.
#[test]
fn emulator_with_another_leg_layout_is_refused_naming_the_slot() {
    let _serial = serial();
    let prefix = unique_prefix("rel_layout");
    let dir = temp_dir("rel_layout");
    let other = config_with(
        &dir,
        "swapped.toml",
        &[(
            r#"joints = ["l_hip_pitch", "l_knee_pitch", "l_ankle_pitch"]"#,
            r#"joints = ["l_knee_pitch", "l_hip_pitch", "l_ankle_pitch"]"#,
        )],
    );
    let joints = joint_names();
    let victim = 3usize; // l_hip_pitch
    let mon = BusMonitor::start(&prefix);
    let mut d = daemon(&prefix, "5", &dir);
    let emus: Vec<Watched> = joints
        .iter()
        .enumerate()
        .map(|(i, j)| spawn_emulator_watched(j, &prefix, (i == victim).then_some(other.as_path())))
        .collect();
    let (st, _) = d.wait_timeout(Duration::from_secs(30));
    let err = d.stderr_text();
    assert!(
        !st.success(),
        "a joint on another slot must stop the run: {err}"
    );
    let refusal = err
        .lines()
        .find(|l| l.contains("refusing joint"))
        .unwrap_or_else(|| panic!("a refusal line: {err}"))
        .to_string();
    assert!(
        refusal.contains("l_hip_pitch")
            && refusal.contains("slot_in_leg")
            && refusal.contains("is 1 on the device but 0 in the configuration"),
        "names the joint, the field and both slots: {refusal}"
    );
    let victim_ready = emus[victim].line_with(": ready").map(|(_, l)| l);
    let enabled = mon.with(|log| {
        log.replies.iter().any(|(_, _, r)| {
            Cia402State::from_statusword(r.tx.statusword) == Cia402State::OperationEnabled
        })
    });
    eprintln!("MEASURED other layout: {refusal}; the emulator said {victim_ready:?}");
    assert!(!enabled, "no joint was ever in operation enabled");
    let _ = std::fs::remove_dir_all(dir);
}
