use super::*;

fn with(edit: impl Fn(&str) -> String) -> Result<Config, ConfigError> {
    Config::from_toml_str(&edit(DEFAULT_TOML), "test.toml")
}

#[test]
fn default_parses_and_has_two_legs_of_three_pitch_joints() {
    let c = Config::default_config();
    let names: Vec<_> = c.joint_names().collect();
    assert_eq!(
        names,
        [
            "r_hip_pitch",
            "r_knee_pitch",
            "r_ankle_pitch",
            "l_hip_pitch",
            "l_knee_pitch",
            "l_ankle_pitch"
        ]
    );
    assert_eq!(c.cycle.period_ns, 1_000_000);
    assert_eq!(c.controller.kind, ControllerKind::StTdc);
    assert_eq!(c.cycle_count(), 24_000);
    assert!((c.encoder_resolution_rad() - 7.669_903_939e-6).abs() < 1e-14);
    assert!((c.effective_gravity_mps2() - 0.981).abs() < 1e-12);
    assert_eq!(c.find_joint("l_knee_pitch"), Some((1, 1)));
}

#[test]
fn default_round_trips_through_toml() {
    let c = Config::default_config();
    let back = Config::from_toml_str(&c.to_toml_string(), "roundtrip").unwrap();
    assert_eq!(c, back);
}

#[test]
fn upright_scenario_has_full_gravity() {
    let c = Config::default_config().with_scenario(ScenarioName::Upright);
    assert_eq!(c.effective_gravity_mps2(), 9.81);
}

#[test]
fn unknown_key_is_named_with_file_and_line() {
    let e =
        with(|t| t.replace("lambda_per_s = 24.0", "lambda_per_s = 24.0\nlamda = 3")).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, ConfigError::Parse { .. }), "{msg}");
    assert!(msg.contains("test.toml:"), "{msg}");
    assert!(msg.contains("lamda"), "{msg}");
}

#[test]
fn wrong_type_is_named() {
    let e = with(|t| t.replace("period_ns = 1_000_000", "period_ns = \"fast\"")).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, ConfigError::Parse { .. }), "{msg}");
    assert!(msg.contains("test.toml:"), "{msg}");
    assert!(
        msg.contains("period_ns") || msg.contains("integer"),
        "{msg}"
    );
}

#[test]
fn out_of_range_value_names_key_and_value() {
    let e = with(|t| t.replace("lambda_per_s = 24.0", "lambda_per_s = -1.0")).unwrap_err();
    assert_eq!(
        e,
        ConfigError::Invalid {
            file: "test.toml".into(),
            key: "controller.lambda_per_s".into(),
            value: "-1".into(),
            reason: "must lie in [0.001, 10000]".into()
        }
    );
}

#[test]
fn inconsistent_keys_are_refused() {
    let e = with(|t| t.replace("substep_ns = 50_000", "substep_ns = 30_000")).unwrap_err();
    assert!(e.to_string().contains("model.substep_ns"), "{e}");
    let e = with(|t| t.replace("emulator_priority = 70", "emulator_priority = 85")).unwrap_err();
    assert!(e.to_string().contains("realtime.emulator_priority"), "{e}");
    let e = with(|t| t.replace("\"l_hip_pitch\"", "\"r_hip_pitch\"")).unwrap_err();
    assert!(e.to_string().contains("legs[1].joints[0]"), "{e}");
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let e = Config::load(std::path::Path::new("/nonexistent/rt.toml")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/rt.toml"), "{e}");
}

#[test]
fn syntax_error_reports_line() {
    let e = with(|t| t.replace("[cycle]", "[cycle")).unwrap_err();
    match e {
        ConfigError::Parse { line, .. } => assert!(line > 1),
        other => panic!("{other}"),
    }
}
