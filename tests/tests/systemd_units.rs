//! The shipped systemd units: `systemd-analyze verify` accepts them without a single warning, and
//! their real-time settings agree with `[realtime]` of the default configuration.
//!
//! `verify` resolves every `ExecStart=` binary and every dependency, so it runs against a temporary
//! root holding the distribution's unit directory, the three units in `/etc/systemd/system` and
//! placeholder executables at the `ExecStart=` paths. It needs no running systemd.

use rtmaster_shared::config::Config;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;

const UNITS: [&str; 3] = [
    "rtmaster.service",
    "joint-emulator@.service",
    "rtmaster.target",
];
const BINARIES: [&str; 2] = ["/usr/local/bin/rtmaster", "/usr/local/bin/joint-emulator"];

fn units_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../systemd")
}

fn systemd_analyze_available() -> bool {
    match Command::new("systemd-analyze").arg("--version").output() {
        Ok(out) => out.status.success(),
        Err(_) => false,
    }
}

/// A temporary root: distribution units, ours, and executable placeholders for `ExecStart=`.
struct FakeRoot(PathBuf);

impl FakeRoot {
    fn new() -> FakeRoot {
        let root = std::env::temp_dir().join(format!("rtmaster-units-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let system_units = ["/usr/lib/systemd/system", "/lib/systemd/system"]
            .into_iter()
            .map(Path::new)
            .find(|p| p.join("sysinit.target").exists())
            .expect("systemd-analyze is installed but no distribution unit directory was found");
        let dest = root.join("usr/lib/systemd");
        std::fs::create_dir_all(&dest).unwrap();
        // `cp -a` keeps the alias symlinks of the distribution's unit directory.
        let ok = Command::new("cp")
            .arg("-a")
            .arg(system_units)
            .arg(&dest)
            .status()
            .unwrap()
            .success();
        assert!(ok, "copying {} failed", system_units.display());
        let etc = root.join("etc/systemd/system");
        std::fs::create_dir_all(&etc).unwrap();
        for unit in UNITS {
            std::fs::copy(units_dir().join(unit), etc.join(unit)).unwrap();
        }
        for bin in BINARIES {
            let path = root.join(bin.trim_start_matches('/'));
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, "#!/bin/sh\nexit 0\n").unwrap();
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        FakeRoot(root)
    }
}

impl Drop for FakeRoot {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn systemd_analyze_verify_accepts_the_units_without_warnings() {
    if !systemd_analyze_available() {
        eprintln!(
            "SKIPPED: systemd-analyze not found (apt-get install systemd); units not verified"
        );
        return;
    }
    let root = FakeRoot::new();
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(format!("--root={}", root.0.display()))
        .arg("--man=no")
        .args([
            "rtmaster.target",
            "rtmaster.service",
            "joint-emulator@r_hip_pitch.service",
        ])
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // verify reports unknown keys and out-of-range values with exit status 0: any output is a fault.
    assert!(
        out.status.success() && text.trim().is_empty(),
        "systemd-analyze verify:\n{text}"
    );
}

/// `Key=Value` assignments of one unit file, in order, comments and section headers dropped.
fn assignments(unit: &str) -> Vec<(String, String)> {
    let text = std::fs::read_to_string(units_dir().join(unit)).unwrap();
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#') && !l.starts_with('['))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect()
}

fn value(unit: &str, key: &str) -> String {
    let found: Vec<String> = assignments(unit)
        .into_iter()
        .filter(|(k, _)| k == key)
        .map(|(_, v)| v)
        .collect();
    assert_eq!(
        found.len(),
        1,
        "{unit}: expected exactly one {key}=, found {found:?}"
    );
    found.into_iter().next().unwrap()
}

#[test]
fn unit_realtime_settings_match_the_default_config() {
    let rt = Config::default_config().realtime;
    let master = "rtmaster.service";
    let joint = "joint-emulator@.service";
    for (unit, priority, cpu) in [
        (master, rt.master_priority, rt.master_cpu),
        (joint, rt.emulator_priority, rt.emulator_cpu),
    ] {
        assert_eq!(value(unit, "CPUSchedulingPolicy"), "fifo");
        assert_eq!(
            value(unit, "CPUSchedulingPriority"),
            priority.to_string(),
            "{unit}"
        );
        assert_eq!(value(unit, "CPUAffinity"), cpu.to_string(), "{unit}");
        assert_eq!(value(unit, "LimitRTPRIO"), priority.to_string(), "{unit}");
        assert_eq!(value(unit, "LimitMEMLOCK"), "infinity", "{unit}");
        assert_eq!(
            value(unit, "RemoveIPC"),
            "no",
            "{unit}: iceoryx2 shared memory"
        );
        assert_eq!(value(unit, "Restart"), "on-failure", "{unit}");
        assert_eq!(value(unit, "WantedBy"), "rtmaster.target", "{unit}");
    }
    assert!(rt.emulator_priority < rt.master_priority);
    assert_eq!(value(master, "Type"), "notify");
    assert_eq!(value(master, "NotifyAccess"), "main");
    assert!(!value(master, "WatchdogSec").is_empty());
    assert_eq!(
        value(master, "ExecStart"),
        "/usr/local/bin/rtmaster run --config /etc/rtmaster/rtmaster.toml"
    );
    assert_eq!(
        value(joint, "ExecStart"),
        "/usr/local/bin/joint-emulator --joint %i --config /etc/rtmaster/rtmaster.toml"
    );
    // Joints open the services the master creates: after it, and never without it.
    assert_eq!(value(joint, "After"), master);
    assert_eq!(value(joint, "BindsTo"), master);
    assert_eq!(value(joint, "PartOf"), master);
    assert_eq!(value("rtmaster.target", "Wants"), master);
}
