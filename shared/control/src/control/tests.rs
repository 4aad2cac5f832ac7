use super::*;
use crate::config::GainLaw;
use crate::trajectory::Setpoint;

const L: f64 = 1e-3;
const LAMBDA: f64 = 24.0;

/// docs/control-notes.md: summing eq. (12) with constant M̄ telescopes the acceleration terms, leaving the
/// discrete PID τ_k = τ_0 + (M̄/L)[(ė_k − ė_0) + 2λ(e_k − e_0) + λ² L Σ_{j=1..k} e_j] for a fixed
/// setpoint, i.e. K_D = M̄/L, K_P = 2λM̄/L, K_I = λ²M̄/L — whatever the measurements are.
#[test]
fn tdc_with_constant_gain_is_a_discrete_pid() {
    let m_bar = 0.0185;
    let mut law = JointLaw::new(Gain::Constant(m_bar), LAMBDA, L, 1.0);
    let sp = Setpoint {
        q_rad: 0.01,
        qd_rad_s: 0.0,
        qdd_rad_s2: 0.0,
    };
    // An arbitrary measurement sequence (a deterministic pseudo-random walk in encoder-sized steps).
    let mut q = 0.0;
    let mut x: u64 = 12345;
    let first = law.step(&sp, q);
    let (e0, edot0, tau0) = (first.error_rad, first.error_rate_rad_s, first.torque_nm);
    let mut sum_e = 0.0;
    for _ in 0..5000 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        q += ((x >> 33) as f64 / (1u64 << 31) as f64 - 0.45) * 7.67e-5;
        let out = law.step(&sp, q);
        sum_e += out.error_rad;
        let pid = tau0
            + (m_bar / L)
                * ((out.error_rate_rad_s - edot0)
                    + 2.0 * LAMBDA * (out.error_rad - e0)
                    + LAMBDA * LAMBDA * L * sum_e);
        assert!(
            (out.torque_nm - pid).abs() <= 1e-9 * pid.abs().max(1.0),
            "{} vs {pid}",
            out.torque_nm
        );
    }
    // Hip gains as printed in the notes: K_D 18.5, K_P 888, K_I 10 656.
    assert!((m_bar / L - 18.5).abs() < 1e-9);
    assert!((2.0 * LAMBDA * m_bar / L - 888.0).abs() < 1e-9);
    assert!((LAMBDA * LAMBDA * m_bar / L - 10_656.0).abs() < 1e-9);
}

fn params(law: GainLaw, alpha: f64) -> GainParams {
    GainParams {
        kappa: 0.2,
        delta: 0.015,
        sigma: 5e-5,
        ceiling: 0.0,
        law,
        filter_alpha: alpha,
        period_s: L,
    }
}

#[test]
fn gain_stays_on_its_floor_inside_the_dead_band() {
    let mut g = AdaptiveGain::new(params(GainLaw::Clamped, 1.0), 5e-5);
    for _ in 0..1000 {
        assert_eq!(g.update(0.01), 5e-5);
        assert_eq!(g.update(-0.01), 5e-5);
    }
}

#[test]
fn gain_rises_above_delta_and_decays_below_at_kappa_abs_s() {
    let mut g = AdaptiveGain::new(params(GainLaw::Clamped, 1.0), 5e-5);
    let mut m = 5e-5;
    for _ in 0..100 {
        let got = g.update(-2.0);
        m += L * 0.2 * 2.0;
        assert!((got - m).abs() < 1e-15);
    }
    let high = g.gain();
    for _ in 0..10 {
        let got = g.update(0.005);
        m -= L * 0.2 * 0.005;
        assert!((got - m).abs() < 1e-15);
    }
    assert!(g.gain() < high);
}

#[test]
fn literal_law_grows_at_sigma_from_below_the_floor() {
    let mut g = AdaptiveGain::new(params(GainLaw::Literal, 1.0), 0.0);
    for k in 1..=10 {
        // While m ≤ σ, ṁ = σ whatever s is.
        assert!((g.update(100.0) - k as f64 * L * 5e-5).abs() < 1e-18);
    }
}

#[test]
fn adaptation_filter_is_first_order_low_pass() {
    let alpha = GainParams::filter_alpha_for(5.0, L);
    assert!((alpha - (1.0 - (-std::f64::consts::TAU * 5.0 * L).exp())).abs() < 1e-15);
    let mut g = AdaptiveGain::new(params(GainLaw::Clamped, alpha), 5e-5);
    let mut m = 5e-5;
    for n in 1..=400 {
        g.update(1.0);
        let s_f: f64 = 1.0 - (1.0 - alpha).powi(n);
        assert!((g.s_adapt() - s_f).abs() < 1e-12);
        let sgn = if s_f > 0.015 { 1.0 } else { -1.0 };
        m = (m + L * 0.2 * s_f * sgn).max(5e-5);
        assert!((g.gain() - m).abs() < 1e-12, "step {n}");
    }
    // A filtered s of 0.01 stays below δ for good; raw, a single 1.0 sample would push the gain up.
    let mut slow = AdaptiveGain::new(params(GainLaw::Clamped, alpha), 5e-5);
    slow.update(0.01);
    assert_eq!(slow.gain(), 5e-5);
}

