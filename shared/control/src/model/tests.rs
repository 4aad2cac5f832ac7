use super::*;
use crate::config::{Config, ScenarioName};
use nalgebra::Vector3;

fn upright() -> Config {
    Config::default_config().with_scenario(ScenarioName::Upright)
}

fn frictionless(mut cfg: Config) -> Config {
    for d in &mut cfg.robot.drives {
        d.coulomb_friction_nm = 0.0;
        d.viscous_friction_nms_per_rad = 0.0;
    }
    cfg
}

#[test]
fn mass_matrix_at_zero_matches_hand_computed_coman_values() {
    // docs/control-notes.md: at q = 0 without rotors diag(M) = 0.486 / 0.0856 / 0.00288, M12 = 0.183.
    let mut cfg = upright();
    for d in &mut cfg.robot.drives {
        d.reflected_rotor_inertia_kgm2 = 0.0;
    }
    let m = LegDynamics::from_config(&cfg).mass_matrix(&Vector3::zeros());
    assert!((m[(0, 0)] - 0.486).abs() < 0.0015, "{m}");
    assert!((m[(1, 1)] - 0.0856).abs() < 0.0005, "{m}");
    assert!((m[(2, 2)] - 0.00288).abs() < 0.00002, "{m}");
    assert!((m[(0, 1)] - 0.183).abs() < 0.001, "{m}");
}

/// A textbook double pendulum (point masses) in relative angles: M, g and C q̇ in closed form.
#[test]
fn double_pendulum_matches_textbook_closed_form() {
    let (m1, m2, a1, a2, l1, g) = (1.3, 0.7, 0.15, 0.12, 0.25, 9.81);
    let point = |m: f64, a: f64| LinkLump {
        mass_kg: m,
        com_x_m: 0.0,
        com_z_m: -a,
        inertia_com_kgm2: 0.0,
    };
    let empty = LinkLump {
        mass_kg: 0.0,
        com_x_m: 0.0,
        com_z_m: 0.0,
        inertia_com_kgm2: 0.0,
    };
    let dynamics = LegDynamics::new(
        [point(m1, a1), point(m2, a2), empty],
        [l1, 0.2],
        [0.0; 3],
        g,
    );
    for (q1, q2, v1, v2) in [(0.3, 0.7, 1.1, -0.4), (-1.2, 2.0, -0.3, 2.5)] {
        let q = Vector3::new(q1, q2, 0.0);
        let qd = Vector3::new(v1, v2, 0.0);
        let m = dynamics.mass_matrix(&q);
        let c2 = f64::cos(q2);
        let m11 = m1 * a1 * a1 + m2 * (l1 * l1 + a2 * a2 + 2.0 * l1 * a2 * c2);
        let m12 = m2 * (a2 * a2 + l1 * a2 * c2);
        let m22 = m2 * a2 * a2;
        assert!((m[(0, 0)] - m11).abs() < 1e-12);
        assert!((m[(0, 1)] - m12).abs() < 1e-12 && (m[(1, 0)] - m12).abs() < 1e-12);
        assert!((m[(1, 1)] - m22).abs() < 1e-12);
        let grav = dynamics.gravity(&q);
        let g2 = m2 * a2 * g * (q1 + q2).sin();
        let g1 = (m1 * a1 + m2 * l1) * g * q1.sin() + g2;
        assert!(
            (grav[0] - g1).abs() < 1e-12 && (grav[1] - g2).abs() < 1e-12,
            "{grav} vs {g1} {g2}"
        );
        let h = dynamics.bias(&q, &qd) - grav;
        let s2 = q2.sin();
        let h1 = -m2 * l1 * a2 * s2 * (2.0 * v1 * v2 + v2 * v2);
        let h2 = m2 * l1 * a2 * s2 * v1 * v1;
        assert!(
            (h[0] - h1).abs() < 1e-12 && (h[1] - h2).abs() < 1e-12,
            "{h} vs {h1} {h2}"
        );
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let d = LegDynamics::from_config(&upright());
    for q in [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.7, -1.4, 0.9),
        Vector3::new(-2.0, 2.5, -1.0),
    ] {
        let m = d.mass_matrix(&q);
        assert!((m - m.transpose()).abs().max() < 1e-15);
        assert!(m.cholesky().is_some(), "not positive definite at {q}: {m}");
    }
}

