//! Issue 6, the log's disk full: a 2 MiB tmpfs as the log folder. Control carries on, the logger
//! raises an alarm, and what was written is readable (inspect) and recoverable.
//! Needs root (mount); without it the test says why and fails rather than pretending.

use rtmaster_system_tests::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// A tmpfs mounted on a fresh folder; unmounted (and removed) on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(name: &str, size: &str) -> Tmpfs {
        let dir = temp_dir(name);
        let st = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .status()
            .expect("run mount");
        assert!(
            st.success(),
            "mount -t tmpfs needs root (this test cannot run unprivileged)"
        );
        Tmpfs(dir)
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn check_written_prefix(dir: &Path) -> (u64, String) {
    let files = mcap_files(dir);
    assert!(
        !files.is_empty(),
        "something was logged under {}",
        dir.display()
    );
    let s = inspect_json(&files[0]).expect("inspect reads the file written so far");
    let cycles = s["cycles_logged"].as_u64().unwrap_or(0);
    assert!(cycles > 0, "{s}");
    // recover onto a disk with room
    let out = std::env::temp_dir().join(format!("{}.mcap", unique_prefix("rel_disk_rec")));
    let r = Command::new(rtmaster_bin())
        .arg("recover")
        .arg(&files[0])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let rec = inspect_json(&out).expect("inspect reads the recovered copy");
    assert_eq!(rec["complete"], true, "{rec}");
    let _ = std::fs::remove_file(out);
    (
        cycles,
        format!("complete={} cycles={cycles}", s["complete"]),
    )
}

/// `sim` (the logger wired today): 30 s of ST-TDC into 2 MiB. The simulation runs to the end and
/// exits reporting the failed log; stderr carries the ALARM; the prefix on disk is readable.
#[test]
fn sim_log_disk_full_alarm_control_completes_file_readable() {
    let _serial = serial();
    let fs = Tmpfs::mount("rel_disk_sim", "2m");
    let mut p = Watched::spawn(
        "sim",
        Command::new(rtmaster_bin())
            .args(["sim", "--controller", "st-tdc", "--duration", "60", "--log"])
            .arg(&fs.0),
    );
    let (st, out) = p.wait_timeout(Duration::from_secs(60));
    let err = p.stderr_text();
    let alarm = err.lines().find(|l| l.contains("ALARM")).map(String::from);
    let (cycles, what) = check_written_prefix(&fs.0);
    eprintln!(
        "MEASURED sim disk full (2 MiB): exit {:?}; alarm {alarm:?}; on disk {what} of 60000",
        st.code()
    );
    assert!(alarm.is_some(), "the logger raises an alarm: {err}");
    assert!(
        alarm
            .as_deref()
            .is_some_and(|a| a.contains("the disk is full")),
        "the alarm names the cause: {alarm:?}"
    );
    assert!(cycles < 60_000, "the disk really filled");
    assert!(
        out.contains("st-tdc") || err.contains("finishing the log"),
        "the simulation ran to its end and reported: {out}\n{err}"
    );
}

/// `rtmaster run` with its log on a 2 MiB tmpfs: the run completes its trajectory, the alarm is
/// raised, status keeps answering, what was written is readable.
#[test]
fn run_log_disk_full_alarm_control_carries_on_file_readable() {
    let _serial = serial();
    let fs = Tmpfs::mount("rel_disk_run", "2m");
    let prefix = unique_prefix("rel_disk_run");
    let mut d = Watched::spawn(
        "rtmaster",
        Command::new(rtmaster_bin())
            .args([
                "run",
                "--duration",
                "15",
                "--controller",
                "tdc",
                "--prefix",
                &prefix,
            ])
            .arg("--log-dir")
            .arg(&fs.0),
    );
    let _emus: Vec<Watched> = joint_names()
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    let alarm = poll(Duration::from_secs(25), || d.line_with("ALARM"));
    let status = status_raw(&prefix);
    let (st, out) = d.wait_timeout(Duration::from_secs(40));
    let (cycles, what) = check_written_prefix(&fs.0);
    eprintln!(
        "MEASURED run disk full (2 MiB): exit {:?}; alarm {alarm:?}; on disk {what}",
        st.code()
    );
    assert!(
        alarm.is_some(),
        "the logger raises an alarm: {}",
        d.stderr_text()
    );
    assert!(status.is_some(), "the daemon still answers after the alarm");
    assert!(
        out.contains("(15000 control cycles"),
        "control carried on to the end: {out}"
    );
    assert!(cycles < 15_000, "the disk really filled");
}