#[test]
fn gain_ceiling_caps_the_gain() {
    let mut p = params(GainLaw::Clamped, 1.0);
    p.ceiling = 0.001;
    let mut g = AdaptiveGain::new(p, 5e-5);
    for _ in 0..1000 {
        g.update(50.0);
    }
    assert_eq!(g.gain(), 0.001);
}

#[test]
fn bank_saturates_quantises_and_reports_non_finite_output() {
    let cfg = Config::default_config();
    let mut bank = ControllerBank::new(&cfg, ControllerKind::Tdc);
    let n = cfg.joint_count();
    let mut torque = [0.0; MAX_JOINTS];
    let mut diag = [JointCycle::default(); MAX_JOINTS];
    bank.step(0, &[0; MAX_JOINTS][..n], &mut torque[..n], &mut diag[..n])
        .unwrap();
    // A huge error saturates at the drive limit.
    let far = [-400_000; MAX_JOINTS];
    bank.step(1, &far[..n], &mut torque[..n], &mut diag[..n])
        .unwrap();
    assert_eq!(torque[0], 40.0);
    assert_eq!(torque[2], 20.0);
    let res = cfg.drive.torque_resolution_nm;
    for t in &torque[..n] {
        assert!(((t / res).round() * res - t).abs() < 1e-15);
    }
    // A non-finite gain is a fault naming the joint; its torque is 0.
    let mut bad = cfg.clone();
    bad.controller.st_tdc.initial_gain_kgm2 = f64::INFINITY;
    bad.controller.st_tdc.gain_ceiling_kgm2 = [0.0; 3];
    let mut bank = ControllerBank::new(&bad, ControllerKind::StTdc);
    let err = bank
        .step(0, &[0; MAX_JOINTS][..n], &mut torque[..n], &mut diag[..n])
        .unwrap_err();
    assert_eq!(err.joint, 0);
    assert_eq!(torque[0], 0.0);
}

/// A joint tracking a constant velocity exactly: a skipped deadline (k jumps by 3) must not look
/// like a velocity error or an acceleration, and a stale sample must hold the torque.
#[test]
fn skipped_cycles_and_stale_samples_do_not_kick_the_torque() {
    let v = 0.2; // rad/s
    let sp_at = |k: u64| Setpoint {
        q_rad: v * k as f64 * L,
        qd_rad_s: v,
        qdd_rad_s2: 0.0,
    };
    let mut law = JointLaw::new(Gain::Constant(0.0185), LAMBDA, L, 1.0);
    for k in 0..10 {
        law.step(&sp_at(k), v * k as f64 * L);
    }
    // The last sample was at k = 9; the next comes three periods later.
    let out = law.step_after(&sp_at(12), v * 12.0 * L, 3);
    assert!(
        out.error_rate_rad_s.abs() < 1e-9,
        "velocity error {}",
        out.error_rate_rad_s
    );
    assert!(
        out.accel_rad_s2.abs() < 1e-6,
        "acceleration spike {}",
        out.accel_rad_s2
    );
    // Dividing by L instead would have read 3× the velocity.
    let mut naive = JointLaw::new(Gain::Constant(0.0185), LAMBDA, L, 1.0);
    for k in 0..10 {
        naive.step(&sp_at(k), v * k as f64 * L);
    }
    assert!(naive.step(&sp_at(12), v * 12.0 * L).accel_rad_s2.abs() > 100.0);
    // A stale sample holds the torque.
    let held = law.hold();
    assert_eq!(held, out.torque_nm);

    let cfg = Config::default_config();
    let n = cfg.joint_count();
    let mut bank = ControllerBank::new(&cfg, ControllerKind::StTdc);
    let mut torque = [0.0; MAX_JOINTS];
    let mut diag = [JointCycle::default(); MAX_JOINTS];
    for k in 0..50 {
        bank.step(k, &[0; MAX_JOINTS][..n], &mut torque[..n], &mut diag[..n])
            .unwrap();
    }
    let before = torque;
    let gain_before = bank.gain_kgm2(1);
    // Joint 1's newest sample is the one already used (latched at 49): stale.
    let mut samples = [None; MAX_JOINTS];
    for (j, s) in samples[..n].iter_mut().enumerate() {
        *s = Some(Sample {
            counts: 0,
            latch_k: if j == 1 { 49 } else { 50 },
        });
    }
    bank.step_latched(50, &samples[..n], &mut torque[..n], &mut diag[..n])
        .unwrap();
    assert_eq!(torque[1], before[1], "a stale joint's torque is held");
    assert_eq!(
        bank.gain_kgm2(1),
        gain_before,
        "a stale joint's gain does not move"
    );
}

