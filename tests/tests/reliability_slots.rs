//! Issue 13.1, "a slot has one owner": a second emulator for a joint that is served is refused
//! naming the owner's pid, a dead owner's claim is taken over, and an emulator whose configuration
//! would put it on another slot is refused by the master's identity check, naming the field.

use rtmaster_shared::bus::{AlState, Cia402State, JointReply};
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
    wait_all_enabled(&prefix, &joints);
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
    assert!(all_enabled(&s, &joints), "nobody disturbed: {s}");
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
        poll_all_enabled(&prefix, &joints).is_some(),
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

/// The `event: cycle=… kind=K joint=J value=… value2=…` lines `launch` prints, as (cycle, joint,
/// value, value2).
fn launch_events(stdout: &str, kind: &str) -> Vec<(u64, String, f64, f64)> {
    stdout
        .lines()
        .filter(|l| l.contains(&format!(" kind={kind} ")))
        .map(|l| {
            let kv = |k: &str| {
                l.split_whitespace()
                    .find_map(|t| t.strip_prefix(k))
                    .unwrap_or_else(|| panic!("{k} in {l}"))
                    .to_string()
            };
            let num = |k: &str| {
                kv(k)
                    .parse::<f64>()
                    .unwrap_or_else(|_| panic!("{k} in {l}"))
            };
            (
                num("cycle=") as u64,
                kv("joint="),
                num("value="),
                num("value2="),
            )
        })
        .collect()
}

/// Issue 13.1, the master's side: another process answers for a slot in the middle of control
/// (injected: from bus cycle C the knee's emulator answers as a new process would, with a new
/// instance id and the drive and leg from power-on, with no gap). The master treats it as a loss
/// (JointLost with value2 = 1, the others quick-stop), commands the slot to INIT, re-checks its
/// identity at PRE-OP and lets it re-enter only once it is in OP and operation enabled again.
#[test]
fn another_instance_behind_a_slot_is_a_loss_and_rejoins_only_after_the_walk() {
    let _serial = serial();
    let prefix = unique_prefix("rel_instance");
    let dir = temp_dir("rel_instance");
    let joints = joint_names();
    let knee = 1usize; // r_knee_pitch
    let at: u64 = 4000; // bus cycle: well after control began (start-up takes ≈ 0.3–1.5 s here)
    let mon = BusMonitor::start(&prefix);
    let t0 = std::time::Instant::now();
    let out = rtmaster()
        .args(["launch", "--duration", "6", "--controller", "tdc"])
        .args(["--prefix", &prefix, "--log-dir"])
        .arg(dir.join("runs"))
        .arg("--inject-restart")
        .arg(format!("{}:{at}", joints[knee]))
        .output()
        .expect("launch");
    let launch_s = t0.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let lost = launch_events(&stdout, "JointLost");
    let quick = launch_events(&stdout, "QuickStop");
    let knee_lost: Vec<_> = lost.iter().filter(|e| e.1 == knee.to_string()).collect();
    assert!(
        stderr.contains("injected restart at cycle"),
        "the injection fired: {stderr}"
    );
    assert_eq!(
        knee_lost.len(),
        1,
        "one JointLost for the knee: {lost:?}\n{stdout}\n{stderr}"
    );
    let (lost_at, _, _, why) = *knee_lost[0];
    assert_eq!(why, 1.0, "value2 = 1: another instance: {stdout}");
    assert!(
        (at..at + 5).contains(&lost_at),
        "noticed at the first reply of the new instance (≥ {at}): {lost_at}"
    );
    // A quick stop is only ordered in control: the change came while torque acted.
    assert!(
        quick
            .iter()
            .any(|q| q.0 == lost_at && q.1 == knee.to_string()),
        "the others quick-stop at once: {quick:?}"
    );
    assert_eq!(
        out.status.code(),
        Some(5),
        "completed, control interrupted: {stderr}"
    );
    // What the bus carried for the knee after the change: INIT first (commanded), then the walk
    // back to OP and operation enabled, all under the new instance id.
    let (old_id, new_id, walk) = mon.with(|log| {
        let knee_replies: Vec<&JointReply> = log
            .replies
            .iter()
            .filter(|(_, j, _)| *j == knee)
            .map(|(_, _, r)| r)
            .collect();
        let old = knee_replies.first().map(|r| r.instance_id).unwrap_or(0);
        let new = knee_replies
            .iter()
            .find(|r| r.instance_id != old)
            .map(|r| r.instance_id)
            .unwrap_or(0);
        let walk: Vec<(u64, Option<AlState>, Cia402State)> = knee_replies
            .iter()
            .filter(|r| r.instance_id == new)
            .map(|r| {
                (
                    r.tx.cycle,
                    AlState::from_u8(r.tx.al_state),
                    Cia402State::from_statusword(r.tx.statusword),
                )
            })
            .collect();
        (old, new, walk)
    });
    assert!(
        old_id != 0 && new_id != 0 && old_id != new_id,
        "two instances: {old_id:x} {new_id:x}"
    );
    let first_op = walk
        .iter()
        .find(|w| w.1 == Some(AlState::Op))
        .unwrap_or_else(|| {
            panic!(
                "the new instance reached OP: {:?}",
                &walk[..walk.len().min(40)]
            )
        });
    let enabled = walk
        .iter()
        .find(|w| w.2 == Cia402State::OperationEnabled)
        .unwrap_or_else(|| panic!("the new instance was enabled again: {walk:?}"));
    let preop = walk.iter().find(|w| w.1 == Some(AlState::PreOp));
    // INIT (with the error flag: the newcomer was asked for OP, an invalid transition for it,
    // reported as a DriveFault and acknowledged on the way).
    assert_eq!(
        walk[0].1,
        Some(AlState::Init),
        "it starts in INIT: {:?}",
        &walk[..4]
    );
    assert!(
        preop.is_some_and(|p| p.0 < first_op.0) && first_op.0 <= enabled.0,
        "INIT → PRE-OP (identity) → OP → enabled: {:?}",
        &walk[..walk.len().min(60)]
    );
    // The frames to the knee: INIT requested for the new instance until it said INIT, torque only
    // once enabled again.
    let torque_before_enabled = mon.with(|log| {
        log.frames.iter().any(|(_, leg, f)| {
            *leg == 0
                && f.header.cycle > lost_at
                && f.header.cycle < enabled.0
                && f.joints[knee].target_torque_inc != 0
        })
    });
    assert!(
        !torque_before_enabled,
        "no torque to the slot before it is operation enabled again"
    );
    eprintln!(
        "MEASURED instance change (launch {launch_s:.1} s): injected at bus cycle {at}, JointLost (value2 = 1) at {lost_at}, \
         new instance {new_id:x} (was {old_id:x}): PRE-OP at {}, OP at {}, enabled at {} (+{} cycles)",
        preop.map_or(0, |p| p.0),
        first_op.0,
        enabled.0,
        enabled.0 - lost_at
    );
    let _ = std::fs::remove_dir_all(dir);
}
