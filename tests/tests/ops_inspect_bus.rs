//! Issue 15 parts 3 and 5, issue 16 part 5: what is on the bus and in what state, from a running
//! daemon (`status --json`, `slaves --json`, `pdo --json`, `gains --json`), from a configuration
//! alone (`slaves --config`), a joint never started shown as "not seen", every human line within
//! 80 columns, and `status --watch` ending when the daemon does.

use rtmaster_system_tests::*;
use std::process::Command;
use std::time::Duration;

/// `rtmaster run` logging into a temporary folder (removed when the returned guard drops).
fn daemon(prefix: &str, seconds: &str, controller: &str) -> (Watched, TempDir) {
    let logs = TempDir(temp_dir("ops_logs"));
    let mut cmd = rtmaster();
    cmd.args([
        "run",
        "--duration",
        seconds,
        "--controller",
        controller,
        "--prefix",
        prefix,
        "--log-dir",
    ]);
    cmd.arg(&logs.0);
    (Watched::spawn("rtmaster", &mut cmd), logs)
}

struct TempDir(std::path::PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `rtmaster ARGS` at 80 columns: (exit success, stdout, stderr).
fn rt(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(rtmaster_bin())
        .args(args)
        .env("COLUMNS", "80")
        .output()
        .expect("run rtmaster");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json_of(args: &[&str]) -> serde_json::Value {
    let (ok, out, err) = rt(args);
    assert!(ok, "{args:?}: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("{args:?}: {e}: {out}"))
}

fn assert_fits_80(what: &str, text: &str) {
    for l in text.lines() {
        assert!(
            l.chars().count() <= 80,
            "{what}: {} columns: {l:?}",
            l.chars().count()
        );
    }
}

fn wait_enabled(prefix: &str, joints: &[String]) -> serde_json::Value {
    poll(Duration::from_secs(20), || {
        let (ok, out, _) = rt(&["status", "--json", "--prefix", prefix]);
        let v: serde_json::Value = serde_json::from_str(&out).ok().filter(|_| ok)?;
        let js = v["joints"].as_array()?;
        (js.len() == joints.len() && js.iter().all(|j| j["cia402_state"] == "operation enabled"))
            .then_some(v)
    })
    .unwrap_or_else(|| {
        panic!(
            "every joint enabled: {:?}",
            rt(&["status", "--prefix", prefix])
        )
    })
}

#[test]
fn a_running_bus_described_by_status_slaves_pdo_and_gains() {
    let _serial = serial();
    let prefix = unique_prefix("ops_bus");
    let joints = joint_names();
    let (mut d, _logs) = daemon(&prefix, "30", "st-tdc");
    let _emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    let s = wait_enabled(&prefix, &joints);
    // status --json: the documented keys, with the values of a healthy bus.
    for key in [
        "pid",
        "session",
        "phase",
        "clock",
        "controller",
        "period_ns",
        "cycle",
        "control_cycle",
        "control_cycles_planned",
        "wkc",
        "missed_deadlines",
        "log_drops",
        "wake_latency_ns",
        "round_trip_ns",
        "rt_page_faults",
        "on_drive_fault",
        "log_path",
        "rt_settings",
        "joints",
    ] {
        assert!(s.get(key).is_some(), "status --json has {key}: {s}");
    }
    assert_eq!(s["phase"], "running");
    assert_eq!(s["controller"], "st-tdc");
    assert_eq!(s["period_ns"], 1_000_000);
    assert_eq!(s["control_cycles_planned"], 30_000);
    assert_eq!(s["on_drive_fault"], "acknowledge");
    let js = s["joints"].as_array().unwrap();
    assert_eq!(js.len(), joints.len());
    for (i, j) in js.iter().enumerate() {
        assert_eq!(j["name"], joints[i].as_str());
        assert_eq!(j["bus_index"], i);
        assert_eq!(j["leg"], if i < 3 { "right" } else { "left" }, "{j}");
        assert_eq!(
            (j["seen"].clone(), j["lost"].clone()),
            (true.into(), false.into())
        );
        assert_eq!(j["al_state"], "OP");
        assert_eq!(j["al_error"], false);
        assert_eq!(j["hold"], serde_json::Value::Null);
        assert_eq!(j["identity_check"], "ok");
    }
    // slaves --json: identities as each device reported them over the mailbox.
    let sl = json_of(&["slaves", "--json", "--prefix", &prefix]);
    assert_eq!(sl["source"], "daemon");
    let cfg = rtmaster_shared::config::Config::default_config();
    for (i, j) in sl["slaves"].as_array().unwrap().iter().enumerate() {
        assert_eq!(j["bus_index"], i);
        assert_eq!(j["name"], joints[i].as_str());
        assert_eq!(j["slot_in_leg"], i % 3);
        assert_eq!(j["identity"]["joint_name"], joints[i].as_str());
        assert_eq!(j["identity"]["gear_ratio"], cfg.drive.gear_ratio);
        assert_eq!(j["identity"]["encoder_bits"], cfg.drive.encoder_bits);
        assert_eq!(
            j["identity"]["rated_torque_nm"],
            cfg.robot.drives[i % 3].torque_limit_nm
        );
        assert_eq!(j["al_state"], "OP");
        assert_eq!(j["cia402_state"], "operation enabled");
    }
    // pdo --json for one joint: the enable-operation controlword goes out, the drive answers
    // "operation enabled" in cyclic synchronous torque mode, and the reply answers a recent frame.
    let p = json_of(&[
        "pdo",
        "--json",
        "--joint",
        "l_knee_pitch",
        "--prefix",
        &prefix,
    ]);
    let pj = &p["joints"].as_array().unwrap()[0];
    assert_eq!(pj["name"], "l_knee_pitch");
    assert_eq!(pj["bus_index"], 4);
    assert_eq!(pj["rx"]["controlword"], 0x000F);
    assert_eq!(pj["rx"]["controlword_command"], "enable operation");
    assert_eq!(pj["rx"]["modes_of_operation"], 10);
    assert_eq!(pj["rx"]["requested_al_state"], "OP");
    assert_eq!(pj["tx"]["statusword_state"], "operation enabled");
    assert_eq!(pj["tx"]["mode_display"], 10);
    assert_eq!(pj["tx"]["al_state"], "OP");
    let (rxc, txc) = (
        pj["rx"]["cycle"].as_u64().unwrap(),
        pj["tx"]["cycle"].as_u64().unwrap(),
    );
    assert!(txc <= rxc && rxc - txc < 100, "frame {rxc}, reply {txc}");
    let res = cfg.drive.torque_resolution_nm;
    let nm = pj["rx"]["target_torque_nm"].as_f64().unwrap();
    let inc = pj["rx"]["target_torque_inc"].as_i64().unwrap();
    assert!((nm - inc as f64 * res).abs() < 1e-9, "{pj}");
    let (ok, _, err) = rt(&["pdo", "--joint", "nose", "--prefix", &prefix]);
    assert!(
        !ok && err.contains("no joint \"nose\"") && err.contains("r_hip_pitch"),
        "{err}"
    );
    // gains --json: ST-TDC's parameters as configured, λ everywhere.
    let g = json_of(&["gains", "--json", "--prefix", &prefix]);
    assert_eq!(g["controller"], "st-tdc");
    for (i, j) in g["joints"].as_array().unwrap().iter().enumerate() {
        let st = &cfg.controller.st_tdc;
        assert_eq!(j["lambda_per_s"], cfg.controller.lambda_per_s);
        assert_eq!(j["kappa"], st.kappa[i % 3]);
        assert_eq!(j["delta"], st.delta[i % 3]);
        assert_eq!(j["gain_ceiling_kgm2"], st.gain_ceiling_kgm2[i % 3]);
        let m = j["gain_kgm2"].as_f64().unwrap();
        assert!(m > 0.0 && m <= st.gain_ceiling_kgm2[i % 3], "{j}");
    }
    // Every human output within 80 columns.
    for args in [
        vec!["status", "--prefix", &prefix],
        vec!["slaves", "--prefix", &prefix],
        vec!["pdo", "--prefix", &prefix],
        vec!["gains", "--prefix", &prefix],
    ] {
        let (ok, out, err) = rt(&args);
        assert!(ok, "{args:?}: {err}");
        assert_fits_80(&args.join(" "), &out);
    }
    let _ = Command::new(rtmaster_bin())
        .args(["stop", "--prefix", &prefix])
        .output();
    d.wait_timeout(Duration::from_secs(10));
}

/// Five of six joints started: the sixth is "not seen" (never LOST), in the table and the JSON,
/// and the start-up line names it.
#[test]
fn a_joint_never_started_is_not_seen_and_slaves_config_needs_no_daemon() {
    let _serial = serial();
    let prefix = unique_prefix("ops_unseen");
    let joints = joint_names();
    let (mut d, _logs) = daemon(&prefix, "30", "tdc");
    let _emus: Vec<Watched> = joints[..5]
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    let missing = &joints[5];
    let s = poll(Duration::from_secs(20), || {
        let (ok, out, _) = rt(&["status", "--json", "--prefix", &prefix]);
        let v: serde_json::Value = serde_json::from_str(&out).ok().filter(|_| ok)?;
        v["joints"].as_array()?[..5]
            .iter()
            .all(|j| j["seen"] == true)
            .then_some(v)
    })
    .expect("five joints seen");
    let j = &s["joints"][5];
    assert_eq!(j["name"], missing.as_str());
    assert_eq!(
        (j["seen"].clone(), j["lost"].clone()),
        (false.into(), false.into()),
        "{j}"
    );
    assert_eq!(j["al_state"], serde_json::Value::Null);
    assert_eq!(s["phase"], "starting");
    let (ok, table, _) = rt(&["status", "--prefix", &prefix]);
    assert!(ok);
    let row = table
        .lines()
        .find(|l| l.starts_with(missing.as_str()))
        .expect("its row");
    assert!(row.ends_with("not seen") && !row.contains("LOST"), "{row}");
    assert_fits_80("status while starting", &table);
    let waiting = poll(Duration::from_secs(10), || d.line_with("waiting"))
        .map(|(_, l)| l)
        .expect("start-up says what it waits for");
    assert!(waiting.contains(missing.as_str()), "{waiting}");
    // Operator commands are refused while start-up walks the joints.
    let (ok, _, err) = rt(&["reset", "r_hip_pitch", "--prefix", &prefix]);
    assert!(!ok && err.contains("start-up has not finished"), "{err}");
    let _ = Command::new(rtmaster_bin())
        .args(["stop", "--prefix", &prefix])
        .output();
    d.wait_timeout(Duration::from_secs(10));
    // No daemon: --config lists the configuration's joints and the identity each must report.
    let (ok, _, err) = rt(&["slaves", "--prefix", &prefix]);
    assert!(!ok && err.contains("--config"), "{err}");
    let v = json_of(&["slaves", "--json", "--config", "--prefix", &prefix]);
    assert_eq!(v["source"], "configuration");
    let list = v["slaves"].as_array().unwrap();
    assert_eq!(list.len(), joints.len());
    assert_eq!(list[2]["name"], "r_ankle_pitch");
    assert_eq!(list[2]["identity"]["gear_ratio"], 100.0);
    assert_eq!(list[2]["al_state"], serde_json::Value::Null);
    let (ok, out, err) = rt(&["slaves", "--config", "--prefix", &prefix]);
    assert!(ok, "{err}");
    assert!(
        out.contains("states unknown") && out.contains("l_hip_pitch"),
        "{out}"
    );
    assert_fits_80("slaves --config", &out);
}

/// `status --watch` piped: one snapshot per refresh, success once the daemon has finished.
#[test]
fn status_watch_follows_the_daemon_to_its_end() {
    let _serial = serial();
    let prefix = unique_prefix("ops_watch");
    let joints = joint_names();
    let (mut d, _logs) = daemon(&prefix, "2", "tdc");
    let _emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    poll(Duration::from_secs(10), || {
        rt(&["status", "--prefix", &prefix]).0.then_some(())
    })
    .expect("the daemon answers");
    let out = Command::new(rtmaster_bin())
        .args([
            "status",
            "--watch",
            "--interval",
            "0.3",
            "--prefix",
            &prefix,
        ])
        .env("COLUMNS", "80")
        .output()
        .expect("watch");
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let snapshots = text.matches("rtmaster pid ").count();
    assert!(snapshots >= 3, "{snapshots} snapshots: {text}");
    assert!(
        err.contains("has finished") || err.contains("is gone"),
        "{err}"
    );
    assert_fits_80("status --watch", &text);
    let (st, _) = d.wait_timeout(Duration::from_secs(10));
    assert!(st.success());
}
