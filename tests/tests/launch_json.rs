//! `rtmaster launch --json` (issue 15.5): stdout is exactly one JSON object with the documented
//! keys (docs/live.md, "launch --json"), and its exit code is the process's.

use rtmaster_system_tests::{joint_names, rtmaster, temp_dir, unique_prefix};

#[test]
fn launch_json_prints_one_object_with_the_documented_keys() {
    let dir = temp_dir("launch_json");
    let out = rtmaster()
        .args(["launch", "--json", "--clock", "lockstep", "--duration", "1"])
        .args(["--prefix", &unique_prefix("ljson")])
        .arg("--log-dir")
        .arg(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let j: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| {
        panic!(
            "not one JSON object ({e}): {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    for key in [
        "controller",
        "clock",
        "period_ns",
        "cycles",
        "control_cycles",
        "control_cycles_planned",
        "wall_s",
        "timing",
        "tracking",
        "events",
        "events_not_kept",
        "event_counts",
        "log_path",
        "log",
        "rt",
        "emulator_rt",
        "exit",
    ] {
        assert!(j.get(key).is_some(), "no {key}: {j}");
    }
    assert_eq!(j["clock"], "lockstep");
    assert_eq!(j["exit"]["code"], out.status.code().unwrap());
    assert_eq!(j["control_cycles"], j["control_cycles_planned"]);
    for k in ["wake_latency_us", "compute_us", "wkc", "page_faults_steady"] {
        assert!(j["timing"][k].is_object(), "timing.{k}: {}", j["timing"]);
    }
    let names: Vec<String> = j["tracking"]["joints"]
        .as_array()
        .expect("a tracking table")
        .iter()
        .map(|t| t["joint"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(names, joint_names());
    assert_eq!(j["event_counts"]["RunStarted"], 1);
    assert!(j["log"]["files"][0].as_str().unwrap().ends_with("_0.mcap"));
    std::fs::remove_dir_all(&dir).ok();
}
