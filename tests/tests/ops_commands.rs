//! Issue 15 part 4: operator commands to a running daemon. `state JOINT safeop` holds a joint
//! (the others quick-stop), `state JOINT op` brings it back and it re-enters control from where it
//! stands (no jump, read from the log); a drive fault kept by `bus.on_drive_fault = "hold"` stays
//! until `reset`; `gains --set` changes a parameter at a cycle boundary and refuses unsafe values.
//! Every command and every refusal is an event of the log, and the loop still never allocates.

use rtmaster_shared::bus::Cia402State;
use rtmaster_system_tests::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn daemon(prefix: &str, controller: &str, logs: &Path, config: Option<&Path>) -> Watched {
    daemon_with(prefix, controller, logs, config, &[])
}

fn daemon_with(
    prefix: &str,
    controller: &str,
    logs: &Path,
    config: Option<&Path>,
    extra: &[&str],
) -> Watched {
    let mut cmd = rtmaster();
    cmd.args([
        "run",
        "--duration",
        "60",
        "--controller",
        controller,
        "--prefix",
        prefix,
        "--log-dir",
    ]);
    cmd.arg(logs);
    cmd.args(extra);
    if let Some(c) = config {
        cmd.arg("--config").arg(c);
    }
    Watched::spawn("rtmaster", &mut cmd)
}

/// Text with every run of whitespace as one space (human output wraps at 80 columns).
fn flat(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// `rtmaster ARGS --prefix P`: (success, stdout, stderr).
fn rt(prefix: &str, args: &[&str]) -> (bool, String, String) {
    let out = Command::new(rtmaster_bin())
        .args(args)
        .args(["--prefix", prefix])
        .env("COLUMNS", "80")
        .output()
        .expect("run rtmaster");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn status(prefix: &str) -> Option<serde_json::Value> {
    let (ok, out, _) = rt(prefix, &["status", "--json"]);
    ok.then(|| serde_json::from_str(&out).ok()).flatten()
}

fn joint<'a>(s: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    s["joints"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["name"] == name)
        .expect("joint")
}

fn all_enabled(s: &serde_json::Value) -> bool {
    s["joints"]
        .as_array()
        .is_some_and(|js| js.iter().all(|j| j["cia402_state"] == "operation enabled"))
}

fn wait_for(prefix: &str, what: &str, f: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
    poll(Duration::from_secs(20), || status(prefix).filter(|s| f(s)))
        .unwrap_or_else(|| panic!("{what}: {:?}", status(prefix)))
}

/// Stop the daemon; (its stdout, the session folder's `inspect --json`).
fn finish(prefix: &str, d: &mut Watched, logs: &Path) -> (String, serde_json::Value, PathBuf) {
    let _ = rt(prefix, &["stop"]);
    let (_, out) = d.wait_timeout(Duration::from_secs(15));
    let session = mcap_files(logs)
        .first()
        .and_then(|f| f.parent().map(Path::to_path_buf))
        .expect("a session was logged");
    (out, inspect_json(&session).expect("inspect"), session)
}

fn events_of<'a>(s: &'a serde_json::Value, kind: &str) -> Vec<&'a serde_json::Value> {
    s["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == kind)
        .collect()
}

/// The steady-state loop made no allocator call, whatever the commands did.
fn assert_no_allocation(out: &str) {
    let line = out
        .lines()
        .find(|l| l.starts_with("steady-state loop over"))
        .unwrap_or_else(|| panic!("allocation line in {out}"));
    assert!(line.contains(": 0 allocator calls"), "{line}");
}

