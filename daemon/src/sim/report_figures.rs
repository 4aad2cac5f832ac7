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
    let max = 6000;
    let mut md = String::from(
        "\n## Figures (scenario `paper`, 24 s, right leg, default reading)\n\n\
         Each legend sits beside its plot. Dashed vertical lines mark the run's events, named in the \
         top legend; a simulation has no bus, so only a divergence could appear, and \
         \"events: none\" says there was none.\n\n",
    );

    // Fig. 5: the ST-TDC gains.
    let g: Vec<Vec<(f64, f64)>> = st.gain.iter().map(|p| decimate(p, max)).collect();
    let fig5 = [(
        "gain Mbar [kg m²]",
        (0..3)
            .map(|i| Series {
                name: ROLES[i],
                points: &g[i],
            })
            .collect(),
    )];
    time_panels(
        &dir.join(FILES[0]),
        "ST-TDC gains Mbar (cf. paper Fig. 5)",
        &fig5,
        &events,
    )?;
    md.push_str("![ST-TDC gains](fig5_gains.png)\n\nFig. 5 counterpart: the self-tuned gains.\n\n");

    // Fig. 6: transient 0–0.5 s of joint 1: M̄, error, torque, both controllers.
    let w = |p: &[(f64, f64)]| window(p, 0.0, 0.5);
    let (sg, tg, se, te, stq, ttq) = (
        w(&st.gain[0]),
        w(&tdc.gain[0]),
        w(&st.error_mdeg[0]),
        w(&tdc.error_mdeg[0]),
        w(&st.torque[0]),
        w(&tdc.torque[0]),
    );
    let fig6 = [
        (
            "gain Mbar [kg m²]",
            vec![
                Series {
                    name: "ST-TDC",
                    points: &sg,
                },
                Series {
                    name: "TDC",
                    points: &tg,
                },
            ],
        ),
        (
            "e [10⁻³ deg]",
            vec![
                Series {
                    name: "ST-TDC",
                    points: &se,
                },
                Series {
                    name: "TDC",
                    points: &te,
                },
            ],
        ),
        (
            "τ [N m]",
            vec![
                Series {
                    name: "ST-TDC",
                    points: &stq,
                },
                Series {
                    name: "TDC",
                    points: &ttq,
                },
            ],
        ),
    ];
    time_panels(
        &dir.join(FILES[1]),
        "Transient t = 0–0.5 s, joint 1 (cf. paper Fig. 6)",
        &fig6,
        &events,
    )?;
    md.push_str("![transient](fig6_transient.png)\n\nFig. 6 counterpart: gain, error and torque of joint 1 during the first 0.5 s.\n\n");

    // Fig. 7: the sliding variables of ST-TDC.
    let s: Vec<Vec<(f64, f64)>> = st.sliding.iter().map(|p| decimate(p, max)).collect();
    let unit = cfg.controller.st_tdc.sliding_unit.as_str();
    let label = format!("s [{unit}/s]");
    // One panel per joint: drawn over each other, the three noisy traces hide all but the last.
    let fig7: Vec<(&str, Vec<Series>)> = (0..3)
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
    time_panels(
        &dir.join(FILES[2]),
        "ST-TDC sliding variables (cf. paper Fig. 7)",
        &fig7,
        &events,
    )?;
    md.push_str("![sliding variables](fig7_sliding.png)\n\nFig. 7 counterpart: s of each joint under ST-TDC.\n\n");

    // Fig. 8: errors and torques of both controllers, per joint.
    let mut data: Vec<[Vec<(f64, f64)>; 2]> = Vec::new();
    for i in 0..3 {
        data.push([
            decimate(&st.error_mdeg[i], max),
            decimate(&tdc.error_mdeg[i], max),
        ]);
    }
    for i in 0..3 {
        data.push([decimate(&st.torque[i], max), decimate(&tdc.torque[i], max)]);
    }
    let labels = [
        "e₁ [10⁻³ deg]",
        "e₂ [10⁻³ deg]",
        "e₃ [10⁻³ deg]",
        "τ₁ [N m]",
        "τ₂ [N m]",
        "τ₃ [N m]",
    ];
    let fig8: Vec<(&str, Vec<Series>)> = data
        .iter()
        .zip(labels)
        .map(|(d, l)| {
            (
                l,
                vec![
                    Series {
                        name: "ST-TDC",
                        points: &d[0],
                    },
                    Series {
                        name: "TDC",
                        points: &d[1],
                    },
                ],
            )
        })
        .collect();
    time_panels(
        &dir.join(FILES[3]),
        "Tracking errors and torques (cf. paper Fig. 8)",
        &fig8,
        &events,
    )?;
    md.push_str("![errors and torques](fig8_errors_torques.png)\n\nFig. 8 counterpart: tracking errors and control inputs, both controllers.\n");
    Ok(md)
}
