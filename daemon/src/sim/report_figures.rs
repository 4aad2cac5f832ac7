//! Figures of the reproduction report (PNG), comparable with the paper's Figs. 5–8: the right leg in
//! scenario `paper`, 24 s, the default (filtered) reading.

use super::{DivergenceCheck, simulate};
use crate::plot::{Marker, Series, decimate, time_panels};
use rtmaster_shared::config::{Config, ControllerKind, JOINTS_PER_LEG, ScenarioName};
use rtmaster_shared::units::rad_to_deg;
use std::path::Path;

/// Per joint of the right leg: gain, error (10⁻³ deg), torque, s against time; and the run's
/// events (a simulation has no bus: only a divergence can happen).
#[derive(Default)]
struct Trace {
    gain: [Vec<(f64, f64)>; JOINTS_PER_LEG],
    error_mdeg: [Vec<(f64, f64)>; JOINTS_PER_LEG],
    torque: [Vec<(f64, f64)>; JOINTS_PER_LEG],
    sliding: [Vec<(f64, f64)>; JOINTS_PER_LEG],
    events: Vec<Marker>,
}

fn trace(cfg: &Config, kind: ControllerKind) -> Trace {
    let mut t = Trace::default();
    let period = cfg.period_s();
    let outcome = simulate(cfg, kind, &DivergenceCheck::default(), &mut |r| {
        let time = r.cycle as f64 * period;
        for (i, j) in r.joints().iter().take(JOINTS_PER_LEG).enumerate() {
            t.gain[i].push((time, j.gain_kgm2));
            t.error_mdeg[i].push((time, rad_to_deg(j.error_rad) * 1e3));
            t.torque[i].push((time, j.torque_cmd_nm));
            t.sliding[i].push((time, j.sliding));
        }
    });
    t.events.extend(outcome.divergence.map(|d| Marker {
        time_s: d.time_s,
        kind: "Diverged".into(),
        joint: Some(d.joint),
    }));
    t
}

const ROLES: [&str; JOINTS_PER_LEG] = ["joint 1 (hip)", "joint 2 (knee)", "joint 3 (ankle)"];

fn window(points: &[(f64, f64)], t0: f64, t1: f64) -> Vec<(f64, f64)> {
    points
        .iter()
        .copied()
        .filter(|p| p.0 >= t0 && p.0 <= t1)
        .collect()
}

/// The figures' file names, in the order they are written.
pub const FILES: [&str; 4] = [
    "fig5_gains.png",
    "fig6_transient.png",
    "fig7_sliding.png",
    "fig8_errors_torques.png",
];

/// Writes [`FILES`] into `dir`; returns their markdown.
pub fn figures(base: &Config, dir: &Path) -> Result<String, String> {
    let mut cfg = base.clone().with_scenario(ScenarioName::Paper);
    cfg.cycle.duration_s = 24.0;
    let st = trace(&cfg, ControllerKind::StTdc);
    let tdc = trace(&cfg, ControllerKind::Tdc);
    let events: Vec<Marker> = st.events.iter().chain(&tdc.events).cloned().collect();
    let mut md = String::from(
        "\n## Figures (scenario `paper`, 24 s, right leg, default reading)\n\n\
         Each legend sits beside its plot. Dashed vertical lines mark the run's events, named in the \
         top legend; a simulation has no bus, so only a divergence could appear, and \
         \"events: none\" says there was none.\n\n",
    );
    fig5(&st, dir, &events)?;
    md.push_str("![ST-TDC gains](fig5_gains.png)\n\nFig. 5 counterpart: the self-tuned gains.\n\n");
    fig6(&st, &tdc, dir, &events)?;
    md.push_str("![transient](fig6_transient.png)\n\nFig. 6 counterpart: gain, error and torque of joint 1 during the first 0.5 s.\n\n");
    fig7(&cfg, &st, dir, &events)?;
    md.push_str("![sliding variables](fig7_sliding.png)\n\nFig. 7 counterpart: s of each joint under ST-TDC.\n\n");
    fig8(&st, &tdc, dir, &events)?;
    md.push_str("![errors and torques](fig8_errors_torques.png)\n\nFig. 8 counterpart: tracking errors and control inputs, both controllers.\n");
    Ok(md)
}

