//! `sweep.csv` and `sweep.json`: one row per cell and controller (columns in docs/robustness.md).

use super::grid::Axis;
use super::runner::{Cell, Cost, Run};
use crate::sim::reading;
use rtmaster_shared::config::Config;
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::Path;

/// Per-joint columns, in this order, each as `<joint>_<suffix>`.
pub const JOINT_COLUMNS: [&str; 5] = [
    "rms_mdeg",
    "transient_rms_mdeg",
    "peak_mdeg",
    "gain_0_5_s_kgm2",
    "gain_end_kgm2",
];

/// The CSV header: `cell, controller`, one column per axis key, the outcome, then per joint.
pub fn header(axes: &[Axis], joints: &[&str]) -> Vec<String> {
    let mut h: Vec<String> = vec!["cell".into(), "controller".into()];
    h.extend(axes.iter().map(|a| a.key.name.clone()));
    h.extend(
        [
            "torque_delay_substeps",
            "cycles_run",
            "diverged",
            "divergence_time_s",
            "divergence_joint",
            "divergence_reason",
        ]
        .map(String::from),
    );
    for j in joints {
        h.extend(JOINT_COLUMNS.iter().map(|c| format!("{j}_{c}")));
    }
    h
}

/// Quote a CSV field when it holds a separator, quote or newline (RFC 4180).
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Statistics of a diverged run are not results: their cells stay empty (gains are kept, they show
/// what crossed the bound).
pub fn csv(axes: &[Axis], cells: &[Cell], runs: &[Run], joints: &[&str]) -> String {
    let mut s = header(axes, joints).join(",");
    s.push('\n');
    for r in runs {
        let cell = &cells[r.cell];
        let o = &r.outcome;
        let mut row: Vec<String> = vec![cell.index.to_string(), o.kind.as_str().into()];
        row.extend(
            axes.iter()
                .zip(&cell.coords)
                .map(|(a, &i)| field(&a.values[i].to_string())),
        );
        row.push(cell.delay_substeps.to_string());
        row.push(o.cycles_run.to_string());
        match &o.divergence {
            Some(d) => {
                row.push("1".into());
                row.push(d.time_s.to_string());
                row.push(field(&d.joint));
                row.push(d.reason.into());
            }
            None => row.extend(["0", "", "", ""].map(String::from)),
        }
        let valid = o.divergence.is_none();
        for j in &o.table.joints {
            let stat = |v: f64| if valid { v.to_string() } else { String::new() };
            row.push(stat(j.rms_error_mdeg));
            row.push(stat(j.rms_error_transient_mdeg));
            row.push(stat(j.peak_error_mdeg));
            row.push(j.gain_at_0_5_s_kgm2.to_string());
            row.push(j.gain_end_kgm2.to_string());
        }
        let _ = writeln!(s, "{}", row.join(","));
    }
    s
}

/// The same rows as JSON; `table` and `diverged` are exactly `rtmaster sim --json`'s
/// `controllers.<kind>.table` and `.diverged` for that cell.
pub fn json(
    base: &Config,
    axes: &[Axis],
    cells: &[Cell],
    runs: &[Run],
    cost: &Cost,
    command: &str,
) -> Value {
    let rows: Vec<Value> = runs
        .iter()
        .map(|r| {
            let cell = &cells[r.cell];
            let o = &r.outcome;
            let settings: serde_json::Map<String, Value> = axes
                .iter()
                .zip(&cell.coords)
                .map(|(a, &i)| (a.key.name.clone(), a.values[i].to_json()))
                .collect();
            json!({
                "cell": cell.index,
                "controller": o.kind.as_str(),
                "settings": settings,
                "torque_delay_us": cell.torque_delay_us,
                "torque_delay_substeps": cell.delay_substeps,
                "cycles_run": o.cycles_run,
                "diverged": o.divergence,
                "table": if o.divergence.is_none() { serde_json::to_value(&o.table).expect("table") } else { Value::Null },
                "gain_end_kgm2": o.table.joints.iter().map(|j| j.gain_end_kgm2).collect::<Vec<_>>(),
                "cpu_s": r.cpu_s,
            })
        })
        .collect();
    json!({
        "command": command,
        "base": {
            "scenario": base.scenario().as_str(),
            "gravity_mps2": base.effective_gravity_mps2(),
            "duration_s": base.cycle.duration_s,
            "period_ns": base.cycle.period_ns,
            "reading": reading(base),
        },
        "axes": axes.iter().map(|a| json!({
            "key": a.key.name,
            "scale": a.key.scale,
            "spec": a.spec,
            "values": a.values.iter().map(|v| v.to_json()).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "cost": {
            "threads": cost.threads,
            "runs": cost.runs,
            "wall_s": cost.wall_s,
            "cpu_s": cost.cpu_s,
            "cpu_s_per_run": cost.cpu_s / cost.runs.max(1) as f64,
        },
        "rows": rows,
    })
}

pub fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("writing {}: {e}", path.display()))
}
