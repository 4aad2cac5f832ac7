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

#[test]
fn arrays_longer_or_shorter_than_the_structure_are_refused_naming_the_key() {
    let cases = [
        (
            "link_lengths_m = [0.2258, 0.201]",
            "link_lengths_m = [0.2258, 0.201, 0.1]",
            "robot.link_lengths_m",
            "3 entries",
            "exactly 2",
        ),
        (
            "joints = [\"r_hip_pitch\", \"r_knee_pitch\", \"r_ankle_pitch\"]",
            "joints = [\"r_hip_pitch\", \"r_knee_pitch\", \"r_ankle_pitch\", \"l_hip_pitch\"]",
            "legs[0].joints",
            "4 entries",
            "exactly 3",
        ),
        (
            "gain_kgm2 = [0.0185, 0.0154, 0.0154]",
            "gain_kgm2 = [0.0185, 0.0154, 0.0154, 0.0154]",
            "controller.tdc.gain_kgm2",
            "4 entries",
            "exactly 3",
        ),
        (
            "kappa = [0.2, 0.2, 0.2]",
            "kappa = [0.2, 0.2]",
            // Too short is the parser's error, with line and column.
            "kappa",
            "invalid length 2",
            "expected an array of length 3",
        ),
    ];
    for (from, to, key, value, reason) in cases {
        assert!(DEFAULT_TOML.contains(from), "{from}");
        let e = with(|t| t.replacen(from, to, 1)).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("test.toml"), "{msg}");
        assert!(msg.contains(key), "{key}: {msg}");
        assert!(msg.contains(value) && msg.contains(reason), "{msg}");
    }
    // A leg of 64 joints.
    let many: Vec<String> = (0..64).map(|i| format!("\"j{i}\"")).collect();
    let e = with(|t| {
        t.replacen(
            "joints = [\"r_hip_pitch\", \"r_knee_pitch\", \"r_ankle_pitch\"]",
            &format!("joints = [{}]", many.join(", ")),
            1,
        )
    })
    .unwrap_err();
    assert_eq!(
        e,
        ConfigError::Invalid {
            file: "test.toml".into(),
            key: "legs[0].joints".into(),
            value: "64 entries".into(),
            reason: "must have exactly 3 entries".into()
        }
    );
}

#[test]
fn leg_names_are_unique() {
    let e = with(|t| t.replace("name = \"left\"", "name = \"right\"")).unwrap_err();
    assert!(e.to_string().contains("legs[1].name"), "{e}");
    assert!(e.to_string().contains("unique"), "{e}");
}

#[test]
fn substep_is_bounded_so_the_emulators_physics_stays_inside_the_period() {
    let e = with(|t| t.replace("substep_ns = 50_000", "substep_ns = 1")).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("model.substep_ns` = 1"), "{msg}");
    assert!(msg.contains("at least 4800 ns for 6 joints"), "{msg}");
    // 4 µs divides the period but 6 legs' worth of emulators would take > 1/4 of it.
    assert!(with(|t| t.replace("substep_ns = 50_000", "substep_ns = 4_000")).is_err());
    assert!(with(|t| t.replace("substep_ns = 50_000", "substep_ns = 5_000")).is_ok());
    // The bound: physics per period within a quarter of it, whatever the period.
    for joints in [3, 6, 12] {
        let substeps_per_ms = 1_000_000 / min_substep_ns(joints);
        let cost_ns = joints as u64 * substeps_per_ms * validate::LEG_SUBSTEP_COST_NS;
        assert!(cost_ns <= 250_000, "{joints} joints: {cost_ns} ns per 1 ms");
    }
}

#[test]
fn the_command_line_prefix_obeys_the_config_rule() {
    let mut c = Config::default_config();
    c.override_service_prefix("bench-2").unwrap();
    assert_eq!(c.bus.service_prefix, "bench-2");
    for bad in ["", "a/b", "../x", "with space", &"x".repeat(65)] {
        let e = c.override_service_prefix(bad).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("command line") && msg.contains("--prefix"),
            "{msg}"
        );
        assert!(msg.contains("[A-Za-z0-9_-]"), "{msg}");
        assert_eq!(c.bus.service_prefix, "bench-2", "unchanged");
    }
}

