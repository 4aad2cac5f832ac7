//! Issue 6, both cores loaded for the whole run (stress-ng --cpu 2 if installed, else two spinning
//! threads of this test): no crash, misses counted and consistent, a run that misses deadlines says
//! so in its events.

use rtmaster_system_tests::*;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// CPU load on every core until dropped.
enum Load {
    StressNg(Watched),
    Spin(Arc<AtomicBool>, Vec<std::thread::JoinHandle<()>>),
}

impl Load {
    fn start() -> Load {
        let have = Command::new("stress-ng")
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success());
        if have {
            return Load::StressNg(Watched::spawn(
                "stress-ng",
                Command::new("stress-ng").args(["--cpu", "2", "--timeout", "20s", "-q"]),
            ));
        }
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..2)
            .map(|_| {
                let s = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !s.load(Ordering::Relaxed) {
                        x = std::hint::black_box(
                            x.wrapping_mul(6364136223846793005).wrapping_add(1),
                        );
                    }
                })
            })
            .collect();
        Load::Spin(stop, threads)
    }
    fn what(&self) -> &'static str {
        match self {
            Load::StressNg(_) => "stress-ng --cpu 2",
            Load::Spin(..) => "2 spinning threads (stress-ng not installed)",
        }
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        match self {
            Load::Spin(stop, threads) => {
                stop.store(true, Ordering::Relaxed);
                for t in threads.drain(..) {
                    let _ = t.join();
                }
            }
            // SIGTERM lets stress-ng stop its workers (SIGKILL of the parent would orphan them).
            Load::StressNg(p) => {
                p.signal(libc::SIGTERM);
                let _ = p.wait_timeout(Duration::from_secs(5));
            }
        }
    }
}

fn numbers(line: &str) -> Vec<u64> {
    line.split(|c: char| !c.is_ascii_digit() && c != '.')
        .filter(|t| !t.is_empty() && !t.contains('.'))
        .filter_map(|t| t.parse().ok())
        .collect()
}

#[test]
fn loaded_cores_no_crash_misses_counted_and_reported() {
    let _serial = serial();
    let load = Load::start();
    std::thread::sleep(Duration::from_millis(300));
    let prefix = unique_prefix("rel_load");
    let out = rtmaster()
        .args([
            "launch",
            "--duration",
            "3",
            "--controller",
            "tdc",
            "--prefix",
            &prefix,
        ])
        .output()
        .unwrap();
    let what = load.what();
    drop(load);
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code().is_some(),
        "no crash (killed by a signal?): {err}"
    );
    // 0: completed; 5: completed, but the load interrupted control (a quick stop), said so.
    assert!(
        matches!(out.status.code(), Some(0) | Some(5)),
        "the loaded run completes: {text}\n{err}"
    );
    let head = text.lines().find(|l| l.contains(" cycles (")).unwrap();
    let cycles = numbers(head)[0];
    let wkc = text
        .lines()
        .find(|l| l.starts_with("WKC complete"))
        .unwrap();
    // "WKC complete 96.129 % (2980), incomplete 18, zero 102; missed deadlines 26; log drops 0"
    let n = numbers(wkc);
    let (complete, incomplete, zero, missed) = (n[0], n[1], n[2], n[3]);
    let events = text.lines().find(|l| l.starts_with("events: ")).unwrap();
    let reports = numbers(events)[3];
    eprintln!(
        "MEASURED under {what}: {cycles} cycles; WKC complete {complete} incomplete {incomplete} zero {zero}; missed deadlines {missed} in {reports} reports; {}",
        text.lines()
            .find(|l| l.starts_with("wake latency"))
            .unwrap_or("")
    );
    assert_eq!(
        complete + incomplete + zero + missed,
        cycles,
        "every cycle is judged or counted as missed: {text}"
    );
    assert_eq!(
        missed > 0,
        reports > 0,
        "missed deadlines are reported as events: {text}"
    );
    assert!(reports <= missed);
}
