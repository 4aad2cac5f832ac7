//! `rtmaster inspect` on wrong input and on a log root, and `rtmaster config` without a flag:
//! each exit status and message, from the real binary.

use rtmaster_system_tests::{rtmaster_bin, run_ok, temp_dir};
use std::path::Path;
use std::process::{Command, Output};

fn rtmaster(args: &[&str], path: Option<&Path>) -> Output {
    let mut cmd = Command::new(rtmaster_bin());
    cmd.args(args);
    if let Some(p) = path {
        cmd.arg(p);
    }
    cmd.output().expect("rtmaster")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Two sessions (st-tdc and tdc) of 0.3 s each, written by `sim --log`.
fn log_root(test: &str) -> std::path::PathBuf {
    let dir = temp_dir(test);
    run_ok(
        Command::new(rtmaster_bin())
            .args(["sim", "--duration", "0.3", "--log"])
            .arg(&dir),
    );
    dir
}

fn one_session(root: &Path) -> std::path::PathBuf {
    std::fs::read_dir(root)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.is_dir())
        .unwrap()
}

#[test]
fn a_wrong_window_is_an_error_that_says_what_is_wrong() {
    let root = log_root("inspect-window");
    let session = one_session(&root);
    for (args, want) in [
        (
            &["--from", "5", "--to", "1"][..],
            "--from 5 is after --to 1",
        ),
        (&["--from", "NaN"][..], "--from NaN: not a time"),
        (&["--to", "inf"][..], "--to inf: not a time"),
        (
            &["--from", "11", "--to", "12.5"][..],
            "no cycle in the window --from 11 --to 12.5",
        ),
        (
            &["--from", "11", "--json"][..],
            "no cycle in the window --from 11",
        ),
    ] {
        let o = rtmaster(&[&["inspect"][..], args].concat(), Some(&session));
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
        assert!(o.stdout.is_empty(), "{args:?} printed a summary anyway");
    }
    // The empty-window message gives the span the log covers.
    let o = rtmaster(&["inspect", "--from", "11"], Some(&session));
    assert!(
        stderr(&o).contains("the log's cycles span 0.000 .. 0.299 s"),
        "{}",
        stderr(&o)
    );
    let o = rtmaster(
        &[
            "inspect",
            "--plot",
            "/nonexistent-never-written",
            "--from",
            "11",
        ],
        Some(&session),
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no cycle in the window"),
        "{}",
        stderr(&o)
    );
    // A valid window (a negative start included) works, and says the topic counts are totals.
    let text = run_ok(
        Command::new(rtmaster_bin())
            .args(["inspect", "--from", "-1", "--to", "0.1"])
            .arg(&session),
    );
    assert!(text.contains("cycles logged 101 "), "{text}");
    assert!(text.contains("messages in the whole log"), "{text}");
    let json: serde_json::Value = serde_json::from_str(&run_ok(
        Command::new(rtmaster_bin())
            .args(["inspect", "--json", "--from", "0.1"])
            .arg(&session),
    ))
    .unwrap();
    assert_eq!(json["window_s"]["from_s"], 0.1);
    assert!(json["window_s"]["to_s"].is_null());
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn inspect_on_a_log_root_lists_its_sessions() {
    let root = log_root("inspect-root");
    std::fs::create_dir(root.join("not-a-session")).unwrap();
    let text = run_ok(Command::new(rtmaster_bin()).arg("inspect").arg(&root));
    assert!(text.contains("sessions: 2"), "{text}");
    for controller in ["st-tdc", "tdc"] {
        let line = text
            .lines()
            .find(|l| l.contains(&format!("-{controller} ")) && l.ends_with("complete"))
            .unwrap_or_else(|| panic!("no complete {controller} session in\n{text}"));
        assert!(line.contains("0.3 s"), "{line}");
    }
    assert!(text.contains("not sessions: 1 folders"), "{text}");
    assert!(text.lines().all(|l| l.chars().count() <= 80), "{text}");
    let json: serde_json::Value = serde_json::from_str(&run_ok(
        Command::new(rtmaster_bin())
            .args(["inspect", "--json"])
            .arg(&root),
    ))
    .unwrap();
    let sessions = json["sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 2);
    for s in sessions {
        assert_eq!(s["complete"], true);
        assert!(
            (s["duration_s"].as_f64().unwrap() - 0.3).abs() < 1e-9,
            "{s}"
        );
        assert!(s["start_utc"].as_str().unwrap().starts_with("20"), "{s}");
    }
    // What needs one session says so instead of reading the folder as one.
    let o = rtmaster(
        &["inspect", "--plot", "/nonexistent-never-written"],
        Some(&root),
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("is a folder of sessions"),
        "{}",
        stderr(&o)
    );
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn config_without_a_flag_prints_its_help_and_exits_2() {
    let o = rtmaster(&["config"], None);
    assert_eq!(o.status.code(), Some(2));
    let help = format!("{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(
        help.contains("--print-default") && help.contains("--check"),
        "{help}"
    );
}

/// One CSV layout: `inspect --csv` without `--topic` writes the trace in the layout `sim --csv`
/// writes, header for header, with one row per logged cycle of each controller.
#[test]
fn inspect_csv_defaults_to_the_trace_layout_of_sim_csv() {
    let root = log_root("inspect-csv-default");
    let session = one_session(&root);
    let from_log = root.join("from-log.csv");
    let o = rtmaster(
        &["inspect", "--csv", from_log.to_str().unwrap()],
        Some(&session),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let from_sim = root.join("from-sim.csv");
    run_ok(
        Command::new(rtmaster_bin())
            .args(["sim", "--duration", "0.3", "--no-log", "--csv"])
            .arg(&from_sim),
    );
    let header = |p: &Path| {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .next()
            .unwrap_or_default()
            .to_string()
    };
    assert_eq!(header(&from_log), header(&from_sim));
    let rows = std::fs::read_to_string(&from_log).unwrap().lines().count() - 1;
    assert!(rows >= 300, "{rows} rows for a 0.3-s session at 1 kHz");
}
