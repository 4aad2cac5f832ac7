//! Keys, grids and cells: what a `--vary` does to the configuration, and that a cell is `sim`.

use super::grid::{self, parse_axis};
use super::keys::AxisValue;
use super::runner;
use super::*;
use crate::sim::{DivergenceCheck, simulate_with_delay};

fn base() -> Config {
    Config::default_config()
}

fn one_cell(vary: &[&str]) -> runner::Cell {
    let vary: Vec<String> = vary.iter().map(|s| s.to_string()).collect();
    let axes = grid::parse_axes(&vary, &base()).expect("axes");
    let cells = runner::cells(&base(), 0.0, &axes).expect("cells");
    assert_eq!(cells.len(), 1);
    cells.into_iter().next().unwrap()
}

fn err(vary: &str) -> String {
    grid::parse_axes(&[vary.to_string()], &base())
        .and_then(|axes| runner::cells(&base(), 0.0, &axes).map(|_| ()))
        .expect_err(vary)
}

#[test]
fn ranges_are_inclusive_and_print_as_written() {
    let a = parse_axis("scenario.gravity_scale=0:1:0.1", &base()).unwrap();
    assert_eq!(a.values.len(), 11);
    assert_eq!(a.values[3], AxisValue::Num(0.3));
    assert_eq!(a.values[10], AxisValue::Num(1.0));
    let b = parse_axis("drive.encoder_bits=10:16:2", &base()).unwrap();
    assert_eq!(b.values, [10, 12, 14, 16].map(AxisValue::Int).to_vec());
    let c = parse_axis("controller.st_tdc.law=clamped,literal", &base()).unwrap();
    assert_eq!(c.values[1], AxisValue::Text("literal".into()));
}

#[test]
fn the_first_axis_varies_slowest() {
    let vary = [
        "controller.lambda_per_s=10,20".to_string(),
        "sim.torque_delay_us=0,50,100".to_string(),
    ];
    let axes = grid::parse_axes(&vary, &base()).unwrap();
    assert_eq!(grid::cell_count(&axes), 6);
    assert_eq!(grid::coordinates(&axes, 4), vec![1, 1]);
    let cells = runner::cells(&base(), 0.0, &axes).unwrap();
    assert_eq!(cells[4].cfg.controller.lambda_per_s, 20.0);
    assert_eq!(cells[4].torque_delay_us, 50.0);
    assert_eq!(cells[4].delay_substeps, 1);
}

#[test]
fn a_scalar_sets_every_element_an_index_one_and_star_scales() {
    let all = one_cell(&["controller.st_tdc.gain_ceiling_kgm2=0.04"]);
    assert_eq!(all.cfg.controller.st_tdc.gain_ceiling_kgm2, [0.04; 3]);
    let one = one_cell(&["controller.st_tdc.gain_ceiling_kgm2[2]=0.02"]);
    assert_eq!(
        one.cfg.controller.st_tdc.gain_ceiling_kgm2,
        [0.05, 0.05, 0.02]
    );
    let scaled = one_cell(&["controller.st_tdc.gain_ceiling_kgm2*=2"]);
    assert_eq!(
        scaled.cfg.controller.st_tdc.gain_ceiling_kgm2,
        [0.1, 0.1, 0.07]
    );
    // Through an array of tables: every drive.
    let fric = one_cell(&["robot.drives.viscous_friction_nms_per_rad=0.7"]);
    assert!(
        fric.cfg
            .robot
            .drives
            .iter()
            .all(|d| d.viscous_friction_nms_per_rad == 0.7)
    );
    let knee = one_cell(&["robot.drives[1].coulomb_friction_nm=0.9"]);
    let c: Vec<f64> = knee
        .cfg
        .robot
        .drives
        .iter()
        .map(|d| d.coulomb_friction_nm)
        .collect();
    assert_eq!(c, [0.30, 0.9, 0.20]);
}

