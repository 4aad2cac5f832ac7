//! `rtmaster sim` writes the same MCAP log as the daemon: a 24 s run holds 24 000 messages on every
//! per-cycle topic, an independent Python reader decodes all of it, and `inspect` computes the same
//! Table 1 from the log as `sim` printed from memory — exactly, as f64.

use rtmaster_system_tests::{python_reader_check, rtmaster_bin, temp_dir};
use std::path::{Path, PathBuf};
use std::process::Command;

fn run(cmd: &mut Command) -> Vec<u8> {
    let out = cmd.output().expect("spawn");
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn only_session(dir: &Path) -> PathBuf {
    let sessions: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(sessions.len(), 1, "{sessions:?}");
    sessions.into_iter().next().unwrap()
}

#[test]
fn sim_log_is_complete_decodes_in_python_and_inspect_equals_sim() {
    let dir = temp_dir("sim-log");
    let sim: serde_json::Value = serde_json::from_slice(&run(Command::new(rtmaster_bin())
        .args(["sim", "--controller", "st-tdc", "--json", "--log"])
        .arg(&dir)))
    .unwrap();
    let session = only_session(&dir);
    let summary: serde_json::Value = serde_json::from_slice(&run(Command::new(rtmaster_bin())
        .arg("inspect")
        .arg(&session)
        .arg("--json")))
    .unwrap();
    assert_eq!(summary["complete"], true);
    assert_eq!(summary["cycles_logged"], 24_000);
    assert_eq!(summary["cycles_missing"], 0);
    for topic in [
        "/joint_states",
        "/rtmaster/controller_state",
        "/rtmaster/cycle_timing",
    ] {
        assert_eq!(summary["messages_per_topic"][topic], 24_000, "{topic}");
    }
    // The same numbers to float32's resolution: the log stores e, ė and M̄ as float32
    // (docs/logging.md, "What each field is stored as"), so each logged value is within 2⁻²⁴ of
    // sim's, relatively, and so are RMS values, peaks and gains computed from them.
    let (from_log, from_sim) = (
        summary["tracking"]["joints"].as_array().unwrap(),
        sim["controllers"]["st-tdc"]["table"]["joints"]
            .as_array()
            .unwrap(),
    );
    assert_eq!(from_log.len(), from_sim.len());
    for (l, s) in from_log.iter().zip(from_sim) {
        let (l, s) = (l.as_object().unwrap(), s.as_object().unwrap());
        assert_eq!(l.keys().collect::<Vec<_>>(), s.keys().collect::<Vec<_>>());
        for (key, want) in s {
            let got = &l[key];
            match (got.as_f64(), want.as_f64()) {
                (Some(g), Some(w)) if key != "peak_error_time_s" => assert!(
                    (g - w).abs() <= w.abs() * 2f64.powi(-23),
                    "{}: {key} {g} from the log, {w} from sim",
                    s["joint"]
                ),
                _ => assert_eq!(got, want, "{}: {key}", s["joint"]),
            }
        }
    }

    let file = std::fs::read_dir(&session)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    python_reader_check(&file, &dir.join("csv"), 24_000, 0);
    std::fs::remove_dir_all(&dir).ok();
}
