//! Issue 6, joint faults: a joint killed, a joint frozen, a joint whose identity does not match.
//! Each test runs `rtmaster run` and one emulator per joint on its own prefix, watches the bus
//! passively (an extra subscriber on every frame and reply) and measures in cycles.

use rtmaster_shared::bus::{AlState, Cia402State, controlword as cw};
use rtmaster_system_tests::*;
use std::process::Command;
use std::time::Duration;

/// bus.lost_after_silence_ms (50) of the default configuration, in 1-ms periods.
const LOST_AFTER: u64 = 50;

fn daemon(prefix: &str, seconds: &str, config: Option<&std::path::Path>) -> Watched {
    let mut cmd = rtmaster();
    cmd.args([
        "run",
        "--duration",
        seconds,
        "--controller",
        "tdc",
        "--prefix",
        prefix,
    ]);
    if let Some(c) = config {
        cmd.arg("--config").arg(c);
    }
    Watched::spawn("rtmaster", &mut cmd)
}

fn stop_daemon(prefix: &str, d: &mut Watched) -> String {
    let _ = Command::new(rtmaster_bin())
        .args(["stop", "--prefix", prefix])
        .output();
    let (_, out) = d.wait_timeout(Duration::from_secs(10));
    out
}

/// SIGKILL r_knee_pitch mid-run. Measured on the bus: the cycle of its last reply (L) and the first
/// frame that commands the others to quick stop (Q): the master declared it lost after Q − (L+1)
/// cycles without an answer. Then restart it: everyone returns to operation enabled.
#[test]
fn sigkilled_joint_is_lost_within_the_limit_others_quick_stop_and_it_rejoins() {
    let _serial = serial();
    let prefix = unique_prefix("rel_kill");
    let joints = joint_names();
    let mon = BusMonitor::start(&prefix);
    let mut d = daemon(&prefix, "30", None);
    let mut emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    wait_all_enabled(&prefix, &joints);
    assert!(
        mon.wait_ready(Duration::from_secs(10)),
        "the bus monitor opened every service"
    );
    let victim = 1usize; // r_knee_pitch: leg 0, slot 1
    let missed_before = wkc_counts(&status_table(&prefix).unwrap()).unwrap()[3];
    emus[victim].signal(libc::SIGKILL);
    let _ = emus[victim].wait_timeout(Duration::from_secs(5));
    let s = poll(Duration::from_secs(5), || {
        status_raw(&prefix)
            .filter(|s| joint_field(s, &joints[victim], "lost").as_deref() == Some("1"))
    })
    .expect("the killed joint is declared lost");
    poll(Duration::from_secs(5), || {
        status_raw(&prefix).filter(|s| {
            joints
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != victim)
                .all(|(_, j)| joint_field(s, j, "cia").as_deref() == Some("5"))
        })
    })
    .unwrap_or_else(|| panic!("the others quick-stop: {s}"));
    let missed_after = wkc_counts(&status_table(&prefix).unwrap()).unwrap()[3];
    let (last_reply, quick_stop_frame) = mon.with(|log| {
        let l = log
            .replies
            .iter()
            .filter(|(_, j, _)| *j == victim)
            .map(|(_, _, r)| r.tx.cycle)
            .max()
            .expect("replies of the victim were seen");
        let q = log
            .frames
            .iter()
            .filter(|(_, _, f)| f.header.cycle > l)
            // slot 0 of either leg (r_hip_pitch, l_hip_pitch), never the victim, commanded to quick stop
            .filter(|(_, _, f)| f.joints[0].controlword == cw::QUICK_STOP)
            .map(|(_, _, f)| f.header.cycle)
            .min()
            .expect("a quick-stop frame was seen");
        (l, q)
    });
    let detection = quick_stop_frame - (last_reply + 1);
    let skipped = missed_after - missed_before;
    // The monitor may miss frames on a busy machine (its buffer holds 2): the figure is exact only
    // if it saw the frame just before the quick-stop one.
    let exact = mon.with(|log| {
        log.frames
            .iter()
            .any(|(_, _, f)| f.header.cycle + 1 == quick_stop_frame)
    });
    eprintln!(
        "MEASURED kill: last reply to frame {last_reply}, quick stop in frame {quick_stop_frame}: lost after {detection} cycles without an answer (limit {LOST_AFTER}; master skipped {skipped} deadlines meanwhile)"
    );
    assert!(
        detection >= LOST_AFTER,
        "declared lost before {LOST_AFTER} misses: {detection}"
    );
    if exact {
        assert!(
            detection <= LOST_AFTER + skipped,
            "detection {detection} cycles, limit {LOST_AFTER}, skipped deadlines {skipped}"
        );
    } else {
        eprintln!(
            "(monitor missed frame {}: {detection} is an upper bound)",
            quick_stop_frame - 1
        );
    }

    emus[victim] = spawn_emulator_watched(&joints[victim], &prefix, None);
    let s = poll(Duration::from_secs(15), || {
        status_raw(&prefix).filter(|s| {
            all_enabled(s, &joints)
                && joint_field(s, &joints[victim], "lost").as_deref() == Some("0")
        })
    })
    .expect("the restarted joint rejoins and everyone is enabled again");
    let rec: u64 = joint_field(&s, &joints[victim], "recoveries")
        .unwrap()
        .parse()
        .unwrap();
    assert!(rec >= 1, "{s}");
    let rejoin = mon.with(|log| {
        let first_new = log
            .replies
            .iter()
            .filter(|(_, j, r)| *j == victim && r.tx.cycle > quick_stop_frame)
            .map(|(_, _, r)| r.tx.cycle)
            .min()?;
        let enabled = log
            .frames
            .iter()
            .filter(|(_, leg, f)| {
                *leg == 0
                    && f.header.cycle > first_new
                    && f.joints
                        .iter()
                        .all(|x| x.controlword == cw::ENABLE_OPERATION_CMD)
                    && f.joints[1].target_torque_inc != 0
            })
            .map(|(_, _, f)| f.header.cycle)
            .min()?;
        Some((first_new, enabled))
    });
    if let Some((a, b)) = rejoin {
        eprintln!(
            "MEASURED rejoin: first reply of the restarted joint to frame {a}; torque commanded to it again in frame {b} ({} cycles)",
            b - a
        );
    }
    let out = stop_daemon(&prefix, &mut d);
    let ev = out
        .lines()
        .find(|l| l.starts_with("events: "))
        .unwrap_or_default();
    eprintln!("daemon: {ev}");
    assert!(
        ev.contains("joint lost") && !ev.starts_with("events: 0 joint lost"),
        "{out}"
    );
}

