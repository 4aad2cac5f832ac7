//! Crash tolerance: a logging process killed with SIGKILL leaves a footer-less file that
//! `inspect` still reads (and calls incomplete), and `recover` turns into a finished file holding
//! every cycle up to the last flush.

use rtmaster_system_tests::{rtmaster_bin, temp_dir};
use std::process::{Command, Stdio};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

fn inspect_json(path: &std::path::Path) -> serde_json::Value {
    let out = Command::new(rtmaster_bin())
        .arg("inspect")
        .arg(path)
        .arg("--json")
        .output()
        .expect("run inspect");
    assert!(
        out.status.success(),
        "inspect failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("inspect --json prints JSON")
}

fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

#[test]
fn killed_logger_leaves_a_readable_file_that_recover_finishes() {
    let dir = temp_dir("crash");
    // A 100 ms flush period: far below what one 1 MiB chunk holds (~0.5 s of cycles), so the
    // bound below fails if the time-based flush does not work.
    let flush_ms = std::env::var("RTMASTER_TEST_FLUSH_MS").unwrap_or_else(|_| "100".into());
    let default = Command::new(rtmaster_bin())
        .args(["config", "--print-default"])
        .output()
        .unwrap();
    let config = String::from_utf8(default.stdout).unwrap().replace(
        "flush_interval_ms = 250",
        &format!("flush_interval_ms = {flush_ms}"),
    );
    assert!(config.contains(&format!("flush_interval_ms = {flush_ms}")));
    let config_path = dir.join("config.toml");
    std::fs::write(&config_path, config).unwrap();
    let mut child = Command::new(rtmaster_bin())
        .args(["log-selftest", "--cycles", "600000", "--rate-hz", "1000"])
        .args(["--session", "crash", "--dir"])
        .arg(&dir)
        .arg("--config")
        .arg(&config_path)
        .stdout(Stdio::null())
        .spawn()
        .expect("start rtmaster log-selftest");
    std::thread::sleep(Duration::from_millis(2_500));
    child.kill().expect("SIGKILL");
    let killed_at_ns = wall_ns();
    child.wait().unwrap();

    let file = dir.join("crash").join("crash_0.mcap");
    let s = inspect_json(&file);
    assert_eq!(s["complete"], false, "a killed writer leaves no footer");
    assert_eq!(s["files"][0]["complete"], false);
    let human = Command::new(rtmaster_bin())
        .arg("inspect")
        .arg(&file)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&human.stdout).contains("INCOMPLETE"));

    let logged = s["cycles_logged"].as_u64().unwrap();
    assert_eq!(s["first_cycle"], 0);
    assert_eq!(s["cycles_missing"], 0);
    assert_eq!(s["last_cycle"].as_u64().unwrap() + 1, logged);
    // Real time at 1 kHz: the cycles produced before the kill, less the 100 ms flush period,
    // less slack for the logger's 5 ms poll and a busy 2-core machine.
    let start_ns: u64 = s["metadata"]["start_wall_ns"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    let produced = (killed_at_ns - start_ns) / 1_000_000;
    eprintln!("logged {logged} of ~{produced} cycles produced before the kill");
    assert!(produced >= 2_000, "child ran {produced} ms");
    assert!(
        logged + 100 + 150 >= produced,
        "only {logged} of ~{produced} cycles survived the kill"
    );

    let recovered = dir.join("recovered.mcap");
    let out = Command::new(rtmaster_bin())
        .arg("recover")
        .arg(&file)
        .arg(&recovered)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "recover: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = inspect_json(&recovered);
    assert_eq!(r["complete"], true);
    assert_eq!(r["cycles_logged"].as_u64().unwrap(), logged);
    assert_eq!(r["cycles_missing"], 0);
    assert_eq!(r["metadata"]["session"], "crash");
    for t in [
        "/joint_states",
        "/rtmaster/controller_state",
        "/rtmaster/cycle_timing",
    ] {
        assert_eq!(r["messages_per_topic"][t].as_u64().unwrap(), logged, "{t}");
    }

    // The copy is indexed: the summary section is there and lists the config attachment.
    let bytes = std::fs::read(&recovered).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("summary section");
    // Message indexes on: Foxglove's indexed reader rejects chunks without them.
    let indexed = summary
        .chunk_indexes
        .iter()
        .filter(|c| !c.message_index_offsets.is_empty());
    assert!(indexed.count() >= 1);
    assert!(
        summary
            .attachment_indexes
            .iter()
            .any(|a| a.name == "config.toml")
    );
    assert_eq!(
        summary.stats.unwrap().message_count,
        r["files"][0]["messages"].as_u64().unwrap()
    );

    // An independent indexed reader opens the copy (it rejects the crashed original).
    let script = r#"
import sys
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

def count(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return sum(1 for _ in reader.iter_decoded_messages())

print(count(sys.argv[1]))
try:
    count(sys.argv[2])
    print("original-readable")
except Exception:
    print("original-rejected")
"#;
    let py = Command::new("python3")
        .args(["-c", script])
        .arg(&recovered)
        .arg(&file)
        .output()
        .expect("python3");
    assert!(
        py.status.success(),
        "python: {}",
        String::from_utf8_lossy(&py.stderr)
    );
    let out = String::from_utf8(py.stdout).unwrap();
    let mut lines = out.lines();
    let decoded: u64 = lines.next().unwrap().trim().parse().unwrap();
    assert_eq!(decoded, r["files"][0]["messages"].as_u64().unwrap());
    assert_eq!(lines.next(), Some("original-rejected"));
    std::fs::remove_dir_all(&dir).ok();
}