/// After a stall the sample in hand was latched before it. Compared with the desired state at its
/// latch instant it shows the true tracking error (here: none, the joint follows q_d exactly);
/// compared with the desired state at the master's cycle index it would show the distance the
/// trajectory moved during the stall as error.
#[test]
fn a_sample_latched_before_a_stall_is_judged_at_its_latch_instant() {
    let cfg = Config::default_config();
    let n = cfg.joint_count();
    let tr = crate::trajectory::Quintic::from_config(&cfg.trajectory);
    let enc: Vec<crate::model::Encoder> = (0..n)
        .map(|j| crate::model::Encoder::for_joint(&cfg, j))
        .collect();
    let counts_at = |j: usize, k: u64| enc[j].counts(tr.sample(k as f64 * L).q_rad);
    let sample = |k_latch: u64| -> Vec<Option<Sample>> {
        (0..n)
            .map(|j| {
                Some(Sample {
                    counts: counts_at(j, k_latch),
                    latch_k: k_latch,
                })
            })
            .collect()
    };
    let mut bank = ControllerBank::new(&cfg, ControllerKind::Tdc);
    let mut torque = [0.0; MAX_JOINTS];
    let mut diag = [JointCycle::default(); MAX_JOINTS];
    // Mid-move (1.5 s: the fastest point, 0.218 rad/s), on time.
    for k in 1400..1500 {
        bank.step_latched(k, &sample(k), &mut torque[..n], &mut diag[..n])
            .unwrap();
    }
    let quantum = enc[0].resolution_rad();
    // The master wakes 8 periods late: the sample in hand is the one latched at 1500.
    bank.step_latched(1508, &sample(1500), &mut torque[..n], &mut diag[..n])
        .unwrap();
    let moved = tr.sample(1.508).q_rad - tr.sample(1.5).q_rad;
    assert!(moved > 100.0 * quantum, "the trajectory moved {moved} rad");
    for d in &diag[..n] {
        assert!(d.error_rad.abs() <= quantum, "error {} rad", d.error_rad);
        assert_eq!(d.q_des_rad, tr.sample(1.5).q_rad);
        assert_eq!(
            d.qdd_des_rad_s2,
            tr.sample(1.508).qdd_rad_s2,
            "feed-forward for now"
        );
    }
    // The next sample comes 9 periods after the previous one: velocity from the real spacing.
    bank.step_latched(1509, &sample(1509), &mut torque[..n], &mut diag[..n])
        .unwrap();
    for d in &diag[..n] {
        assert!(d.error_rad.abs() <= quantum);
        assert!(
            (d.qd_meas_rad_s - tr.sample(1.5045).qd_rad_s).abs() < 2.0 * quantum / (9.0 * L),
            "velocity {} over 9 periods",
            d.qd_meas_rad_s
        );
    }
}

/// A joint re-entering control starts from where it stands: no error, no jump in torque.
#[test]
fn reentry_starts_from_where_the_joint_stands() {
    let cfg = Config::default_config();
    let n = cfg.joint_count();
    let mut bank = ControllerBank::new(&cfg, ControllerKind::Tdc);
    let mut torque = [0.0; MAX_JOINTS];
    let mut diag = [JointCycle::default(); MAX_JOINTS];
    // The trajectory is at 10° (1.5 s); the joint was stopped at 0.
    let held = Sample {
        counts: 0,
        latch_k: 1500,
    };
    for j in 0..n {
        bank.reenter(j, held);
    }
    bank.step_latched(1500, &vec![Some(held); n], &mut torque[..n], &mut diag[..n])
        .unwrap();
    for j in 0..n {
        assert!(diag[j].error_rad.abs() < 1e-12, "{:?}", diag[j]);
        assert!(diag[j].qd_des_rad_s.abs() < 1e-12);
        assert!(torque[j].abs() < 1e-3, "joint {j}: {} N·m", torque[j]);
    }
    // Jumping onto the trajectory instead: a 10° error at once.
    let mut jump = cfg.clone();
    jump.controller.reentry_s = 0.0;
    let mut bank = ControllerBank::new(&jump, ControllerKind::Tdc);
    bank.reenter(0, held);
    bank.step_latched(1500, &vec![Some(held); n], &mut torque[..n], &mut diag[..n])
        .unwrap();
    assert!(diag[0].error_rad > 0.17);
    assert!(torque[0].abs() > 1.0, "{} N·m", torque[0]);
}