#[test]
fn frictionless_leg_conserves_energy_under_full_gravity() {
    let cfg = frictionless(upright());
    let it = LegIntegrator::from_config(&cfg);
    let mut state = LegState::at_rest([0.6, -0.8, 0.5]);
    let d = &it.model.dynamics;
    let e0 = d.energy_j(&state.q(), &state.qd());
    let mut worst: f64 = 0.0;
    let mut swing: f64 = 0.0;
    for _ in 0..10_000 {
        it.step(&mut state, &[0.0; 3], it.substeps_per_period());
        let e = d.energy_j(&state.q(), &state.qd());
        worst = worst.max((e - e0).abs());
        swing = swing.max(0.5 * state.qd().dot(&(d.mass_matrix(&state.q()) * state.qd())));
    }
    // A 10 s passive swing: kinetic energy reaches a large share of the total, the total stays.
    assert!(swing > 0.5, "the leg did not swing (max kinetic {swing} J)");
    assert!(
        worst / swing < 1e-3,
        "energy drift {worst} J over a swing of {swing} J"
    );
}

#[test]
fn torque_below_static_friction_holds_above_moves() {
    let cfg = upright();
    let it = LegIntegrator::from_config(&cfg);
    let fs = it.model.friction[0].static_nm();
    // The COMs sit slightly forward of the links: gravity loads every joint a little even at q = 0.
    // Compensate it, so only the applied excess acts against friction.
    let g0 = it.model.dynamics.gravity(&Vector3::zeros());
    let with_hip = |extra: f64| [g0[0] + extra, g0[1], g0[2]];
    let mut held = LegState::at_rest([0.0; 3]);
    it.step(&mut held, &with_hip(0.9 * fs), 20 * 1000);
    assert_eq!(
        held.joints[0].q_rad, 0.0,
        "a torque below static friction moved the hip"
    );
    assert!(held.joints[0].stuck);
    let mut moved = LegState::at_rest([0.0; 3]);
    it.step(&mut moved, &with_hip(1.2 * fs), 20 * 200);
    assert!(
        moved.joints[0].q_rad > 1e-3,
        "a torque above static friction left the hip at {}",
        moved.joints[0].q_rad
    );
    assert_eq!(moved.joints[0].release_dir, 1);
}

#[test]
fn sliding_friction_is_coulomb_viscous_stribeck() {
    let f = JointFriction::new(0.3, 0.39, 0.02, 0.5);
    assert!((f.sliding_nm(0.0, 1.0) + 0.39).abs() < 1e-15);
    assert!((f.sliding_nm(1.0, 1.0) + 0.3 + 0.5).abs() < 1e-12);
    assert!((f.sliding_nm(-1.0, 1.0) - 0.3 - 0.5).abs() < 1e-12);
    let at_vs = f.sliding_nm(0.02, 1.0) + 0.5 * 0.02;
    assert!((at_vs + 0.3 + 0.09 * (-1.0f64).exp()).abs() < 1e-12);
}

