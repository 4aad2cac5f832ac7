//! Foxglove's own reader stack on a 24-s `sim` log: @mcap/core's indexed reader (it rejects a file
//! without summary, chunk or message indexes), Foxglove's wasm zstd, @foxglove/rosmsg's ros2msg
//! parser and @foxglove/rosmsg2-serialization's CDR reader, run by Node
//! (`tests/node/foxglove_check.mjs`). Every message must decode and the values must equal
//! `rtmaster inspect --csv` exactly. Needs `npm ci --prefix tests/node` (.ci/run does it).

use rtmaster_system_tests::{mcap_files, rtmaster_bin, run_ok as run, temp_dir};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Column `name` of a CSV written by `inspect --csv`, parsed as f64.
fn csv_column(path: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("{name} in {header:?}"));
    lines
        .map(|l| l.split(',').nth(i).unwrap().parse().unwrap())
        .collect()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn foxglove_readers_open_a_sim_log_and_decode_every_message_to_inspects_values() {
    let node_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("node");
    assert!(
        node_dir.join("node_modules/@mcap/core").is_dir(),
        "Foxglove's libraries are missing: run `npm ci --prefix tests/node` (.ci/run does)"
    );
    let dir = temp_dir("foxglove");
    run(Command::new(rtmaster_bin())
        .args(["sim", "--controller", "st-tdc", "--duration", "24"])
        .arg("--log")
        .arg(&dir));
    let files = mcap_files(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let file = &files[0];
    let out = run(Command::new("node")
        .arg(node_dir.join("foxglove_check.mjs"))
        .arg(file));
    let r: serde_json::Value = serde_json::from_str(&out).expect("the checker's JSON");
    for topic in [
        "/joint_states",
        "/rtmaster/controller_state",
        "/rtmaster/cycle_timing",
    ] {
        assert_eq!(r["counts"][topic], 24_000, "{topic}: {}", r["counts"]);
    }
    assert!(r["counts"]["/diagnostics"].as_u64().unwrap() >= 23);
    assert_eq!(r["stamps_increase"], true);
    assert_eq!(r["decode_errors"], 0);
    assert_eq!(r["attachments"], serde_json::json!(["config.toml"]));
    let metadata = r["metadata"].as_array().unwrap();
    assert!(
        metadata.iter().any(|m| m == "rtmaster") && metadata.iter().any(|m| m == "rtmaster_end")
    );

    let csv = dir.join("controller_state.csv");
    run(Command::new(rtmaster_bin())
        .arg("inspect")
        .arg(file)
        .arg("--csv")
        .arg(&csv)
        .args(["--topic", "/rtmaster/controller_state"]));
    let c = &r["controller"];
    for (js, col) in [
        ("cycle", "cycle"),
        ("error_rad_0", "error_rad[0]"),
        ("gain_kgm2_0", "gain_kgm2[0]"),
        ("torque_cmd_nm_0", "torque_cmd_nm[0]"),
    ] {
        let from_foxglove = floats(&c[js]);
        let from_inspect = csv_column(&csv, col);
        assert_eq!(from_foxglove.len(), 24_000, "{js}");
        // Both print shortest round-trip decimals: equal strings mean equal f64.
        assert!(
            from_foxglove == from_inspect,
            "{js} differs from inspect's {col}"
        );
    }
    let js_csv = dir.join("joint_states.csv");
    run(Command::new(rtmaster_bin())
        .arg("inspect")
        .arg(file)
        .arg("--csv")
        .arg(&js_csv)
        .args(["--topic", "/joint_states"]));
    assert!(floats(&r["joint_states"]["position_0"]) == csv_column(&js_csv, "position[0]"));
    eprintln!(
        "MEASURED Foxglove stack: {} chunks, {} messages per cycle topic, every message decoded, \
         values equal inspect's",
        r["chunks"], r["counts"]["/joint_states"]
    );
    std::fs::remove_dir_all(&dir).ok();
}