/// PD + gravity compensation, eq. (G1): a leg standing still on its setpoint gets exactly the
/// gravity torque, and that torque is the gradient of the leg's potential energy (an independent
/// derivation: central differences of `energy_j` at rest); an error adds K_p·e, a velocity K_d·ė.
#[test]
fn pd_gravity_holds_a_still_leg_with_the_gradient_of_its_potential() {
    use crate::model::LegDynamics;
    use nalgebra::Vector3;
    let mut cfg = Config::default_config();
    cfg = cfg.with_scenario(crate::config::ScenarioName::Upright);
    let dynamics = LegDynamics::from_config(&cfg);
    let q = [0.3, -0.4, 0.2];
    let mut pd = PdGravity::new(&cfg);
    let input = |q_rad: f64, q_des: f64| JointInput {
        setpoint: Setpoint {
            q_rad: q_des,
            qd_rad_s: 0.0,
            qdd_rad_s2: 0.0,
        },
        qdd_ff_rad_s2: 0.0,
        q_rad,
        gap: 1,
    };
    let n = cfg.joint_count();
    let mut inputs = [None; MAX_JOINTS];
    for s in 0..3 {
        inputs[s] = Some(input(q[s], q[s]));
    }
    let mut out = [LawOutput::default(); MAX_JOINTS];
    pd.update(&inputs[..n], &mut out[..n]);
    let h = 1e-6;
    for s in 0..3 {
        let mut plus = Vector3::from(q);
        let mut minus = Vector3::from(q);
        plus[s] += h;
        minus[s] -= h;
        let zero = Vector3::zeros();
        let grad = (dynamics.energy_j(&plus, &zero) - dynamics.energy_j(&minus, &zero)) / (2.0 * h);
        assert!(
            (out[s].torque_nm - grad).abs() < 1e-6 * grad.abs().max(1.0),
            "joint {s}: {} N·m against dV/dq {grad}",
            out[s].torque_nm
        );
        assert!(grad.abs() > 0.01, "gravity acts on joint {s}: {grad}");
    }
    // One period later the hip is 0.01 rad below its setpoint, having moved 0.001 rad.
    let g0 = out[0].torque_nm;
    let kp = cfg.controller.pd_gravity.kp_nm_per_rad[0];
    let kd = cfg.controller.pd_gravity.kd_nms_per_rad[0];
    inputs[0] = Some(input(q[0] + 0.001, q[0] + 0.011));
    pd.update(&inputs[..n], &mut out[..n]);
    let g1 = dynamics.gravity(&Vector3::new(q[0] + 0.001, q[1], q[2]))[0];
    let expected = kp * 0.01 + kd * (-0.001 / L) + g1;
    assert!(
        (out[0].torque_nm - expected).abs() < 1e-9,
        "{} vs {expected}",
        out[0].torque_nm
    );
    assert!(g1 != g0);
}

/// The seam: every kind builds, and a controller the bank drives holds a joint without a fresh
/// sample at the torque it applied last.
#[test]
fn every_controller_kind_builds_and_holds_without_a_fresh_sample() {
    let cfg = Config::default_config();
    let n = cfg.joint_count();
    for kind in ControllerKind::ALL {
        let mut bank = ControllerBank::new(&cfg, kind);
        let mut torque = [0.0; MAX_JOINTS];
        let mut diag = [JointCycle::default(); MAX_JOINTS];
        let s = |k| {
            Some(Sample {
                counts: -2000,
                latch_k: k,
            })
        };
        bank.step_latched(
            0,
            &[s(0); MAX_JOINTS][..n],
            &mut torque[..n],
            &mut diag[..n],
        )
        .unwrap();
        bank.step_latched(
            1,
            &[s(1); MAX_JOINTS][..n],
            &mut torque[..n],
            &mut diag[..n],
        )
        .unwrap();
        let applied = torque;
        assert!(
            applied[..n].iter().all(|t| t.is_finite() && *t != 0.0),
            "{kind:?}: {applied:?}"
        );
        // The same sample again: stale, so held.
        bank.step_latched(
            2,
            &[s(1); MAX_JOINTS][..n],
            &mut torque[..n],
            &mut diag[..n],
        )
        .unwrap();
        assert_eq!(torque[..n], applied[..n], "{kind:?}");
        assert_eq!(kind.as_str().parse::<ControllerKind>(), Ok(kind));
        assert_eq!(ControllerKind::from_code(kind.code()), Some(kind));
    }
}