#[test]
fn realtime_wake_settings_are_bounded_and_optional() {
    let e = with(|t| t.replace("wake_spin_us = 0 ", "wake_spin_us = 1000 ")).unwrap_err();
    assert!(e.to_string().contains("realtime.wake_spin_us"), "{e}");
    let e =
        with(|t| t.replace("cpu_latency_limit_us = 0 ", "cpu_latency_limit_us = -2 ")).unwrap_err();
    assert!(
        e.to_string().contains("realtime.cpu_latency_limit_us"),
        "{e}"
    );
    // Configuration files written before the three keys existed still load, with the defaults.
    let old = with(|t| {
        t.lines()
            .filter(|l| {
                !l.starts_with("wake_spin_us")
                    && !l.starts_with("cpu_latency_limit_us")
                    && !l.starts_with("idle_poll")
            })
            .collect::<Vec<_>>()
            .join("\n")
    })
    .expect("a file without the optional keys");
    assert_eq!(
        (
            old.realtime.cpu_latency_limit_us,
            old.realtime.wake_spin_us,
            old.realtime.idle_poll
        ),
        (0, 0, false)
    );
}

#[test]
fn the_live_table_is_optional_checked_and_needs_the_log() {
    let cfg = Config::default_config();
    assert!(!cfg.live.enabled, "off by default");
    assert_eq!(cfg.live.listen, "127.0.0.1:8765");
    let without = DEFAULT_TOML.split("\n[live]").next().unwrap().to_string();
    assert_eq!(
        Config::from_toml_str(&without, "old.toml").unwrap().live,
        LiveConfig::default(),
        "a file written before the table existed still loads"
    );
    let e =
        with(|t| t.replace("listen = \"127.0.0.1:8765\"", "listen = \"localhost\"")).unwrap_err();
    assert!(
        e.to_string().contains("live.listen") && e.to_string().contains("localhost"),
        "{e}"
    );
    let e = with(|t| {
        t.replace(
            "enabled = false                   # or",
            "enabled = true # or",
        )
        .replace(
            "dir = \"runs\"\nenabled = true",
            "dir = \"runs\"\nenabled = false",
        )
    })
    .unwrap_err();
    assert!(e.to_string().contains("live.enabled"), "{e}");
}

#[test]
fn the_setpoint_hold_is_bounded_and_defaults_to_the_mean_of_8() {
    for bad in ["0", "17"] {
        let e = with(|t| {
            t.replace(
                "hold_mean_of_setpoints = 8",
                &format!("hold_mean_of_setpoints = {bad}"),
            )
        })
        .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("drive.hold_mean_of_setpoints") && msg.contains(bad),
            "{msg}"
        );
    }
    // A configuration written before the key existed still loads, with the default.
    let c = with(|t| t.replace("hold_mean_of_setpoints = 8\n", "")).unwrap();
    assert_eq!(c.drive.hold_mean_of_setpoints, 8);
}

#[test]
fn ethercat_pdo_assignment_and_drive_identities_are_checked_by_key() {
    let bus = |extra: &str| {
        with(|t| t.replace("interface = \"\"", &format!("interface = \"\"\n{extra}")))
    };
    let c = bus("rx_pdos = [0x1601]\ntx_pdos = [0x1A01]").unwrap();
    assert_eq!(
        (c.bus.rx_pdos.as_slice(), c.bus.tx_pdos.as_slice()),
        (&[0x1601u16][..], &[0x1A01u16][..])
    );
    assert!(
        Config::default_config().bus.drive_identity.is_empty(),
        "software drives by default"
    );
    let e = bus("rx_pdos = [0x1A00]").unwrap_err().to_string();
    assert!(
        e.contains("bus.rx_pdos[0]") && e.contains("0x1A00") && e.contains("RxPDO"),
        "{e}"
    );
    let e = bus("tx_pdos = [0x1A00, 0x1A01, 0x1A02, 0x1A03, 0x1A04]")
        .unwrap_err()
        .to_string();
    assert!(e.contains("bus.tx_pdos") && e.contains("at most 4"), "{e}");
    let one = "{ vendor_id = 0x2, product_code = 0x6002, revision = 0x10 }";
    let e = bus(&format!("drive_identity = [{one}]"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bus.drive_identity") && e.contains("one per joint (6)"),
        "{e}"
    );
    let six = [one; 6].join(", ");
    let c = bus(&format!("drive_identity = [{six}]")).unwrap();
    assert_eq!(c.bus.drive_identity[5].product_code, 0x6002);
    assert_eq!(c.bus.drive_identity[0].revision, Some(0x10));
    let back = Config::from_toml_str(&c.to_toml_string(), "roundtrip").unwrap();
    assert_eq!(
        back, c,
        "written into every log's configuration, read back the same"
    );
    let e = bus("drive_identity = [{ vendor = 1 }]")
        .unwrap_err()
        .to_string();
    assert!(e.contains("vendor"), "{e}");
}
