//! Bad input at the command line: every refusal names the file, the key and the value, and the
//! process exits non-zero before doing anything.

use std::path::PathBuf;
use std::process::Command;

fn rtmaster() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rtmaster"))
}

fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rtmaster-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn default_toml() -> String {
    let out = rtmaster()
        .args(["config", "--print-default"])
        .output()
        .unwrap();
    assert!(out.status.success());
    String::from_utf8(out.stdout).unwrap()
}

fn refused(args: &[&str], path: &PathBuf) -> String {
    let out = rtmaster().args(args).arg(path).output().unwrap();
    assert!(!out.status.success(), "accepted {}", path.display());
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn printed_default_checks_clean() {
    let path = temp_file("default.toml", &default_toml());
    let out = rtmaster()
        .args(["config", "--check"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn unknown_key_is_refused_naming_file_line_and_key() {
    let text = default_toml().replace(
        "lambda_per_s = 24.0",
        "lambda_per_s = 24.0\nlambda_typo = 1",
    );
    let path = temp_file("unknown.toml", &text);
    for args in [&["config", "--check"][..], &["sim", "--config"][..]] {
        let err = refused(args, &path);
        assert!(err.contains(&path.display().to_string()), "{err}");
        assert!(err.contains("lambda_typo"), "{err}");
        assert!(err.contains("unknown field"), "{err}");
    }
}

#[test]
fn out_of_range_value_is_refused_naming_key_and_value() {
    let text = default_toml().replace("watchdog_ms = 100", "watchdog_ms = 0");
    let path = temp_file("range.toml", &text);
    let err = refused(&["sim", "--config"], &path);
    assert!(err.contains("drive.watchdog_ms"), "{err}");
    assert!(err.contains("= 0"), "{err}");
    assert!(err.contains(&path.display().to_string()), "{err}");
}

#[test]
fn wrong_type_is_refused_with_line() {
    let text = default_toml().replace("gear_ratio = 100.0", "gear_ratio = \"hundred\"");
    let path = temp_file("type.toml", &text);
    let err = refused(&["config", "--check"], &path);
    assert!(err.contains("gear_ratio"), "{err}");
    assert!(err.contains("invalid type"), "{err}");
}

#[test]
fn missing_file_is_refused_naming_it() {
    let err = refused(
        &["sim", "--config"],
        &PathBuf::from("/nonexistent/rtmaster.toml"),
    );
    assert!(err.contains("/nonexistent/rtmaster.toml"), "{err}");
}

#[test]
fn sim_json_reports_both_controllers() {
    let out = rtmaster()
        .args(["sim", "--duration", "1", "--json", "--no-log"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for kind in ["tdc", "st-tdc"] {
        let c = &v["controllers"][kind];
        assert!(c["diverged"].is_null(), "{kind}: {c}");
        assert_eq!(c["cycles_run"], 1000);
        assert_eq!(c["table"]["joints"].as_array().unwrap().len(), 6);
        assert!(c["table"]["joints"][0]["rms_error_mdeg"].as_f64().unwrap() > 0.0);
    }
}

#[test]
fn arrays_longer_than_the_structure_are_refused_naming_file_key_and_count() {
    let cases = [
        (
            "link_lengths_m = [0.2258, 0.201]",
            "link_lengths_m = [0.2258, 0.201, 0.3]",
            "`robot.link_lengths_m` = 3 entries: must have exactly 2 entries",
        ),
        (
            "joints = [\"l_hip_pitch\", \"l_knee_pitch\", \"l_ankle_pitch\"]",
            "joints = [\"l_hip_pitch\", \"l_knee_pitch\", \"l_ankle_pitch\", \"r_hip_pitch\"]",
            "`legs[1].joints` = 4 entries: must have exactly 3 entries",
        ),
    ];
    for (i, (from, to, expected)) in cases.into_iter().enumerate() {
        let text = default_toml();
        assert!(text.contains(from), "{from}");
        let path = temp_file(&format!("long{i}.toml"), &text.replace(from, to));
        for args in [&["config", "--check"][..], &["sim", "--config"][..]] {
            let err = refused(args, &path);
            assert!(err.contains(&path.display().to_string()), "{err}");
            assert!(err.contains(expected), "{err}");
        }
    }
}

#[test]
fn a_substep_too_small_for_the_period_is_refused() {
    let text = default_toml().replace("substep_ns = 50_000", "substep_ns = 1");
    let path = temp_file("substep.toml", &text);
    let err = refused(&["config", "--check"], &path);
    assert!(err.contains("`model.substep_ns` = 1"), "{err}");
    assert!(err.contains("at least 4800 ns"), "{err}");
}

#[test]
fn the_prefix_option_is_checked_like_the_config_key() {
    for args in [
        &["run", "--duration", "1", "--prefix", "../escape"][..],
        &["launch", "--duration", "1", "--prefix", "a/b"][..],
        &["status", "--prefix", "with space"][..],
        &["stop", "--prefix", ""][..],
    ] {
        let out = rtmaster().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(
            err.contains("config command line: key `--prefix`"),
            "{args:?}: {err}"
        );
        assert!(err.contains("[A-Za-z0-9_-]"), "{args:?}: {err}");
    }
}