#[test]
fn an_operator_hold_stops_the_others_and_the_joint_reenters_without_a_jump() {
    let _serial = serial();
    let prefix = unique_prefix("ops_hold");
    let logs = TempDir(temp_dir("ops_hold"));
    let joints = joint_names();
    let mut d = daemon(&prefix, "tdc", &logs.0, None);
    let _emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    wait_for(&prefix, "every joint enabled", all_enabled);
    std::thread::sleep(Duration::from_millis(500));
    let victim = "r_knee_pitch";
    let (ok, out, err) = rt(&prefix, &["state", victim, "safeop"]);
    assert!(ok, "{err}");
    assert!(
        out.starts_with("accepted at cycle ") && flat(&out).contains("held in SAFE-OP"),
        "{out}"
    );
    let s = wait_for(&prefix, "held in SAFE-OP, the others quick-stopped", |s| {
        let v = joint(s, victim);
        v["al_state"] == "SAFE-OP"
            && v["hold"] == "operator"
            && s["joints"]
                .as_array()
                .unwrap()
                .iter()
                .all(|j| j["name"] == victim || j["cia402_state"] == "quick stop active")
    });
    assert_eq!(joint(&s, victim)["hold_al_state"], "SAFE-OP");
    // Refusals, each with its reason and a non-zero exit status.
    let (ok, _, err) = rt(&prefix, &["state", victim, "safeop"]);
    assert!(!ok && err.contains("already in that state"), "{err}");
    let (ok, _, err) = rt(&prefix, &["reset", "l_hip_pitch"]);
    assert!(!ok && err.contains("nothing to reset"), "{err}");
    let (ok, _, err) = rt(&prefix, &["state", "nose", "op"]);
    assert!(!ok && err.contains("no joint \"nose\""), "{err}");
    // Held 1.5 s while its trajectory moved on.
    std::thread::sleep(Duration::from_millis(1500));
    let (ok, out, _) = rt(&prefix, &["state", victim, "op", "--json"]);
    assert!(ok, "{out}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(
        (v["outcome"].clone(), v["refusal"].clone()),
        ("accepted".into(), serde_json::Value::Null)
    );
    wait_for(&prefix, "everyone enabled again", all_enabled);
    std::thread::sleep(Duration::from_millis(1500));
    let (out, s, session) = finish(&prefix, &mut d, &logs.0);
    assert_no_allocation(&out);
    let cmds = events_of(&s, "OperatorCommand");
    assert_eq!(cmds.len(), 2, "{cmds:?}");
    assert!(
        cmds[0]["text"]
            .as_str()
            .unwrap()
            .contains("r_knee_pitch: operator state SAFE-OP")
    );
    assert!(
        cmds[1]["text"]
            .as_str()
            .unwrap()
            .contains("operator state OP")
    );
    let refused = events_of(&s, "OperatorRefused");
    assert_eq!(refused.len(), 2, "{refused:?}");
    assert!(
        refused[1]["text"]
            .as_str()
            .unwrap()
            .contains("l_hip_pitch: operator reset refused")
    );
    let quick = events_of(&s, "QuickStop");
    assert!(
        quick.iter().any(|e| e["text"]
            .as_str()
            .unwrap()
            .contains("held by an operator command")),
        "{quick:?}"
    );
    // No jump: from the cycle its drive is enabled again, the knee's error starts where it stands.
    let released_at = cmds[1]["cycle"].as_u64().unwrap();
    let held_at = cmds[0]["cycle"].as_u64().unwrap();
    let (h, rows) = inspect_csv(&session, "/rtmaster/controller_state").unwrap();
    let col = |n: &str| {
        h.iter()
            .position(|c| c == n)
            .unwrap_or_else(|| panic!("{n}"))
    };
    let (c_cycle, c_err, c_sw) = (col("cycle"), col("error_rad[1]"), col("statusword[1]"));
    let num = |r: &Vec<String>, c: usize| r[c].parse::<f64>().unwrap();
    let after: Vec<&Vec<String>> = rows
        .iter()
        .filter(|r| num(r, c_cycle) as u64 > released_at)
        .collect();
    let back = after
        .iter()
        .position(|r| {
            Cia402State::from_statusword(num(r, c_sw) as u16) == Cia402State::OperationEnabled
        })
        .expect("the knee is enabled again");
    let before_release = rows
        .iter()
        .rev()
        .find(|r| (num(r, c_cycle) as u64) < released_at)
        .map(|r| num(r, c_err).abs().to_degrees())
        .unwrap();
    let worst_after = after[back..(back + 1000).min(after.len())]
        .iter()
        .map(|r| num(r, c_err).abs().to_degrees())
        .fold(0.0, f64::max);
    eprintln!(
        "MEASURED hold from cycle {held_at} to {released_at}: error before release {before_release:.3} deg \
         (what a jump onto the trajectory would have been), worst |error| in the 1 s after re-entry \
         {worst_after:.4} deg"
    );
    assert!(
        worst_after < 0.5,
        "re-entry without a jump: {worst_after} deg"
    );
}

