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
    // The same numbers, not just the same printed digits.
    assert_eq!(
        summary["tracking"]["joints"],
        sim["controllers"]["st-tdc"]["table"]["joints"]
    );

    let file = std::fs::read_dir(&session)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    python_reader_check(&file, &dir.join("csv"), 24_000, 0);
    std::fs::remove_dir_all(&dir).ok();
}
