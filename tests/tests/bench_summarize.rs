//! bench/summarize.py, the one step that turns cyclictest histograms and `rtmaster inspect --json`
//! into the benchmark table: percentiles from a known histogram, tolerant key lookup, ratios.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/summarize.py")
}

fn python_available() -> bool {
    Command::new("python3")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

fn run(args: &[&str]) -> String {
    let out = Command::new("python3")
        .arg(script())
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rtmaster-bench-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// 100 samples: 10 at 5 us, 80 at 10 us, 9 at 50 us, 1 beyond the 100 us range.
fn histogram() -> String {
    let mut text = String::new();
    for us in 0..100 {
        let n = match us {
            5 => 10,
            10 => 80,
            50 => 9,
            _ => 0,
        };
        text.push_str(&format!("{us:06} {n:06}\n"));
    }
    text.push_str("# Total: 000000099\n# Min Latencies: 00005\n# Avg Latencies: 00012\n");
    text.push_str("# Max Latencies: 00250\n# Histogram Overflows: 00001\n");
    text
}

#[test]
fn percentiles_come_from_the_histogram_and_overflow_is_not_guessed() {
    if !python_available() {
        eprintln!("SKIPPED: python3 not found");
        return;
    }
    let dir = temp_dir("hist");
    let hist = dir.join("h.hist");
    std::fs::write(&hist, histogram()).unwrap();
    let v: Value =
        serde_json::from_str(&run(&["hist", hist.to_str().unwrap(), "period_us=1000"])).unwrap();
    assert_eq!(v["samples"], 100);
    assert_eq!(v["p50_us"], 10);
    assert_eq!(v["p99_us"], 50);
    assert_eq!(
        v["p999_us"], ">=100",
        "the 99.9th sample lies in the overflow"
    );
    assert_eq!(v["max_us"], 250);
    assert_eq!(v["period_us"], 1000);
    assert_eq!(v["kind"], "cyclictest");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn inspect_keys_are_found_nested_or_dotted_and_missing_ones_are_listed() {
    if !python_available() {
        eprintln!("SKIPPED: python3 not found");
        return;
    }
    let dir = temp_dir("inspect");
    let doc = serde_json::json!({
        "timing": {
            "wake_latency_us": {"p50": 20.0, "p99": 100.0, "p999": 300.0, "max": 900.0},
            "compute_us.p50": 4.0
        },
        "wkc.incomplete": 2,
        "wkc": {"complete": 59998, "zero": 0},
        "deadline_misses": 3
    });
    let file = dir.join("inspect.json");
    std::fs::write(&file, doc.to_string()).unwrap();
    let v: Value = serde_json::from_str(&run(&["inspect", file.to_str().unwrap()])).unwrap();
    assert_eq!(v["wake_p50_us"], 20.0);
    assert_eq!(v["wake_p999_us"], 300.0);
    assert_eq!(v["compute_p50_us"], 4.0);
    assert_eq!(v["wkc_incomplete"], 2);
    assert_eq!(v["wkc_complete"], 59998);
    assert_eq!(v["deadline_misses"], 3);
    let missing: Vec<&str> = v["missing_keys"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap())
        .collect();
    assert!(missing.contains(&"round_trip_p50_us"));
    assert!(!missing.contains(&"wake_p50_us"));

    // The table puts the run next to its baseline: ratios 20/10 at p50 and 100/50 at p99.
    let results = dir.join("results");
    std::fs::create_dir_all(&results).unwrap();
    let hist = dir.join("h.hist");
    std::fs::write(&hist, histogram()).unwrap();
    std::fs::write(
        results.join("cyclictest-1khz-idle.json"),
        run(&["hist", hist.to_str().unwrap()]),
    )
    .unwrap();
    std::fs::write(
        results.join("rtmaster-6j-1khz-idle.json"),
        run(&[
            "inspect",
            file.to_str().unwrap(),
            "baseline=cyclictest-1khz-idle",
        ]),
    )
    .unwrap();
    let table = run(&["table", results.to_str().unwrap()]);
    let row = table
        .lines()
        .find(|l| l.starts_with("| rtmaster-6j-1khz-idle"))
        .expect(&table);
    assert!(row.contains("| 2.00 | 2.00 |"), "{row}");
    let _ = std::fs::remove_dir_all(&dir);
}
