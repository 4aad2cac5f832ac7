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

/// Per joint: RMS of e over records with `from ≤ cycle`, 10⁻³ deg; and the whole run's table.
fn run_gapped(
    cfg: &Config,
    kind: ControllerKind,
    gaps: &[Gap],
    from: u64,
) -> (SimOutcome, Vec<f64>) {
    let n = cfg.joint_count();
    let (mut sum, mut count) = (vec![0.0; n], 0u64);
    let opts = SimOptions {
        delay_substeps: 0,
        gaps,
    };
    let o = simulate_with(cfg, kind, &DivergenceCheck::default(), &opts, &mut |r| {
        if r.cycle >= from {
            count += 1;
            for (s, j) in sum.iter_mut().zip(r.joints()) {
                *s += j.error_rad * j.error_rad;
            }
        }
    });
    let rms = sum
        .iter()
        .map(|s| (s / count.max(1) as f64).sqrt().to_degrees() * 1e3)
        .collect();
    (o, rms)
}

/// Issue 11: a stall of the master (no cycle for N periods while the leg moves on with its drives
/// holding) costs no tracking beyond the physics of the hold, because the law times its samples by
/// their latch and the drives hold the mean of their recent setpoints (joint-emulator/src/hold.rs).
/// Gaps of 1, 3 and 8 periods at rest, accelerating, at full speed, decelerating.
#[test]
fn gaps_of_up_to_8_periods_barely_change_the_tracking() {
    let cfg = Config::default_config();
    for kind in [ControllerKind::Tdc, ControllerKind::StTdc] {
        let base = run(&cfg, kind);
        for periods in [1, 3, 8] {
            for at in [700, 2000, 4500, 12300] {
                let gaps = [Gap { at, periods }];
                let (o, _) = run_gapped(&cfg, kind, &gaps, 0);
                assert!(o.divergence.is_none(), "{kind:?} gap {periods}@{at}");
                for (g, b) in o.table.joints.iter().zip(&base.table.joints) {
                    let ratio = g.rms_error_mdeg / b.rms_error_mdeg;
                    let extra_peak = g.peak_error_mdeg - b.peak_error_mdeg;
                    eprintln!(
                        "MEASURED {kind:?} gap {periods} at {at}: {} RMS ×{ratio:.3}, peak {extra_peak:+.2} mdeg",
                        g.joint
                    );
                    assert!(
                        extra_peak < 10.0,
                        "{kind:?} gap {periods}@{at} {}: peak +{extra_peak}",
                        g.joint
                    );
                    assert!(
                        ratio < 1.1,
                        "{kind:?} gap {periods}@{at} {}: RMS ×{ratio}",
                        g.joint
                    );
                }
            }
        }
    }
}

/// The other side of the test above: drives that hold their *last* setpoint
/// (`drive.hold_mean_of_setpoints = 1`) hold whatever extreme of ST-TDC's cycle-to-cycle chatter
/// came last, and an 8-period gap at 12.3 s (mid-move) then costs l_knee far more than 10 %.
#[test]
fn holding_the_last_setpoint_through_8_periods_costs_st_tdc_its_accuracy() {
    let mut cfg = Config::default_config();
    cfg.drive.hold_mean_of_setpoints = 1;
    let base = run(&cfg, ControllerKind::StTdc);
    let gaps = [Gap {
        at: 12300,
        periods: 8,
    }];
    let (o, _) = run_gapped(&cfg, ControllerKind::StTdc, &gaps, 0);
    let worst = o
        .table
        .joints
        .iter()
        .zip(&base.table.joints)
        .map(|(g, b)| g.rms_error_mdeg / b.rms_error_mdeg)
        .fold(0.0, f64::max);
    eprintln!("MEASURED ST-TDC, last-setpoint hold, gap 8 at 12300: worst RMS ×{worst:.3}");
    assert!(worst > 1.3, "worst RMS ×{worst}");
}