#[test]
fn pseudo_keys_change_exactly_what_they_document() {
    let b = base();
    let f = one_cell(&["robot.friction_scale=2"]).cfg;
    let mut want = b.clone();
    for d in &mut want.robot.drives {
        d.coulomb_friction_nm *= 2.0;
        d.viscous_friction_nms_per_rad *= 2.0;
    }
    assert_eq!(f, want);

    let i = one_cell(&["robot.inertia_scale=1.5"]).cfg;
    let mut want = b.clone();
    for body in &mut want.robot.bodies {
        body.mass_kg *= 1.5;
        body.inertia_yy_kgm2 *= 1.5;
    }
    for d in &mut want.robot.drives {
        d.reflected_rotor_inertia_kgm2 *= 1.5;
    }
    assert_eq!(i, want);
    let m = one_cell(&["robot.mass_scale=1.5"]).cfg;
    assert_eq!(m.robot.drives, b.robot.drives);
    assert_eq!(m.robot.bodies, want.robot.bodies);

    // The scenario's own scale gives back the default exactly; full gravity is 9.81.
    let g = one_cell(&["scenario.gravity_scale=0.1"]).cfg;
    assert_eq!(g.effective_gravity_mps2(), b.effective_gravity_mps2());
    let full = one_cell(&["scenario.gravity_scale=1"]).cfg;
    assert!((full.effective_gravity_mps2() - 9.81).abs() < 1e-12);
    assert_eq!(full.scenario, b.scenario);
}

#[test]
fn bad_input_is_refused_naming_the_key_and_the_valid_ones() {
    let e = err("controller.lamda_per_s=1:2:1");
    assert!(
        e.contains("unknown sweep key `controller.lamda_per_s`"),
        "{e}"
    );
    assert!(
        e.contains("valid keys:") && e.contains("controller.lambda_per_s"),
        "{e}"
    );
    assert!(
        e.contains("sim.torque_delay_us") && e.contains("drive.encoder_bits"),
        "{e}"
    );
    assert!(
        !e.contains("log.dir"),
        "keys without effect are not offered: {e}"
    );
    let e = err("log.zstd_level=1,2");
    assert!(e.contains("does not change what `sim` computes"), "{e}");
    assert!(err("controller.lambda_per_s=2:1:1").contains("TO (1) is below FROM (2)"));
    assert!(err("controller.lambda_per_s=1:2:0").contains("STEP must be > 0"));
    assert!(err("controller.lambda_per_s=1:2").contains("FROM:TO:STEP"));
    assert!(err("controller.lambda_per_s=1:x:1").contains("TO `x` is not a finite number"));
    assert!(err("controller.lambda_per_s").contains("expected KEY=FROM:TO:STEP"));
    assert!(err("drive.encoder_bits=12.5").contains("not an integer"));
    assert!(err("controller.lambda_per_s=1:1000000:1").contains("more than the 100000"));
    assert!(err("controller.st_tdc=1").contains("names a table"));
    assert!(err("robot.friction_scale*=2").contains("takes its value directly"));
    // The configuration's own validation judges the value, and names the cell.
    let e = err("controller.lambda_per_s=24,0");
    assert!(
        e.contains("sweep cell 1 (controller.lambda_per_s=0)"),
        "{e}"
    );
    assert!(
        e.contains("key `controller.lambda_per_s` = 0: must lie in [0.001, 10000]"),
        "{e}"
    );
    let e = err("drive.encoder_bits=30");
    assert!(e.contains("must lie in [1, 24]"), "{e}");
    let e = err("sim.torque_delay_us=1500");
    assert!(e.contains("must lie in [0, 1000]"), "{e}");
    let e = err("controller.st_tdc.law=clamped,exact");
    assert!(e.contains("`controller.st_tdc.law` = exact"), "{e}");
}

#[test]
fn a_cell_is_the_sim_run_with_its_settings() {
    let mut cfg = base();
    cfg.cycle.duration_s = 1.5;
    let vary = [
        "controller.lambda_per_s=30".to_string(),
        "sim.torque_delay_us=100".to_string(),
    ];
    let s = sweep(
        &cfg,
        &vary,
        &[ControllerKind::StTdc, ControllerKind::Tdc],
        2,
    )
    .unwrap();
    // What `sim --duration 1.5 --torque-delay-us 100` does with lambda edited in the file.
    let mut direct = cfg.clone();
    direct.controller.lambda_per_s = 30.0;
    for kind in [ControllerKind::StTdc, ControllerKind::Tdc] {
        let o = simulate_with_delay(&direct, kind, &DivergenceCheck::default(), 2, &mut |_| {});
        let r = s.run(0, kind).unwrap();
        assert_eq!(r.outcome.table, o.table);
        assert_eq!(r.outcome.divergence, o.divergence);
        assert_eq!(r.outcome.kind, kind);
    }
}
