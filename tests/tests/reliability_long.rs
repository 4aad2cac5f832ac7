//! Issue 6, a long run: no growth of memory or file descriptors, counters consistent.
//! Too long for CI: ignored by default. Run it with
//! `RTMASTER_LONG_RUN_S=600 cargo test --release -p rtmaster-system-tests --test reliability_long -- --ignored --nocapture`
//! (default 600 s). The log rotates every `RTMASTER_LONG_ROTATE_S` (default 60 s), so the run
//! crosses many rotations: an MCAP file's chunk index grows with the file (≈ 415 B per flush,
//! `logger_memory.rs`) and must be reused, not added to, by the next file. A run without rotation
//! (`RTMASTER_LONG_ROTATE_S=3600`) shows the in-file growth instead.

use rtmaster_system_tests::*;
use std::process::Command;
use std::time::{Duration, Instant};

/// Growth allowed between the sample after warm-up and the last one (page-cache noise, stdio).
const RSS_SLACK_KIB: u64 = 1024;

#[test]
#[ignore = "long run (RTMASTER_LONG_RUN_S, default 600 s)"]
fn long_run_has_flat_memory_and_descriptors_and_consistent_counters() {
    let secs: u64 = std::env::var("RTMASTER_LONG_RUN_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(600);
    let rotate_s: u64 = std::env::var("RTMASTER_LONG_ROTATE_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    let warmup = (secs / 20).clamp(5, 30);
    let prefix = unique_prefix("rel_long");
    let logs = temp_dir("rel_long");
    let config = config_with(
        &logs,
        "long.toml",
        &[(
            "rotate_interval_s = 3600",
            &format!("rotate_interval_s = {rotate_s}"),
        )],
    );
    let joints = joint_names();
    let mut d = Watched::spawn(
        "rtmaster",
        Command::new(rtmaster_bin())
            .args(["run", "--duration", &secs.to_string(), "--prefix", &prefix])
            .arg("--config")
            .arg(&config)
            .arg("--log-dir")
            .arg(&logs),
    );
    let emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, Some(&config)))
        .collect();
    poll(Duration::from_secs(20), || {
        status_raw(&prefix).filter(|s| s.contains("phase=running"))
    })
    .expect("the run starts");
    let mut pids = vec![("rtmaster".to_string(), d.pid())];
    pids.extend(emus.iter().map(|e| (e.name.clone(), e.pid())));
    let start = Instant::now();
    let mut first: Vec<Option<(u64, usize)>> = vec![None; pids.len()];
    let mut last = first.clone();
    let mut max_rss = vec![0u64; pids.len()];
    let mut consistency_checks = 0;
    while start.elapsed() < Duration::from_secs(secs.saturating_sub(5)) {
        std::thread::sleep(Duration::from_secs(5));
        let t = start.elapsed().as_secs();
        for (i, (_, pid)) in pids.iter().enumerate() {
            let Some(v) = rss_kib_and_fds(*pid) else {
                continue;
            };
            if t >= warmup && first[i].is_none() {
                first[i] = Some(v);
            }
            last[i] = Some(v);
            max_rss[i] = max_rss[i].max(v.0);
        }
        if let Some(tab) = status_table(&prefix) {
            let w = wkc_counts(&tab).unwrap();
            let cycle: u64 = tab
                .split(", cycle ")
                .nth(1)
                .and_then(|s| s.split_whitespace().next())
                .and_then(|s| s.parse().ok())
                .unwrap();
            // Every cycle k is either judged (one WKC verdict) or skipped as a missed deadline;
            // the verdict is counted before board.cycle = k is stored: the sum is k+1 or k+2.
            let judged = w[0] + w[1] + w[2] + w[3];
            assert!(
                judged == cycle + 1 || judged == cycle + 2,
                "WKC verdicts + missed deadlines {judged} vs cycle {cycle}: {tab}"
            );
            consistency_checks += 1;
            eprintln!(
                "t={t:>4}s cycle={cycle} wkc={w:?} daemon={:?} emu0={:?}",
                last[0], last[1]
            );
        }
    }
    let (st, out) = d.wait_timeout(Duration::from_secs(30));
    // Report everything first, then judge (a 10-minute run should not stop at the first finding).
    let mut growth = Vec::new();
    for (i, (name, _)) in pids.iter().enumerate() {
        let (a, b) = (first[i].unwrap(), last[i].unwrap());
        eprintln!(
            "MEASURED long run {secs} s (rotation {rotate_s} s, judged from {warmup} s): {name}: RSS {} → {} KiB (max {}), fds {} → {}",
            a.0, b.0, max_rss[i], a.1, b.1
        );
        if b.0 > a.0 + RSS_SLACK_KIB || b.1 > a.1 {
            growth.push(format!("{name}: RSS/fds grew {a:?} → {b:?}"));
        }
    }
    assert!(consistency_checks >= 2);
    eprintln!("daemon summary:\n{out}");
    assert!(st.success(), "the long run completes: {}", d.stderr_text());
    // The log against the daemon's own counters (when this build's `run` writes MCAP).
    let nums = |prefix: &str| -> Vec<u64> {
        out.lines()
            .find(|l| l.contains(prefix))
            .unwrap_or_else(|| panic!("{prefix:?} in {out}"))
            .split(|c: char| !c.is_ascii_digit() && c != '.')
            .filter(|t| !t.is_empty() && !t.contains('.'))
            .filter_map(|t| t.parse().ok())
            .collect()
    };
    let cycles = nums(" cycles (")[0];
    let w = nums("WKC complete");
    let files = mcap_files(&logs);
    if files.is_empty() {
        eprintln!(
            "MEASURED long run log: none written by this build (`run` without the MCAP logger)"
        );
    } else {
        let s = inspect_json(files[0].parent().unwrap()).expect("inspect the long run's log");
        let g = |k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{k} in {s}"));
        eprintln!(
            "MEASURED long run log: {} files, complete {}, cycles logged {} + missing {} vs daemon {cycles}; WKC {}/{}/{} vs {}/{}/{}; missed {} vs {}; drops {}",
            files.len(),
            s["complete"],
            g("cycles_logged"),
            g("cycles_missing"),
            g("wkc_complete"),
            g("wkc_incomplete"),
            g("wkc_zero"),
            w[0],
            w[1],
            w[2],
            g("missed_deadlines_total"),
            w[3],
            g("log_drops_total")
        );
        assert_eq!(s["complete"], true);
        assert_eq!(g("log_drops_total"), 0);
        assert_eq!(
            g("cycles_logged") + g("cycles_missing"),
            cycles - g("first_cycle")
        );
        assert_eq!(
            [g("wkc_complete"), g("wkc_incomplete"), g("wkc_zero")],
            [w[0], w[1], w[2]]
        );
        assert_eq!(g("missed_deadlines_total"), w[3]);
    }
    assert!(
        growth.is_empty(),
        "no growth of memory or descriptors: {growth:?}"
    );
    drop(emus);
    let _ = std::fs::remove_dir_all(logs);
}