/// During a 20-period gap the leg drifts for real; the bound is on the reaction: from 0.3 s after
/// the gap the error is back within 1.2× that of the run without the gap, over the same window.
#[test]
fn after_a_20_period_gap_the_controller_recovers_within_0_3_s() {
    let cfg = Config::default_config();
    for kind in [ControllerKind::Tdc, ControllerKind::StTdc] {
        for at in [700, 2000, 4500, 12300] {
            let gaps = [Gap { at, periods: 20 }];
            let from = at + 20 + 300;
            let (_, base) = run_gapped(&cfg, kind, &[], from);
            let (o, gapped) = run_gapped(&cfg, kind, &gaps, from);
            assert!(o.divergence.is_none());
            for (j, (g, b)) in gapped.iter().zip(&base).enumerate() {
                eprintln!(
                    "MEASURED {kind:?} gap 20 at {at}: joint {j} RMS from +0.3 s ×{:.3}",
                    g / b
                );
                assert!(g / b < 1.2, "{kind:?} gap 20@{at} joint {j}: {g} vs {b}");
            }
        }
    }
}

/// The gap is a stretch without master cycles: no records there, and the record after it carries
/// the sample latched when the gap began (compared with the desired state of that instant).
#[test]
fn a_gap_leaves_no_records_and_uses_the_sample_latched_before_it() {
    let mut cfg = Config::default_config();
    cfg.cycle.duration_s = 2.0;
    let mut cycles = Vec::new();
    let mut after = None;
    let opts = SimOptions {
        delay_substeps: 0,
        gaps: &[Gap {
            at: 1500,
            periods: 5,
        }],
    };
    simulate_with(
        &cfg,
        ControllerKind::Tdc,
        &DivergenceCheck::default(),
        &opts,
        &mut |r| {
            cycles.push(r.cycle);
            if r.cycle == 1505 {
                after = Some(*r);
            }
        },
    );
    assert!(cycles.contains(&1499) && cycles.contains(&1505));
    assert!((1500..1505).all(|k| !cycles.contains(&k)));
    let r = after.unwrap();
    let tr = rtmaster_shared::trajectory::Quintic::from_config(&cfg.trajectory);
    assert_eq!(r.joints[0].q_des_rad, tr.sample(1.5).q_rad);
    assert_eq!(r.missed_deadlines_total, 5);
}

/// `sim` runs the master's own loop over the in-process bus (docs/design.md, "In-process
/// transport"). Its tables equal the ones `sim` printed before, when it had a loop of its own:
/// recorded with that build's `rtmaster sim --json` (testdata/recorded_tables.json, commands in
/// its `command` fields), compared here number for number.
#[test]
fn sim_over_the_master_equals_the_recorded_tables() {
    let recorded: serde_json::Value =
        serde_json::from_str(include_str!("testdata/recorded_tables.json")).unwrap();
    for case in recorded["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let mut cfg = Config::default_config();
        let mut gaps = Vec::new();
        let mut delay_us = 0.0;
        match name {
            "paper-24s" => {}
            "upright-3s" => {
                cfg = cfg.with_scenario(rtmaster_shared::config::ScenarioName::Upright);
                cfg.cycle.duration_s = 3.0;
            }
            "gaps-delay-6s" => {
                cfg.cycle.duration_s = 6.0;
                // Recorded when drives held their last setpoint through a gap (since then the mean
                // of the last 8 by default, joint-emulator/src/hold.rs): the record pins that rule.
                cfg.drive.hold_mean_of_setpoints = 1;
                gaps = vec![
                    Gap {
                        at: 1500,
                        periods: 8,
                    },
                    Gap {
                        at: 4000,
                        periods: 3,
                    },
                ];
                delay_us = 100.0;
            }
            "no-ceiling-delay-diverges" => {
                cfg.cycle.duration_s = 15.0;
                cfg.controller.st_tdc.gain_ceiling_kgm2 = [0.0; 3];
                delay_us = 250.0;
            }
            other => panic!("unknown recorded case {other}"),
        }
        let delay_substeps = (delay_us * 1e3 / cfg.model.substep_ns as f64).round() as u32;
        let out = &case["output"];
        for (kind_name, expected) in out["controllers"].as_object().unwrap() {
            let kind: ControllerKind = kind_name.parse().unwrap();
            let opts = SimOptions {
                delay_substeps,
                gaps: &gaps,
            };
            let o = simulate_with(&cfg, kind, &DivergenceCheck::default(), &opts, &mut |_| {});
            let got = report::json(&cfg, &[&o], 0.0);
            // Both sides printed by serde_json from an f64 and parsed back the same way: equal
            // values mean equal f64.
            let got: serde_json::Value =
                serde_json::from_str(&got["controllers"][kind_name].to_string()).unwrap();
            assert_eq!(&got, expected, "{name}, {kind_name}");
        }
    }
}