fn freeze_and_measure(
    prefix: &str,
    config: Option<&std::path::Path>,
) -> (Watched, [u64; 4], [u64; 4], String, u64) {
    let joints = joint_names();
    let mon = BusMonitor::start(prefix);
    let mut d = daemon(prefix, "30", config);
    let emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, prefix, config))
        .collect();
    wait_all_enabled(prefix, &joints);
    let before = wkc_counts(&status_table(prefix).unwrap()).unwrap();
    let victim = 4usize; // l_knee_pitch
    emus[victim].signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(200));
    emus[victim].signal(libc::SIGCONT);
    // Back to normal: the frozen joint answers again and everybody is enabled.
    let s = poll(Duration::from_secs(15), || {
        status_raw(prefix).filter(|s| {
            all_enabled(s, &joints)
                && joint_field(s, &joints[victim], "lost").as_deref() == Some("0")
        })
    })
    .expect("after SIGCONT every joint is enabled again");
    std::thread::sleep(Duration::from_millis(100));
    let after = wkc_counts(&status_table(prefix).unwrap()).unwrap();
    let gap = mon.with(|log| {
        let mut cycles: Vec<u64> = log
            .replies
            .iter()
            .filter(|(_, j, _)| *j == victim)
            .map(|(_, _, r)| r.tx.cycle)
            .collect();
        cycles.sort_unstable();
        cycles.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0)
    });
    assert!(d_alive(&mut d), "the daemon survived the freeze");
    drop(emus);
    (d, before, after, s, gap)
}

fn d_alive(d: &mut Watched) -> bool {
    // SAFETY: signal 0 only checks existence of our child.
    unsafe { libc::kill(d.pid(), 0) == 0 }
}

