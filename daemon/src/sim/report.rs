//! What `sim` prints (text and `--json`) and the reproduction study behind `--report DIR`.

use super::{DivergenceCheck, SimOutcome, reading, simulate};
use rtmaster_shared::config::{Config, ControllerKind, ScenarioName, SlidingUnit};
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::Path;

/// Paper Table 1: RMS tracking error, 10⁻³ deg, t = 0.5–24 s and (0–0.5 s), joints 1–3.
pub const PAPER_ST_TDC: [(f64, f64); 3] = [(0.414, 2.522), (0.522, 2.182), (0.379, 2.426)];
pub const PAPER_TDC: [(f64, f64); 3] = [(1.157, 2.082), (0.715, 1.670), (0.967, 1.915)];

fn title(kind: ControllerKind) -> &'static str {
    match kind {
        ControllerKind::Tdc => "TDC (eq. 9/12, constant M̄)",
        ControllerKind::StTdc => "ST-TDC (eq. 12 + gain law 18)",
    }
}

pub fn header(cfg: &Config) -> String {
    format!(
        "scenario {} (gravity {:.3} m/s²), {} s at {} Hz, {} joints; ST-TDC reading: {}\n",
        cfg.scenario().as_str(),
        cfg.effective_gravity_mps2(),
        cfg.cycle.duration_s,
        1e9 / cfg.cycle.period_ns as f64,
        cfg.joint_count(),
        reading(cfg)
    )
}