/// The RT loop stalls 150 ms (`--inject-stall`), past the drives' 100-ms watchdog: every drive
/// faults (SAFE-OP+ERR 0x001B, CiA 402 fault). With `bus.on_drive_fault = "hold"` the faults stay
/// until an operator resets each joint.
#[test]
fn a_held_drive_fault_stays_until_reset() {
    let _serial = serial();
    let prefix = unique_prefix("ops_fault");
    let logs = TempDir(temp_dir("ops_fault"));
    let cfg = config_with(
        &logs.0,
        "hold.toml",
        &[(
            "on_drive_fault = \"acknowledge\"",
            "on_drive_fault = \"hold\"",
        )],
    );
    let joints = joint_names();
    let mut d = daemon_with(
        &prefix,
        "tdc",
        &logs.0,
        Some(&cfg),
        &["--inject-stall", "3000:150"],
    );
    let _emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, Some(&cfg)))
        .collect();
    let all_held = |s: &serde_json::Value| {
        s["joints"]
            .as_array()
            .is_some_and(|js| js.iter().all(|j| j["hold"] == "fault"))
    };
    let s = wait_for(&prefix, "every drive's fault is held", all_held);
    assert_eq!(s["on_drive_fault"], "hold");
    std::thread::sleep(Duration::from_millis(1000));
    let s = status(&prefix).unwrap();
    assert!(all_held(&s), "still held a second later: {s}");
    let name = "l_ankle_pitch";
    let j = joint(&s, name);
    assert_eq!(j["cia402_state"], "fault", "{j}");
    assert_eq!(j["al_state"], "SAFE-OP", "{j}");
    assert_eq!(j["al_error"], true, "{j}");
    assert_eq!(j["al_status_code"], 0x001B, "sync manager watchdog: {j}");
    let (ok, _, err) = rt(&prefix, &["state", name, "op"]);
    assert!(!ok && err.contains("has an error"), "{err}");
    for j in &joints {
        let (ok, out, err) = rt(&prefix, &["reset", j]);
        assert!(ok, "{j}: {err}");
        assert!(flat(&out).contains("error acknowledged"), "{out}");
    }
    let s = wait_for(&prefix, "everyone enabled after the resets", all_enabled);
    assert_eq!(joint(&s, name)["hold"], serde_json::Value::Null);
    let (ok, _, err) = rt(&prefix, &["reset", name]);
    assert!(!ok && err.contains("nothing to reset"), "{err}");
    let (out, s, _) = finish(&prefix, &mut d, &logs.0);
    assert_no_allocation(&out);
    let faults = events_of(&s, "DriveFault");
    let resets = events_of(&s, "OperatorCommand");
    assert_eq!(resets.len(), joints.len(), "{resets:?}");
    for j in &joints {
        let fault = faults
            .iter()
            .find(|e| e["text"].as_str().unwrap().starts_with(&format!("{j}:")))
            .unwrap_or_else(|| panic!("{j}'s DriveFault: {faults:?}"));
        let reset = resets
            .iter()
            .find(|e| {
                e["text"]
                    .as_str()
                    .unwrap()
                    .starts_with(&format!("{j}: operator reset"))
            })
            .unwrap_or_else(|| panic!("{j}'s reset: {resets:?}"));
        assert!(reset["cycle"].as_u64() > fault["cycle"].as_u64());
    }
    assert_eq!(events_of(&s, "OperatorRefused").len(), 2);
}

#[test]
fn gains_change_at_runtime_and_unsafe_values_are_refused() {
    let _serial = serial();
    let prefix = unique_prefix("ops_gains");
    let logs = TempDir(temp_dir("ops_gains"));
    let joints = joint_names();
    let mut d = daemon(&prefix, "st-tdc", &logs.0, None);
    let _emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    wait_for(&prefix, "every joint enabled", all_enabled);
    let (ok, out, err) = rt(
        &prefix,
        &["gains", "--set", "controller.st_tdc.kappa[1]=0.375"],
    );
    assert!(ok, "{err}");
    assert!(
        flat(&out).contains("for r_knee_pitch, l_knee_pitch"),
        "{out}"
    );
    let (ok, out, _) = rt(&prefix, &["gains", "--json"]);
    assert!(ok);
    let g: serde_json::Value = serde_json::from_str(&out).unwrap();
    let cfg = rtmaster_shared::config::Config::default_config();
    for (i, j) in g["joints"].as_array().unwrap().iter().enumerate() {
        let want = if i % 3 == 1 {
            0.375
        } else {
            cfg.controller.st_tdc.kappa[i % 3]
        };
        assert_eq!(j["kappa"], want, "{j}");
    }
    for (set, why) in [
        (
            "controller.tdc.gain_kgm2=0.01",
            "not a parameter of the running controller",
        ),
        (
            "controller.st_tdc.gain_ceiling_kgm2[2]=0",
            "removing the gain ceiling",
        ),
        (
            "controller.st_tdc.gain_ceiling_kgm2[2]=10",
            "above the stability bound",
        ),
        (
            "controller.lambda_per_s=-1",
            "outside the configuration's range",
        ),
    ] {
        let (ok, _, err) = rt(&prefix, &["gains", "--set", set]);
        assert!(!ok && err.contains(why), "{set}: {err}");
    }
    let (ok, _, err) = rt(&prefix, &["gains", "--set", "drive.gear_ratio=50"]);
    assert!(!ok && err.contains("cannot be set at runtime"), "{err}");
    std::thread::sleep(Duration::from_millis(300));
    let (out, s, _) = finish(&prefix, &mut d, &logs.0);
    assert_no_allocation(&out);
    let cmds = events_of(&s, "OperatorCommand");
    assert_eq!(cmds.len(), 2, "one per knee: {cmds:?}");
    assert!(cmds.iter().all(|e| {
        e["text"]
            .as_str()
            .unwrap()
            .contains("operator set controller.st_tdc.kappa = 0.375")
    }));
    assert_eq!(
        events_of(&s, "OperatorRefused").len(),
        4,
        "the parse error never reached the daemon"
    );
}