/// SIGSTOP a joint for 200 ms (default limit: lost after 3 missed cycles): INCOMPLETE cycles are
/// counted, it is lost and recovered, no crash.
#[test]
fn frozen_joint_beyond_the_limit_is_lost_then_recovered() {
    let _serial = serial();
    let prefix = unique_prefix("rel_freeze");
    let (mut d, before, after, s, gap) = freeze_and_measure(&prefix, None);
    let incomplete = after[1] - before[1];
    let lost: u64 = joint_field(&s, "l_knee_pitch", "lost_events")
        .unwrap()
        .parse()
        .unwrap();
    let rec: u64 = joint_field(&s, "l_knee_pitch", "recoveries")
        .unwrap()
        .parse()
        .unwrap();
    eprintln!(
        "MEASURED freeze 200 ms, budget 50 ms: {incomplete} INCOMPLETE cycles, longest reply gap {gap} cycles, lost {lost}×, recovered {rec}×"
    );
    assert!(incomplete >= LOST_AFTER, "{before:?} → {after:?}");
    // The passive monitor holds 2 samples per port and can miss a stretch on a busy machine; the
    // daemon's own counts above and below are the judged figures.
    if gap <= LOST_AFTER {
        eprintln!(
            "(the monitor missed the freeze: gap {gap} cycles; the daemon counted {incomplete})"
        );
    }
    assert!(lost >= 1 && rec >= 1, "{s}");
    let out = stop_daemon(&prefix, &mut d);
    assert!(out.contains("events:"), "{out}");
}

/// The same freeze with `bus.lost_after_silence_ms = 1000` (and a drive watchdog as patient):
/// counted as INCOMPLETE, never lost.
#[test]
fn frozen_joint_within_the_limit_is_counted_not_lost() {
    let _serial = serial();
    let prefix = unique_prefix("rel_freeze_ok");
    let dir = temp_dir("rel_freeze_ok");
    let cfg = config_with(
        &dir,
        "patient.toml",
        &[
            ("lost_after_silence_ms = 50", "lost_after_silence_ms = 1000"),
            ("watchdog_ms = 100", "watchdog_ms = 1000"),
        ],
    );
    let (mut d, before, after, s, gap) = freeze_and_measure(&prefix, Some(&cfg));
    let incomplete = after[1] - before[1];
    let lost: u64 = joint_field(&s, "l_knee_pitch", "lost_events")
        .unwrap()
        .parse()
        .unwrap();
    eprintln!(
        "MEASURED freeze 200 ms, budget 1000 ms: {incomplete} INCOMPLETE cycles, longest reply gap {gap} cycles, lost {lost}×"
    );
    assert!(incomplete >= LOST_AFTER, "{before:?} → {after:?}");
    assert_eq!(lost, 0, "{s}");
    let out = stop_daemon(&prefix, &mut d);
    assert!(out.contains("events: 0 joint lost"), "{out}");
    let _ = std::fs::remove_dir_all(dir);
}

