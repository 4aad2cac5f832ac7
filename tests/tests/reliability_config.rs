//! Issue 6, malformed or inconsistent configuration given to `run` and `launch` (the daemon and the
//! main job; `sim` and `config --check` are covered in daemon/tests/cli_config.rs): refused before
//! anything starts, the message names the file, the key and the value.

use rtmaster_system_tests::*;
use std::process::Command;

struct Case {
    name: &'static str,
    edit: (&'static str, &'static str),
    /// Texts the refusal must contain (besides the file path).
    expect: &'static [&'static str],
}

const CASES: &[Case] = &[
    Case {
        name: "unknown_key",
        edit: ("watchdog_ms = 100", "watchdog_ms = 100\nwatchdog_typo = 5"),
        expect: &["watchdog_typo", "unknown field"],
    },
    Case {
        name: "out_of_range",
        edit: ("lost_after_silence_ms = 50", "lost_after_silence_ms = 0"),
        expect: &["bus.lost_after_silence_ms", "0"],
    },
    Case {
        name: "wrong_type",
        edit: ("encoder_bits = 13", "encoder_bits = \"thirteen\""),
        expect: &["encoder_bits", "invalid type"],
    },
    Case {
        name: "duplicate_joint",
        edit: (
            "joints = [\"l_hip_pitch\", \"l_knee_pitch\", \"l_ankle_pitch\"]",
            "joints = [\"r_hip_pitch\", \"l_knee_pitch\", \"l_ankle_pitch\"]",
        ),
        expect: &["r_hip_pitch", "unique"],
    },
    Case {
        name: "watchdog_shorter_than_two_periods",
        edit: ("watchdog_ms = 100", "watchdog_ms = 1"),
        expect: &["drive.watchdog_ms", "1", "two periods"],
    },
    Case {
        name: "not_toml",
        edit: ("[drive]", "[drive"),
        expect: &["drive"],
    },
];

#[test]
fn run_and_launch_refuse_bad_configuration_naming_file_key_and_value() {
    let dir = temp_dir("rel_cfg");
    let mut lines = Vec::new();
    for c in CASES {
        let path = config_with(&dir, &format!("{}.toml", c.name), &[c.edit]);
        for sub in ["run", "launch"] {
            let prefix = unique_prefix(&format!("rel_cfg_{sub}"));
            let out = Command::new(rtmaster_bin())
                .args([sub, "--duration", "1", "--prefix", &prefix, "--config"])
                .arg(&path)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{sub} accepted {}: {err}", c.name);
            assert!(
                err.contains(&path.display().to_string()),
                "{sub} {}: names the file: {err}",
                c.name
            );
            for e in c.expect {
                assert!(err.contains(e), "{sub} {}: names {e:?}: {err}", c.name);
            }
            assert!(
                status_raw(&prefix).is_none(),
                "{sub} {}: nothing started on the prefix",
                c.name
            );
            assert!(
                out.stdout.is_empty(),
                "{sub} {}: no run output: {}",
                c.name,
                String::from_utf8_lossy(&out.stdout)
            );
            if sub == "run" {
                lines.push(format!("{}: {}", c.name, err.trim()));
            }
        }
    }
    eprintln!("MEASURED refusals:\n{}", lines.join("\n"));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn run_and_launch_refuse_a_missing_config_file() {
    for sub in ["run", "launch"] {
        let out = Command::new(rtmaster_bin())
            .args([
                sub,
                "--duration",
                "1",
                "--config",
                "/nonexistent/rtmaster.toml",
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(err.contains("/nonexistent/rtmaster.toml"), "{sub}: {err}");
    }
}

/// Issue 13.4: `joint-emulator --prefix` obeys the rule of `bus.service_prefix`, as `run`'s and
/// `launch`'s `--prefix` do: refused before it claims a slot or opens a port, naming the flag and
/// the value (both the standalone binary and `rtmaster joint-emulator`).
#[test]
fn the_emulators_prefix_option_is_checked_like_the_config_key() {
    for bad in ["../escape", "a/b", "with space", ""] {
        for mut cmd in [Command::new(emulator_bin()), {
            let mut c = Command::new(rtmaster_bin());
            c.arg("joint-emulator");
            c
        }] {
            let out = cmd
                .args(["--joint", "r_hip_pitch", "--prefix", bad])
                .output()
                .expect("joint-emulator");
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(1), "{bad:?}: {err}");
            assert!(
                err.contains("`--prefix`")
                    && err.contains(&format!("{bad:?}"))
                    && err.contains("[A-Za-z0-9_-]"),
                "{bad:?}: names the flag, the value and the rule: {err}"
            );
            assert!(!err.contains(": ready"), "{err}");
        }
    }
}