pub fn text(cfg: &Config, outcomes: &[&SimOutcome], wall_s: f64) -> String {
    let mut s = header(cfg);
    for o in outcomes {
        s.push('\n');
        match &o.divergence {
            Some(d) => {
                let _ = writeln!(s, "{}: {d}", title(o.kind));
                let _ = writeln!(
                    s,
                    "  (no table: the run diverged; statistics up to that point are not results)"
                );
            }
            None => s.push_str(&o.table.render(title(o.kind))),
        }
    }
    s.push_str("\npaper Table 1 (cCub, 10⁻³ deg, ≥0.5 s (0–0.5 s)), joints 1/2/3:\n");
    for (name, rows) in [("ST-TDC", PAPER_ST_TDC), ("TDC", PAPER_TDC)] {
        let _ = write!(s, "  {name:<7}");
        for (a, b) in rows {
            let _ = write!(s, " {a:.3} ({b:.3})");
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "\nsimulated {} s × {} controller(s) × {} joints in {:.3} s wall-clock",
        cfg.cycle.duration_s,
        outcomes.len(),
        cfg.joint_count(),
        wall_s
    );
    s
}

/// `--json`: keys documented in README ("rtmaster sim --json").
pub fn json(cfg: &Config, outcomes: &[&SimOutcome], wall_s: f64) -> Value {
    let mut controllers = serde_json::Map::new();
    for o in outcomes {
        controllers.insert(
            o.kind.as_str().to_string(),
            json!({
                "diverged": o.divergence,
                "cycles_run": o.cycles_run,
                "table": if o.divergence.is_none() { serde_json::to_value(&o.table).expect("table") } else { Value::Null },
            }),
        );
    }
    json!({
        "scenario": cfg.scenario().as_str(),
        "gravity_mps2": cfg.effective_gravity_mps2(),
        "duration_s": cfg.cycle.duration_s,
        "period_ns": cfg.cycle.period_ns,
        "reading": {
            "sliding_unit": cfg.controller.st_tdc.sliding_unit.as_str(),
            "adaptation_filter_hz": cfg.controller.st_tdc.adaptation_filter_hz,
            "law": format!("{:?}", cfg.controller.st_tdc.law).to_lowercase(),
            "initial_gain_kgm2": cfg.controller.st_tdc.initial_gain_kgm2,
        },
        "controllers": controllers,
        "wall_s": wall_s,
    })
}

/// The three readings of s the study compares.
fn readings() -> [(&'static str, SlidingUnit, f64); 3] {
    [
        ("rad/s", SlidingUnit::Rad, 0.0),
        ("deg/s raw", SlidingUnit::Deg, 0.0),
        ("deg/s, 5 Hz adaptation filter", SlidingUnit::Deg, 5.0),
    ]
}

pub fn write_report(base: &Config, dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    let check = DivergenceCheck::default();
    let mut md = String::new();
    md.push_str(include_str!("report_intro.md"));
    for scenario in [ScenarioName::Paper, ScenarioName::Upright] {
        for duration in [24.0, 90.0] {
            let mut cfg = base.clone().with_scenario(scenario);
            cfg.cycle.duration_s = duration;
            let _ = writeln!(
                md,
                "\n## Scenario `{}`, {duration} s\n",
                cfg.scenario().as_str()
            );
            let _ = writeln!(md, "{}.\n", cfg.scenario().description);
            let tdc = simulate(&cfg, ControllerKind::Tdc, &check, &mut |_| {});
            let mut rows = vec![("TDC".to_string(), tdc)];
            for (label, unit, filter) in readings() {
                let mut c = cfg.clone();
                c.controller.st_tdc.sliding_unit = unit;
                c.controller.st_tdc.adaptation_filter_hz = filter;
                rows.push((
                    format!("ST-TDC, s in {label}"),
                    simulate(&c, ControllerKind::StTdc, &check, &mut |_| {}),
                ));
            }
            md.push_str(&markdown_table(&cfg, &rows));
        }
    }
    md.push_str(include_str!("report_conclusions.md"));
    md.push_str(&super::report_figures::figures(base, dir)?);
    let path = dir.join("reproduction.md");
    std::fs::write(&path, md).map_err(|e| format!("writing {}: {e}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(())
}

fn fmt_or_div(
    o: &SimOutcome,
    f: impl Fn(&rtmaster_shared::metrics::JointTracking) -> String,
    legs: usize,
) -> Vec<String> {
    match &o.divergence {
        Some(_) => vec!["diverged".to_string(); 3 * legs],
        None => o.table.joints.iter().map(f).collect(),
    }
}

fn markdown_table(cfg: &Config, rows: &[(String, SimOutcome)]) -> String {
    let names: Vec<&str> = cfg.joint_names().collect();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "RMS tracking error, 10⁻³ deg, t ≥ 0.5 s (in brackets t < 0.5 s), encoder-measured:\n"
    );
    let _ = write!(s, "| controller |");
    for n in &names {
        let _ = write!(s, " {n} |");
    }
    let _ = writeln!(s, " M̄ at 0.5 s (r_hip / r_knee / r_ankle) | diverged |");
    let _ = writeln!(s, "|---|{}---|---|", "---|".repeat(names.len()));
    for (label, pairs) in [("paper ST-TDC", PAPER_ST_TDC), ("paper TDC", PAPER_TDC)] {
        let _ = write!(s, "| {label} (cCub; right leg, repeated for the left) |");
        for i in 0..names.len() {
            let (a, b) = pairs[i % 3];
            let _ = write!(s, " {a:.3} ({b:.3}) |");
        }
        let _ = writeln!(s, " — | — |");
    }
    let legs = cfg.legs.len();
    for (label, o) in rows {
        let cells = fmt_or_div(
            o,
            |j| {
                format!(
                    "{:.3} ({:.3})",
                    j.rms_error_mdeg, j.rms_error_transient_mdeg
                )
            },
            legs,
        );
        let _ = write!(s, "| {label} |");
        for c in cells {
            let _ = write!(s, " {c} |");
        }
        let gains = if o.divergence.is_none() {
            o.table
                .joints
                .iter()
                .take(3)
                .map(|j| format!("{:.4}", j.gain_at_0_5_s_kgm2))
                .collect::<Vec<_>>()
                .join(" / ")
        } else {
            "—".into()
        };
        let div = o
            .divergence
            .as_ref()
            .map_or("no".to_string(), |d| format!("{d}"));
        let _ = writeln!(s, " {gains} | {div} |");
    }
    // The verdict on the paper's claims, computed, not written by hand.
    if let (Some((_, tdc)), Some((_, st))) = (rows.first(), rows.last())
        && tdc.divergence.is_none()
        && st.divergence.is_none()
    {
        {
            let better = tdc
                .table
                .joints
                .iter()
                .zip(&st.table.joints)
                .filter(|(t, s)| s.rms_error_mdeg < t.rms_error_mdeg)
                .count();
            let worse_early = tdc
                .table
                .joints
                .iter()
                .zip(&st.table.joints)
                .filter(|(t, s)| s.rms_error_transient_mdeg > t.rms_error_transient_mdeg)
                .count();
            let ratio: Vec<String> = tdc
                .table
                .joints
                .iter()
                .zip(&st.table.joints)
                .take(3)
                .map(|(t, s)| format!("{:.2}", t.rms_error_mdeg / s.rms_error_mdeg))
                .collect();
            let _ = writeln!(
                s,
                "\nWith the filtered reading: ST-TDC beats TDC after 0.5 s on {better} of {n} joints (TDC/ST-TDC ratio, right leg: {}; paper: 2.79 / 1.37 / 2.55) and is worse during 0–0.5 s on {worse_early} of {n} (paper: worse on all).",
                ratio.join(" / "),
                n = names.len()
            );
        }
    }
    s
}