/// Points per series in the whole-run figures.
const MAX_POINTS: usize = 6000;

/// ST-TDC's and TDC's series of one panel.
fn pair<'a>(st: &'a [(f64, f64)], tdc: &'a [(f64, f64)]) -> Vec<Series<'a>> {
    vec![
        Series {
            name: "ST-TDC",
            points: st,
        },
        Series {
            name: "TDC",
            points: tdc,
        },
    ]
}

/// Fig. 5: the ST-TDC gains.
fn fig5(st: &Trace, dir: &Path, events: &[Marker]) -> Result<(), String> {
    let g: Vec<Vec<(f64, f64)>> = st.gain.iter().map(|p| decimate(p, MAX_POINTS)).collect();
    let panels = [(
        "gain Mbar [kg m²]",
        (0..3)
            .map(|i| Series {
                name: ROLES[i],
                points: &g[i],
            })
            .collect(),
    )];
    let title = "ST-TDC gains Mbar (cf. paper Fig. 5)";
    time_panels(&dir.join(FILES[0]), title, &panels, events)
}

/// Fig. 6: transient 0–0.5 s of joint 1: M̄, error, torque, both controllers.
fn fig6(st: &Trace, tdc: &Trace, dir: &Path, events: &[Marker]) -> Result<(), String> {
    let w = |p: &[(f64, f64)]| window(p, 0.0, 0.5);
    let (sg, tg, se, te, stq, ttq) = (
        w(&st.gain[0]),
        w(&tdc.gain[0]),
        w(&st.error_mdeg[0]),
        w(&tdc.error_mdeg[0]),
        w(&st.torque[0]),
        w(&tdc.torque[0]),
    );
    let panels = [
        ("gain Mbar [kg m²]", pair(&sg, &tg)),
        ("e [10⁻³ deg]", pair(&se, &te)),
        ("τ [N m]", pair(&stq, &ttq)),
    ];
    let title = "Transient t = 0–0.5 s, joint 1 (cf. paper Fig. 6)";
    time_panels(&dir.join(FILES[1]), title, &panels, events)
}

/// Fig. 7: the sliding variables of ST-TDC, one panel per joint (drawn over each other, the three
/// noisy traces hide all but the last).
fn fig7(cfg: &Config, st: &Trace, dir: &Path, events: &[Marker]) -> Result<(), String> {
    let s: Vec<Vec<(f64, f64)>> = st.sliding.iter().map(|p| decimate(p, MAX_POINTS)).collect();
    let unit = cfg.controller.st_tdc.sliding_unit.as_str();
    let label = format!("s [{unit}/s]");
    let panels: Vec<(&str, Vec<Series>)> = (0..3)
        .map(|i| {
            (
                label.as_str(),
                vec![Series {
                    name: ROLES[i],
                    points: &s[i],
                }],
            )
        })
        .collect();
    let title = "ST-TDC sliding variables (cf. paper Fig. 7)";
    time_panels(&dir.join(FILES[2]), title, &panels, events)
}

/// Fig. 8: errors and torques of both controllers, per joint.
fn fig8(st: &Trace, tdc: &Trace, dir: &Path, events: &[Marker]) -> Result<(), String> {
    let both =
        |a: &[(f64, f64)], b: &[(f64, f64)]| [decimate(a, MAX_POINTS), decimate(b, MAX_POINTS)];
    let mut data: Vec<[Vec<(f64, f64)>; 2]> = Vec::new();
    for i in 0..3 {
        data.push(both(&st.error_mdeg[i], &tdc.error_mdeg[i]));
    }
    for i in 0..3 {
        data.push(both(&st.torque[i], &tdc.torque[i]));
    }
    let labels = [
        "e₁ [10⁻³ deg]",
        "e₂ [10⁻³ deg]",
        "e₃ [10⁻³ deg]",
        "τ₁ [N m]",
        "τ₂ [N m]",
        "τ₃ [N m]",
    ];
    let panels: Vec<(&str, Vec<Series>)> = data
        .iter()
        .zip(labels)
        .map(|(d, l)| (l, pair(&d[0], &d[1])))
        .collect();
    let title = "Tracking errors and torques (cf. paper Fig. 8)";
    time_panels(&dir.join(FILES[3]), title, &panels, events)
}
