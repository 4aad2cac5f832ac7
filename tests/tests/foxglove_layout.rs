//! `docs/foxglove-layout.json` plots fields the log carries, in the units the rest of the project
//! uses: every Plot path names a logged topic and field (and a joint that exists), and the tracking
//! error is in 10⁻³ deg like `inspect`, `sim` and the report, through Foxglove's documented
//! message-path function `.@mul(number)` (the log carries the error in rad only).

use rtmaster_shared::cdr::schema::{self, topic};
use rtmaster_shared::config::Config;

const LAYOUT: &str = include_str!("../../docs/foxglove-layout.json");

/// The fields of a topic's message definition (first definition only: nested types are not
/// plotted).
fn fields(t: &str) -> Vec<String> {
    let text = match t {
        topic::CONTROLLER_STATE => schema::CONTROLLER_STATE_MSG,
        topic::CYCLE_TIMING => schema::CYCLE_TIMING_MSG,
        // sensor_msgs/JointState
        topic::JOINT_STATES => {
            "string[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort"
        }
        other => panic!("the layout plots {other}, which rtmaster does not log"),
    };
    text.lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .filter_map(|l| l.split_whitespace().nth(1).map(str::to_string))
        .collect()
}

/// (topic, field, index, functions) of a path like `/t.f[2].@mul(3)` (topic names hold no dot).
fn parse(path: &str) -> (String, String, Option<usize>, Vec<String>) {
    let (topic, rest) = path.split_once('.').unwrap();
    let mut parts = rest.split(".@");
    let field_part = parts.next().unwrap();
    let functions = parts.map(str::to_string).collect();
    let (field, index) = match field_part.split_once('[') {
        Some((f, i)) => (
            f.to_string(),
            Some(i.trim_end_matches(']').parse().unwrap()),
        ),
        None => (field_part.to_string(), None),
    };
    (topic.to_string(), field, index, functions)
}

#[test]
fn every_plot_path_is_a_logged_field_and_the_error_is_in_millidegrees() {
    let layout: serde_json::Value = serde_json::from_str(LAYOUT).expect("the layout is JSON");
    let joints = Config::default_config().joint_count();
    let mut error_paths = 0;
    for (id, panel) in layout["configById"].as_object().unwrap() {
        let Some(paths) = panel["paths"].as_array() else {
            continue;
        };
        for p in paths {
            let path = p["value"].as_str().unwrap();
            let (t, field, index, functions) = parse(path);
            assert!(
                fields(&t).contains(&field),
                "{id}: {path}: no field {field} in {t}"
            );
            if let Some(i) = index {
                assert!(i < joints, "{id}: {path}: joint {i} of {joints}");
            }
            for f in &functions {
                assert!(
                    f == "degrees" || f.starts_with("mul("),
                    "{id}: {path}: .@{f} is not one this layout is meant to use"
                );
            }
            if field == "error_rad" {
                error_paths += 1;
                let factor: f64 = functions
                    .iter()
                    .find_map(|f| f.strip_prefix("mul(")?.strip_suffix(')')?.parse().ok())
                    .unwrap_or_else(|| panic!("{path}: the error is plotted in rad"));
                assert!(
                    (factor - 180e3 / std::f64::consts::PI).abs() < 1e-9,
                    "{path}"
                );
                assert!(
                    panel["title"].as_str().unwrap().contains("10⁻³ deg"),
                    "{id}"
                );
            }
        }
    }
    assert_eq!(error_paths, joints, "one error series per joint");
}

#[test]
fn the_path_parser_reads_what_the_layout_writes() {
    assert_eq!(
        parse("/rtmaster/controller_state.error_rad[3].@mul(2)"),
        (
            "/rtmaster/controller_state".into(),
            "error_rad".into(),
            Some(3),
            vec!["mul(2)".into()]
        )
    );
    assert_eq!(
        parse("/joint_states.position[0].@degrees"),
        (
            "/joint_states".into(),
            "position".into(),
            Some(0),
            vec!["degrees".into()]
        )
    );
    assert_eq!(
        parse("/rtmaster/cycle_timing.compute_us"),
        (
            "/rtmaster/cycle_timing".into(),
            "compute_us".into(),
            None,
            vec![]
        )
    );
}