/// One emulator configured with a different drive parameter: the daemon refuses it at PRE-OP naming
/// the joint and the field, exits non-zero, and no joint ever has its torque enabled.
fn identity_mismatch(field: &str, edit: (&str, &str)) {
    let prefix = unique_prefix(&format!("rel_id_{field}"));
    let dir = temp_dir(&format!("rel_id_{field}"));
    let other = config_with(&dir, "other.toml", &[edit]);
    let joints = joint_names();
    let mon = BusMonitor::start(&prefix);
    let mut d = daemon(&prefix, "5", None);
    let victim = 2usize; // r_ankle_pitch
    let _emus: Vec<Watched> = joints
        .iter()
        .enumerate()
        .map(|(i, j)| spawn_emulator_watched(j, &prefix, (i == victim).then_some(other.as_path())))
        .collect();
    let (st, _) = d.wait_timeout(Duration::from_secs(30));
    let err = d.stderr_text();
    assert!(
        !st.success(),
        "a mismatching joint must stop the run: {err}"
    );
    assert!(
        err.contains(&joints[victim]) && err.contains(field),
        "the refusal names the joint and {field}: {err}"
    );
    let (enabled, max_al) = mon.with(|log| {
        let enabled = log.replies.iter().any(|(_, _, r)| {
            Cia402State::from_statusword(r.tx.statusword) == Cia402State::OperationEnabled
        });
        let mut max_al = vec![0u8; joints.len()];
        for (_, j, r) in &log.replies {
            max_al[*j] = max_al[*j].max(r.tx.al_state & 0x0F);
        }
        (enabled, max_al)
    });
    let victim_al = AlState::from_u8(max_al[victim]).map_or("none", |a| a.as_str());
    let others_in_op = (0..joints.len())
        .filter(|&i| i != victim && max_al[i] == AlState::Op as u8)
        .count();
    eprintln!(
        "MEASURED identity {field}: refused; victim reached AL {victim_al}; {others_in_op} of the other {} joints reached AL OP",
        joints.len() - 1
    );
    assert!(!enabled, "no joint was ever in operation enabled");
    assert_eq!(
        others_in_op, 0,
        "no other joint is started into OP: {max_al:?}"
    );
    assert!(
        max_al[victim] < AlState::SafeOp as u8,
        "the mismatching joint stays below SAFE-OP: {max_al:?}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn joint_with_other_gear_ratio_is_refused_at_preop() {
    let _serial = serial();
    identity_mismatch("gear_ratio", ("gear_ratio = 100.0", "gear_ratio = 50.0"));
}

#[test]
fn joint_with_other_encoder_bits_is_refused_at_preop() {
    let _serial = serial();
    identity_mismatch("encoder_bits", ("encoder_bits = 13", "encoder_bits = 14"));
}

/// The same kill, measured from the MCAP log: the victim's last logged reply (reply_ok), the
/// JointLost event, the cycles with a miss in between, the others' quick stop and the rejoin —
/// and no cycle missing from the log.
#[test]
fn sigkilled_joint_measured_from_the_log() {
    let _serial = serial();
    let prefix = unique_prefix("rel_kill_log");
    let logs = temp_dir("rel_kill_log");
    let joints = joint_names();
    let mut d = Watched::spawn(
        "rtmaster",
        Command::new(rtmaster_bin())
            .args([
                "run",
                "--duration",
                "30",
                "--controller",
                "tdc",
                "--prefix",
                &prefix,
            ])
            .arg("--log-dir")
            .arg(&logs),
    );
    let mut emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    wait_all_enabled(&prefix, &joints);
    std::thread::sleep(Duration::from_millis(300));
    let victim = 1usize;
    // Cycle number before the kill (status and log count the same bus cycles): a loss the busy
    // machine caused earlier is not this one.
    let before_kill: u64 = status_raw(&prefix)
        .and_then(|s| {
            s.split("cycle=")
                .nth(1)?
                .split_whitespace()
                .next()?
                .parse()
                .ok()
        })
        .unwrap();
    emus[victim].signal(libc::SIGKILL);
    let _ = emus[victim].wait_timeout(Duration::from_secs(5));
    poll(Duration::from_secs(5), || {
        status_raw(&prefix)
            .filter(|s| joint_field(s, &joints[victim], "lost").as_deref() == Some("1"))
    })
    .expect("lost");
    std::thread::sleep(Duration::from_millis(200));
    emus[victim] = spawn_emulator_watched(&joints[victim], &prefix, None);
    poll(Duration::from_secs(15), || {
        status_raw(&prefix).filter(|s| {
            all_enabled(s, &joints)
                && joint_field(s, &joints[victim], "lost").as_deref() == Some("0")
        })
    })
    .expect("rejoined");
    std::thread::sleep(Duration::from_millis(200));
    stop_daemon(&prefix, &mut d);
    let session = mcap_files(&logs)
        .first()
        .and_then(|f| f.parent().map(|p| p.to_path_buf()))
        .expect("an MCAP session was written");
    let s = inspect_json(&session).unwrap();
    assert_eq!(s["complete"], true, "{s}");
    let events = s["events"].as_array().unwrap();
    let ev_cycle = |kind: &str| {
        events
            .iter()
            .filter(|e| e["cycle"].as_u64().is_some_and(|c| c >= before_kill))
            .find(|e| {
                e["kind"] == kind
                    && e["text"]
                        .as_str()
                        .is_some_and(|t| kind == "QuickStop" || t.contains(&joints[victim]))
            })
            .and_then(|e| e["cycle"].as_u64())
            .unwrap_or_else(|| panic!("{kind} event for {}: {events:?}", joints[victim]))
    };
    let (lost_at, qs_at, rec_at) = (
        ev_cycle("JointLost"),
        ev_cycle("QuickStop"),
        ev_cycle("JointRecovered"),
    );
    let (h, rows) = inspect_csv(&session, "/rtmaster/controller_state").unwrap();
    let col = |name: &str| {
        h.iter()
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("{name} in {h:?}"))
    };
    let (c_cycle, c_ok, c_miss) = (
        col("cycle"),
        col(&format!("reply_ok[{victim}]")),
        col(&format!("consecutive_misses[{victim}]")),
    );
    let c_sw: Vec<usize> = (0..joints.len())
        .map(|j| col(&format!("statusword[{j}]")))
        .collect();
    let num = |r: &Vec<String>, c: usize| r[c].parse::<f64>().unwrap() as u64;
    let last_ok = rows
        .iter()
        .filter(|r| num(r, c_cycle) < lost_at && num(r, c_ok) == 1)
        .map(|r| num(r, c_cycle))
        .max()
        .expect("the victim answered before the kill");
    let misses_between = rows
        .iter()
        .filter(|r| num(r, c_cycle) > last_ok && num(r, c_cycle) <= lost_at && num(r, c_ok) == 0)
        .count() as u64;
    let at_lost = rows
        .iter()
        .find(|r| num(r, c_cycle) == lost_at)
        .expect("the lost cycle is logged");
    let all_qs = rows
        .iter()
        .filter(|r| num(r, c_cycle) >= lost_at)
        .find(|r| {
            (0..joints.len()).filter(|&j| j != victim).all(|j| {
                Cia402State::from_statusword(num(r, c_sw[j]) as u16) == Cia402State::QuickStopActive
            })
        })
        .map(|r| num(r, c_cycle))
        .expect("the others reach quick stop active");
    let first_back = rows
        .iter()
        .filter(|r| num(r, c_cycle) > lost_at && num(r, c_ok) == 1)
        .map(|r| num(r, c_cycle))
        .min()
        .expect("the victim answers again");
    let enabled_again = rows
        .iter()
        .filter(|r| num(r, c_cycle) >= first_back)
        .find(|r| {
            (0..joints.len()).all(|j| {
                Cia402State::from_statusword(num(r, c_sw[j]) as u16)
                    == Cia402State::OperationEnabled
            })
        })
        .map(|r| num(r, c_cycle))
        .expect("everyone enabled again");
    eprintln!(
        "MEASURED kill (log): last reply_ok at cycle {last_ok}, JointLost at {lost_at} ({misses_between} logged cycles with a miss, consecutive_misses {}), QuickStop event at {qs_at}, others quick-stop-active (statusword) at {all_qs} (+{}), victim answers again at {first_back}, JointRecovered at {rec_at}, all enabled at {enabled_again} (+{} after its first answer); log: {} cycles, {} missing = {} skipped deadlines, {} drops",
        at_lost[c_miss],
        all_qs - lost_at,
        enabled_again - first_back,
        s["cycles_logged"],
        s["cycles_missing"],
        s["missed_deadlines_total"],
        s["log_drops_total"]
    );
    // Silence is time: LOST_AFTER periods, of which the master may have skipped some itself.
    let skipped = s["missed_deadlines_total"].as_u64().unwrap_or(0);
    assert!(
        misses_between <= LOST_AFTER && misses_between + skipped >= LOST_AFTER,
        "lost after {misses_between} logged misses ({skipped} deadlines skipped), budget {LOST_AFTER}"
    );
    assert!(num(at_lost, c_miss) <= LOST_AFTER);
    assert_eq!(
        qs_at, lost_at,
        "quick stop commanded in the cycle the loss was detected"
    );
    assert!(rec_at >= first_back);
    // Gaps in the cycle numbers are exactly the deadlines the master skipped (announced by its
    // DeadlineMissed events); no record was dropped.
    assert_eq!(
        s["cycles_missing"], s["missed_deadlines_total"],
        "no cycle missing from the log: {s}"
    );
    assert_eq!(s["log_drops_total"], 0, "{s}");
    let _ = std::fs::remove_dir_all(logs);
}