/// Skipping `exp` where the Stribeck term cannot change the level gives exactly the bits of the
/// formula that always calls it, across the threshold, for the default joints and for edge cases
/// (no Coulomb level, no static excess, a Coulomb level at a power of two, a large excess).
#[test]
fn skipping_a_negligible_stribeck_term_changes_no_bit() {
    let reference = |c: f64, s: f64, vs: f64, visc: f64, v: f64, direction: f64| {
        let dir = if v > 0.0 {
            1.0
        } else if v < 0.0 {
            -1.0
        } else {
            direction
        };
        let x = v / vs;
        -dir * (c + (s - c) * (-x * x).exp()) - visc * v
    };
    let cases = [
        (0.30, 0.39, 0.02, 0.5),
        (0.25, 0.325, 0.02, 0.4),
        (0.20, 0.26, 0.02, 0.3),
        (0.0, 0.0, 0.02, 0.5),
        // No Coulomb level: the threshold is exp's underflow to exactly 0 (x² = 746).
        (0.0, 0.3, 0.02, 0.5),
        (0.5, 0.5, 0.01, 0.0),
        (0.25, 2.5, 0.05, 0.1),
        (1.0, 1.3, 0.003, 0.0),
        (0.3, 3.0, 1e-4, 2.0),
    ];
    let mut skipped = 0;
    for (c, s, vs, visc) in cases {
        let f = JointFriction::new(c, s, vs, visc);
        let t = JointFriction::stribeck_negligible_x2(c, s - c);
        // Velocities spread over 0 .. 40 v_s (x² up to 1600, past the threshold and 746), with a
        // dense stretch just either side of the threshold, both signs.
        let x_t = t.max(0.0).sqrt();
        let mut vs_list: Vec<f64> = (0..=40_000).map(|k| k as f64 * 1e-3 * vs).collect();
        vs_list.extend((-2000..=2000).map(|k| (x_t + k as f64 * 1e-6) * vs));
        for v in vs_list {
            for v in [v, -v] {
                for dir in [1.0, -1.0] {
                    let got = f.sliding_nm(v, dir);
                    let want = reference(c, s, vs, visc, v, dir);
                    assert_eq!(got.to_bits(), want.to_bits(), "c {c} s {s} vs {vs} v {v}");
                    let x = v / vs;
                    skipped += usize::from(x * x > t);
                }
            }
        }
    }
    // The shortcut is taken (the test compares both branches, not only the exp one).
    assert!(skipped > 100_000, "{skipped}");
    // The default joints' threshold sits near x² = 38 (|v| > 6.2 v_s), far below underflow's 746.
    let t = JointFriction::stribeck_negligible_x2(0.3, 0.09);
    assert!((35.0..40.0).contains(&t), "{t}");
}

#[test]
fn encoder_resolution_sign_and_multi_turn() {
    let cfg = Config::default_config();
    let enc = Encoder::new(cfg.encoder_resolution_rad(), 0.0);
    let delta = enc.resolution_rad();
    assert!((delta - 7.67e-6).abs() < 0.005e-6);
    assert!((delta.to_degrees() - 4.39e-4).abs() < 0.005e-4);
    assert_eq!(enc.counts(0.0), 0);
    assert_eq!(enc.counts(0.5 * delta), 0);
    assert_eq!(enc.counts(1.5 * delta), 1);
    assert_eq!(enc.counts(-0.5 * delta), -1);
    assert_eq!(
        enc.counts(std::f64::consts::TAU * 3.0 + 0.1 * delta),
        3 * 819_200
    );
    assert_eq!(
        enc.counts(-std::f64::consts::TAU * 2.0 - 0.1 * delta),
        -2 * 819_200 - 1
    );
    assert!((enc.angle_rad(819_200) - std::f64::consts::TAU).abs() < 1e-14);
    // Offsets are fractions of a count, different per joint, none without a seed.
    let a = Encoder::for_joint(&cfg, 0).offset_counts();
    let b = Encoder::for_joint(&cfg, 1).offset_counts();
    assert!((0.0..1.0).contains(&a) && (0.0..1.0).contains(&b) && a != b);
    let mut no_seed = cfg.clone();
    no_seed.drive.encoder_offset_seed = 0;
    assert_eq!(Encoder::for_joint(&no_seed, 3).offset_counts(), 0.0);
}
