//! The live view (docs/live.md) read by a real protocol client: Foxglove's `@foxglove/ws-protocol`
//! client over `ws`, decoding with the advertised ros2msg schemas (`tests/node/live_client.mjs`).
//! Two clients watch a real `rtmaster launch`: one reads everything, the other stops reading for
//! a few seconds. The first must get every cycle it saw with the log's exact values; the second
//! loses messages from its own queue only, and the losses are counted (its `status` warning, the
//! log's `/diagnostics`). Needs `npm ci --prefix tests/node` (.ci/run does it).
//!
//! Timing is not asserted here (bench/live.sh measures the RT loop with two clients connected).

use rtmaster_system_tests::{
    Watched, poll, rtmaster, rtmaster_bin, run_ok, temp_dir, unique_prefix,
};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// Rows of `inspect --csv` as maps from column name to text.
fn csv_rows(path: &Path) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect()
}

fn node_client(url: &str, extra: &[&str]) -> std::process::Child {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("node/live_client.mjs");
    Command::new("node")
        .arg(script)
        .arg(url)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("node")
}

fn client_json(child: std::process::Child) -> serde_json::Value {
    let out = child.wait_with_output().expect("node");
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim()).unwrap_or_else(|e| {
        panic!(
            "live client output is not JSON ({e}): {}…\nstderr: {}",
            &text[..text.len().min(600)],
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

#[test]
fn two_foxglove_clients_watch_a_launch_one_exact_and_one_stalled_that_loses_and_is_counted() {
    let node_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("node");
    assert!(
        node_dir.join("node_modules/@foxglove/ws-protocol").is_dir(),
        "Foxglove's libraries are missing: run `npm ci --prefix tests/node` (.ci/run does)"
    );
    let t0 = std::time::Instant::now();
    let dir = temp_dir("live");
    let prefix = unique_prefix("live");
    // A queue of ~0.35 s (the default holds ~1.3 s), so the stalled client overflows it well within
    // its stall while the reader, woken every 50 ms, never comes near it.
    let config = dir.join("live.toml");
    let text = rtmaster_shared::config::DEFAULT_TOML.replace(
        "client_queue_messages = 4096",
        "client_queue_messages = 1024",
    );
    std::fs::write(&config, text).unwrap();
    let mut launch = Watched::spawn(
        "launch",
        rtmaster()
            .args(["launch", "--duration", "9", "--controller", "tdc"])
            .args(["--prefix", &prefix, "--live", "127.0.0.1:0"])
            .arg("--config")
            .arg(&config)
            .arg("--log-dir")
            .arg(&dir),
    );
    let line = poll(Duration::from_secs(30), || {
        launch.line_with("live view on ws://")
    })
    .unwrap_or_else(|| panic!("no live view line: {}", launch.stderr_text()))
    .1;
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .unwrap()
        .to_string();
    eprintln!("{:.1} s: live view at {url}", t0.elapsed().as_secs_f64());
    let reader = node_client(&url, &[]);
    // 8 s without reading: ≈ 6 MB of messages at log format 2's ≈ 0.77 MB/s, beyond what the
    // kernel's socket buffers (≈ 4 MB send + the unread receive buffer) absorb before the
    // server's queue for this client must overflow (4 s did with format 1's 1.4 MB/s).
    let staller = node_client(&url, &["--stall-after", "300", "--stall-ms", "8000"]);
    let (status, stdout) = launch.wait_timeout(Duration::from_secs(90));
    assert!(
        status.success(),
        "launch: {status}\n{stdout}\n{}",
        launch.stderr_text()
    );
    eprintln!("{:.1} s: launch ended", t0.elapsed().as_secs_f64());
    let a = client_json(reader);
    eprintln!("{:.1} s: reader done", t0.elapsed().as_secs_f64());
    let b = client_json(staller);
    eprintln!("{:.1} s: stalled client done", t0.elapsed().as_secs_f64());

    // Advertised: the log's five topics, cdr with ros2msg schemas.
    let topics: Vec<&str> = a["advertised"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["topic"].as_str().unwrap())
        .collect();
    assert_eq!(
        topics,
        [
            "/joint_states",
            "/rtmaster/controller_state",
            "/rtmaster/cycle_timing",
            "/diagnostics",
            "/rosout"
        ]
    );
    for c in a["advertised"].as_array().unwrap() {
        assert_eq!(
            (c["encoding"].as_str(), c["schemaEncoding"].as_str()),
            (Some("cdr"), Some("ros2msg"))
        );
    }
    assert_eq!(a["decode_errors"], 0, "{}", a["counts"]);
    assert_eq!(a["timestamps_match_header"], true);

    // The full-rate reader: every cycle the log holds within its span (a missed deadline skips
    // cycle numbers in the log too), each equal to the log's row for that cycle.
    let session = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.is_dir())
        .expect("a session folder");
    let csv = dir.join("state.csv");
    run_ok(
        Command::new(rtmaster_bin())
            .arg("inspect")
            .arg(&session)
            .arg("--csv")
            .arg(&csv)
            .args(["--topic", "/rtmaster/controller_state"]),
    );
    let rows: HashMap<u64, HashMap<String, String>> = csv_rows(&csv)
        .into_iter()
        .map(|r| (r["cycle"].parse().unwrap(), r))
        .collect();
    let mut logged: Vec<u64> = rows.keys().copied().collect();
    logged.sort_unstable();
    let in_span = |c: &[u64]| -> Vec<u64> {
        let (first, last) = (c[0], c[c.len() - 1]);
        logged
            .iter()
            .copied()
            .filter(|k| (first..=last).contains(k))
            .collect()
    };
    let got = a["controller"].as_array().unwrap();
    assert!(got.len() >= 3000, "the reader got {} cycles", got.len());
    let cycles: Vec<u64> = got.iter().map(|m| m[0].as_u64().unwrap()).collect();
    assert!(
        cycles == in_span(&cycles),
        "the reader lost cycles while the other client stalled"
    );
    for m in got {
        let row = &rows[&m[0].as_u64().unwrap()];
        for (i, col) in [
            (1, "error_rad[0]"),
            (2, "gain_kgm2[0]"),
            (3, "torque_cmd_nm[0]"),
        ] {
            let logged: f64 = row[col].parse().unwrap();
            assert_eq!(m[i].as_f64().unwrap(), logged, "cycle {}: {col}", m[0]);
        }
    }

    // The stalled client lost messages, from its own queue, and was told so.
    let b_cycles: Vec<u64> = b["controller"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m[0].as_u64().unwrap())
        .collect();
    assert_eq!(b["stalled"], true);
    assert!(
        b_cycles.len() < in_span(&b_cycles).len(),
        "the stalled client lost nothing: {} cycles",
        b_cycles.len()
    );
    assert!(b_cycles.iter().all(|k| rows.contains_key(k)));
    assert!(
        b["statuses"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s["message"].as_str().unwrap().contains("lost")),
        "{}",
        b["statuses"]
    );

    // /diagnostics, live: one status per joint and the live view's own with the losses counted.
    let diag = a["diagnostics_last"]
        .as_array()
        .expect("a /diagnostics message");
    let names: Vec<&str> = diag.iter().map(|s| s["name"].as_str().unwrap()).collect();
    for j in rtmaster_system_tests::joint_names() {
        let s = diag
            .iter()
            .find(|s| s["name"] == format!("rtmaster/joint/{j}"))
            .unwrap_or_else(|| panic!("no status of {j}: {names:?}"));
        for key in [
            "al_state",
            "al_status_code",
            "cia402_state",
            "error_code",
            "consecutive_misses",
            "misses_total",
            "losses",
            "recoveries",
            "rejected_frames",
            "wkc_share_pct",
        ] {
            assert!(
                s["values"][key].is_string(),
                "{j}: no {key}: {}",
                s["values"]
            );
        }
    }
    let live = diag
        .iter()
        .find(|s| s["name"] == "rtmaster: live")
        .expect("the live view's status");
    let lost: u64 = live["values"]["messages_lost_total"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!(lost > 0, "{}", live["values"]);
    std::fs::remove_dir_all(&dir).ok();
}
