//! Issue 16 part 1: at 80 columns every line of every `--help`, of `launch`'s and `sim`'s output
//! and of `inspect`'s summary fits, paths aside (`status`, `slaves`, `pdo` and `gains` are checked
//! against a running daemon in ops_inspect_bus.rs).

use rtmaster_system_tests::*;
use std::process::Command;

const SUBCOMMANDS: [&str; 15] = [
    "run", "launch", "sim", "sweep", "inspect", "recover", "salvage", "config", "status", "stop",
    "slaves", "pdo", "reset", "state", "gains",
];

fn too_wide(text: &str) -> Vec<String> {
    text.lines()
        .filter(|l| l.chars().count() > 80)
        .map(|l| format!("{} columns: {l:?}", l.chars().count()))
        .collect()
}

fn output(args: &[&str]) -> std::process::Output {
    Command::new(rtmaster_bin())
        .args(args)
        .env("COLUMNS", "80")
        .output()
        .expect("run rtmaster")
}

#[test]
fn every_help_fits_80_columns() {
    let mut wide = Vec::new();
    let mut all: Vec<Vec<&str>> = vec![vec!["--help"], vec!["-h"]];
    for c in SUBCOMMANDS {
        all.push(vec![c, "--help"]);
        all.push(vec![c, "-h"]);
    }
    for args in all {
        let out = output(&args);
        assert!(out.status.success(), "{args:?}");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("Usage:"), "{args:?}: {text}");
        wide.extend(
            too_wide(&text)
                .into_iter()
                .map(|w| format!("{args:?}: {w}")),
        );
    }
    assert!(wide.is_empty(), "{}", wide.join("\n"));
}

#[test]
fn launch_fits_80_columns() {
    let _serial = serial();
    let dir = temp_dir("ops_widths");
    let prefix = unique_prefix("ops_widths");
    let logs = dir.join("runs");
    let out = Command::new(rtmaster_bin())
        .args([
            "launch",
            "--duration",
            "1",
            "--controller",
            "tdc",
            "--prefix",
            &prefix,
        ])
        .arg("--log-dir")
        .arg(&logs)
        .env("COLUMNS", "80")
        .output()
        .expect("launch");
    let launch = String::from_utf8_lossy(&out.stdout).into_owned();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "{launch}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut wide = too_wide(&launch);
    // The log path is the one thing that may not fit: it is as long as the folder it names.
    wide.retain(|w| !w.contains(logs.to_str().unwrap()));
    assert!(wide.is_empty(), "{}", wide.join("\n"));
}

#[test]
fn sim_and_inspect_fit_80_columns() {
    let dir = temp_dir("ops_widths_sim");
    let out = Command::new(rtmaster_bin())
        .args([
            "sim",
            "--duration",
            "1",
            "--controller",
            "st-tdc",
            "--log-dir",
        ])
        .arg(&dir)
        .env("COLUMNS", "80")
        .output()
        .expect("sim");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sim = String::from_utf8_lossy(&out.stdout).into_owned();
    let session = mcap_files(&dir)
        .first()
        .and_then(|f| f.parent().map(|p| p.to_path_buf()))
        .expect("a session");
    let out = output(&["inspect", session.to_str().unwrap()]);
    assert!(out.status.success());
    let inspect = String::from_utf8_lossy(&out.stdout).into_owned();
    let out = output(&["inspect", dir.to_str().unwrap()]);
    assert!(out.status.success());
    let sessions = String::from_utf8_lossy(&out.stdout).into_owned();
    let mut wide = Vec::new();
    for (what, text) in [
        ("sim", &sim),
        ("inspect", &inspect),
        ("inspect root", &sessions),
    ] {
        wide.extend(too_wide(text).into_iter().map(|w| format!("{what}: {w}")));
    }
    // Paths are the one thing that may not fit: as long as the folder they name.
    wide.retain(|w| !w.contains(dir.to_str().unwrap()));
    let _ = std::fs::remove_dir_all(&dir);
    assert!(wide.is_empty(), "{}", wide.join("\n"));
}
