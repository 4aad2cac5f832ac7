//! Behaviour of the whole closed loop: the judged figures, divergence reporting.

use super::*;
use rtmaster_shared::config::ControllerKind;

fn run(cfg: &Config, kind: ControllerKind) -> SimOutcome {
    simulate(cfg, kind, &DivergenceCheck::default(), &mut |_| {})
}

#[test]
fn paper_scenario_reproduces_table_1_ordering_and_gain_range() {
    let cfg = Config::default_config();
    let st = run(&cfg, ControllerKind::StTdc);
    let tdc = run(&cfg, ControllerKind::Tdc);
    assert!(
        st.divergence.is_none() && tdc.divergence.is_none(),
        "{:?} {:?}",
        st.divergence,
        tdc.divergence
    );
    assert_eq!(st.cycles_run, 24_000);
    for (s, t) in st.table.joints.iter().zip(&tdc.table.joints) {
        assert!(
            s.rms_error_mdeg < t.rms_error_mdeg,
            "{}: ST-TDC {} ≥ TDC {}",
            s.joint,
            s.rms_error_mdeg,
            t.rms_error_mdeg
        );
        assert!(
            s.rms_error_transient_mdeg > t.rms_error_transient_mdeg,
            "{}: transient",
            s.joint
        );
        assert!(
            (0.01..=0.05).contains(&s.gain_at_0_5_s_kgm2),
            "{}: gain {}",
            s.joint,
            s.gain_at_0_5_s_kgm2
        );
    }
}

#[test]
fn tdc_matches_the_independent_reference_simulation() {
    // docs/control-notes.md: TDC in scenario paper, RMS after 0.5 s 6.42 / 5.43 / 3.87 ·10⁻³ deg (±0.01 by
    // encoder seed); a model of the same leg must land within a few tens of percent.
    let tdc = run(&Config::default_config(), ControllerKind::Tdc);
    for (row, reference) in tdc.table.joints.iter().zip([6.42, 5.43, 3.87]) {
        let ratio = row.rms_error_mdeg / reference;
        assert!(
            (0.8..1.25).contains(&ratio),
            "{}: {} vs {reference}",
            row.joint,
            row.rms_error_mdeg
        );
    }
}

#[test]
fn runaway_gain_is_reported_as_divergence_with_time_and_joint() {
    // s in deg/s from the raw velocity: δ sits far below one velocity count and the gain runs away.
    let mut cfg = Config::default_config();
    cfg.controller.st_tdc.adaptation_filter_hz = 0.0;
    cfg.controller.st_tdc.gain_ceiling_kgm2 = [0.0; 3];
    cfg.cycle.duration_s = 3.0;
    let out = run(&cfg, ControllerKind::StTdc);
    let d = out.divergence.expect("the raw deg/s reading must diverge");
    assert_eq!(d.reason, "gain-past-stability-bound");
    assert!(d.value > d.bound);
    assert!(d.time_s > 0.0 && d.time_s < 3.0);
    assert!(cfg.find_joint(&d.joint).is_some());
    assert_eq!(out.cycles_run, d.cycle);
}

#[test]
fn gain_ceiling_keeps_the_90_s_run_stable_where_the_paper_law_diverges() {
    let mut cfg = Config::default_config();
    cfg.cycle.duration_s = 90.0;
    let capped = run(&cfg, ControllerKind::StTdc);
    assert!(capped.divergence.is_none(), "{:?}", capped.divergence);
    cfg.controller.st_tdc.gain_ceiling_kgm2 = [0.0; 3];
    let free = run(&cfg, ControllerKind::StTdc);
    let d = free
        .divergence
        .expect("without a ceiling the gain ratchets past the stability bound");
    assert_eq!(d.reason, "gain-past-stability-bound");
}

#[test]
fn error_bound_catches_a_leg_the_controller_cannot_hold() {
    // A torque limit far below gravity's load: the leg falls, the error grows past the bound.
    let mut cfg =
        Config::default_config().with_scenario(rtmaster_shared::config::ScenarioName::Upright);
    for d in &mut cfg.robot.drives {
        d.torque_limit_nm = 0.05;
    }
    cfg.cycle.duration_s = 5.0;
    let out = run(&cfg, ControllerKind::Tdc);
    let d = out.divergence.expect("must diverge");
    assert_eq!(d.reason, "error-past-bound");
}

#[test]
fn same_configuration_gives_bit_identical_runs() {
    let mut cfg = Config::default_config();
    cfg.cycle.duration_s = 2.0;
    let collect = || {
        let mut v = Vec::new();
        simulate(
            &cfg,
            ControllerKind::StTdc,
            &DivergenceCheck::default(),
            &mut |r| v.push(*r),
        );
        v
    };
    assert_eq!(collect(), collect());
}
