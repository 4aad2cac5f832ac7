//! Issue 6, a non-finite controller output (`rtmaster run --inject-nan CYCLE:JOINT`, branch rt):
//! fault reaction — torque off for every joint in the very frame, the fault logged with the joint
//! and the value, joints to SAFE-OP, the run ends with an error.

use rtmaster_shared::bus::{AlState, controlword as cw};
use rtmaster_system_tests::*;
use std::process::Command;
use std::time::Duration;

const NAN_AT: u64 = 300; // control cycle
const JOINT: usize = 2; // r_ankle_pitch

#[test]
fn nan_controller_output_turns_torque_off_and_is_logged_with_joint_and_value() {
    let _serial = serial();
    let prefix = unique_prefix("rel_nan");
    let logs = temp_dir("rel_nan");
    let mon = BusMonitor::start(&prefix);
    let mut d = Watched::spawn(
        "rtmaster",
        Command::new(rtmaster_bin())
            .args([
                "run",
                "--duration",
                "3",
                "--controller",
                "tdc",
                "--prefix",
                &prefix,
                "--inject-nan",
                &format!("{NAN_AT}:{JOINT}"),
            ])
            .arg("--log-dir")
            .arg(&logs),
    );
    let _emus: Vec<Watched> = joint_names()
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    let (st, out) = d.wait_timeout(Duration::from_secs(30));
    let err = d.stderr_text();
    assert!(
        !err.contains("unexpected argument"),
        "--inject-nan missing: {err}"
    );
    assert!(
        !st.success(),
        "a controller fault ends the run with an error: {out}\n{err}"
    );
    let text = format!("{out}\n{err}");
    let fault = text
        .lines()
        .find(|l| l.contains("controller fault:"))
        .unwrap_or_else(|| panic!("fault reported: {text}"));
    assert!(
        fault.contains(&format!("joint {JOINT}")) && fault.contains("NaN"),
        "{fault}"
    );
    let (k0, before_on, after, last_req) = mon.with(|log| {
        let k0 = log
            .frames
            .iter()
            .filter(|(_, _, f)| {
                f.joints
                    .iter()
                    .any(|x| x.controlword == cw::ENABLE_OPERATION_CMD)
            })
            .map(|(_, _, f)| f.header.cycle)
            .min()
            .expect("control started");
        let nan_k = k0 + NAN_AT;
        let before_on = log
            .frames
            .iter()
            .filter(|(_, _, f)| f.header.cycle + 50 >= nan_k && f.header.cycle < nan_k)
            .any(|(_, _, f)| f.joints.iter().any(|x| x.target_torque_inc != 0));
        // Every frame from the NaN cycle on: no torque, no "enable operation", for every joint.
        let after: Vec<(u64, i32, u16)> = log
            .frames
            .iter()
            .filter(|(_, _, f)| f.header.cycle >= nan_k)
            .flat_map(|(_, _, f)| {
                f.joints
                    .iter()
                    .map(move |x| (f.header.cycle, x.target_torque_inc, x.controlword))
            })
            .collect();
        let last = log
            .frames
            .iter()
            .map(|(_, _, f)| f.header.cycle)
            .max()
            .unwrap();
        let last_req: Vec<u8> = log
            .frames
            .iter()
            .filter(|(_, _, f)| f.header.cycle == last)
            .flat_map(|(_, _, f)| f.joints.iter().map(|x| x.requested_al_state & 0x0F))
            .collect();
        (k0, before_on, after, last_req)
    });
    let first_after = after.iter().map(|a| a.0).min();
    eprintln!(
        "MEASURED NaN at control cycle {NAN_AT} (bus cycle {}): {fault}; {} slots seen from then on, first frame seen {first_after:?}, all torque 0 and not enabled: {}; last frame requests AL {last_req:?}",
        k0 + NAN_AT,
        after.len(),
        after
            .iter()
            .all(|a| a.1 == 0 && a.2 != cw::ENABLE_OPERATION_CMD)
    );
    assert!(before_on, "torque was on just before the fault");
    assert!(!after.is_empty(), "frames after the fault were seen");
    for (k, t, c) in &after {
        assert_eq!(*t, 0, "torque on in frame {k}");
        assert_ne!(*c, cw::ENABLE_OPERATION_CMD, "still enabled in frame {k}");
    }
    assert!(
        last_req.iter().all(|&a| a == AlState::SafeOp as u8),
        "{last_req:?}"
    );
    // The MCAP log is finished and carries the fault with the joint and the value.
    let files = mcap_files(&logs);
    assert!(!files.is_empty(), "an MCAP log under {}", logs.display());
    let s = inspect_json(files[0].parent().unwrap()).unwrap();
    assert_eq!(s["complete"], true, "{s}");
    let ev = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["kind"] == "ControllerFault")
        .unwrap_or_else(|| panic!("fault event in the log: {s}"))
        .clone();
    eprintln!("MEASURED NaN log event: {ev}");
    let t = ev["text"].as_str().unwrap();
    assert!(
        t.contains(&joint_names()[JOINT]) && t.contains("NaN"),
        "{ev}"
    );
    let _ = std::fs::remove_dir_all(logs);
}
