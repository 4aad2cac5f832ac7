//! `--plot DIR`: one PNG per joint (q_d with q, error, commanded with actual torque, gain,
//! sliding variable, the log's events marked on each) and a wake-up latency histogram.
//!
//! Only control cycles carry controller data: the daemon logs the bus start-up before
//! `RunStarted` and a few shutdown cycles after the run with the controller's fields zeroed
//! (`daemon/src/master/cycle.rs`, "record"). Drawn, they made every gain trace drop to 0 at the
//! end. The controller's traces therefore cover the control phase only (from `RunStarted`, the
//! numbering Table 1 uses, to the last cycle whose controller fields are not all zero); the
//! drive-reported torque, which is real in every cycle, covers the whole log.

use super::load::Log;
use super::summary::control_window;
use crate::plot::{self, Marker, Series, VLine};
use plotters::style::RGBColor;
use rtmaster_shared::cdr::decode::ControllerStateMsg;
use rtmaster_shared::config::Config;
use std::path::{Path, PathBuf};

/// Points per trace: enough for a 1200 px wide plot, few enough for an hour-long log.
const MAX_POINTS: usize = 4000;

/// The controller left every field of every joint at zero: not a control cycle.
fn controller_fields_zero(m: &ControllerStateMsg) -> bool {
    [
        &m.q_des_rad,
        &m.error_rad,
        &m.torque_cmd_nm,
        &m.gain_kgm2,
        &m.sliding,
    ]
    .iter()
    .all(|v| v.iter().all(|&x| x == 0.0))
}

/// Indices into `log.controller` of the control phase (see the module comment).
pub fn control_range(log: &Log) -> std::ops::Range<usize> {
    let (k0, total) = control_window(log, &log.rosout);
    let in_phase = |m: &ControllerStateMsg| m.cycle >= k0 && total.is_none_or(|t| m.cycle - k0 < t);
    let Some(first) = log.controller.iter().position(in_phase) else {
        return 0..0;
    };
    let last = log.controller[first..]
        .iter()
        .rposition(|m| in_phase(m) && !controller_fields_zero(m))
        .map_or(first, |i| first + i + 1);
    first..last
}

/// The log's events as markers, in seconds since the run's start. An event about a joint says so
/// by starting its sentence with the joint's name (`r_knee_pitch: lost after 3 missed replies`).
pub fn markers(log: &Log) -> Vec<Marker> {
    log.rosout
        .iter()
        .map(|l| Marker {
            time_s: log.time_s(l.stamp_ns),
            kind: l.function.clone(),
            joint: l
                .msg
                .split_once(':')
                .map(|(name, _)| name)
                .filter(|name| log.joint_names.iter().any(|j| j == name))
                .map(str::to_string),
        })
        .collect()
}

/// The unit of s the run used, from its configuration attachment.
fn sliding_unit(log: &Log) -> String {
    log.config_toml
        .as_deref()
        .and_then(|t| Config::from_toml_str(t, "config.toml attachment").ok())
        .map_or(
            "unit unknown: the log has no config.toml".to_string(),
            |c| format!("{}/s", c.controller.st_tdc.sliding_unit.as_str()),
        )
}

fn joint_name(log: &Log, joint: usize) -> String {
    log.joint_names
        .get(joint)
        .cloned()
        .unwrap_or_else(|| format!("joint{joint}"))
}

fn joint_plot(log: &Log, joint: usize, markers: &[Marker], path: &Path) -> Result<(), String> {
    let control = &log.controller[control_range(log)];
    let trace = |f: &dyn Fn(&ControllerStateMsg) -> Option<f64>, msgs: &[ControllerStateMsg]| {
        let points: Vec<(f64, f64)> = msgs
            .iter()
            .map(|m| (log.time_s(m.stamp_ns), f(m).unwrap_or(f64::NAN)))
            .collect();
        plot::decimate(&points, MAX_POINTS)
    };
    let at = |v: &Vec<f64>| v.get(joint).copied();
    let q_des = trace(&|m| at(&m.q_des_rad).map(f64::to_degrees), control);
    let q = plot::decimate(
        &control
            .iter()
            .zip(log.positions_of(control))
            .map(|(m, q)| {
                let deg = q.and_then(|q| q.get(joint)).map(|q| q.to_degrees());
                (log.time_s(m.stamp_ns), deg.unwrap_or(f64::NAN))
            })
            .collect::<Vec<_>>(),
        MAX_POINTS,
    );
    let e = trace(&|m| at(&m.error_rad).map(|e| e.to_degrees() * 1e3), control);
    let cmd = trace(&|m| at(&m.torque_cmd_nm), control);
    let actual = trace(&|m| at(&m.torque_actual_nm), &log.controller);
    let gain = trace(&|m| at(&m.gain_kgm2), control);
    let s = trace(&|m| at(&m.sliding), control);
    let s_label = format!("s [{}]", sliding_unit(log));
    let name = joint_name(log, joint);
    let controller = log.metadata.get("controller").map_or("?", String::as_str);
    let title = format!("{name} ({controller}); controller traces: control cycles only");
    let one = |name, points| vec![Series { name, points }];
    plot::time_panels(
        path,
        &title,
        &[
            (
                "q [deg]",
                vec![
                    Series {
                        name: "q_d desired",
                        points: &q_des,
                    },
                    Series {
                        name: "q encoder",
                        points: &q,
                    },
                ],
            ),
            ("e = q_d − q [10⁻³ deg]", one("e", &e)),
            (
                "τ [N m]",
                vec![
                    Series {
                        name: "command",
                        points: &cmd,
                    },
                    Series {
                        name: "actual (drive)",
                        points: &actual,
                    },
                ],
            ),
            ("gain Mbar [kg m²]", one("Mbar", &gain)),
            (&s_label, one("s", &s)),
        ],
        markers,
    )
}

fn latency_histogram(log: &Log, path: &Path) -> Result<(), String> {
    let v: Vec<f64> = log.timing.iter().map(|t| t.wake_latency_us).collect();
    let period_us = log.period_ns as f64 * 1e-3;
    let p = super::summary::percentiles(v.iter().copied());
    let skipped = log
        .timing
        .iter()
        .map(|t| t.missed_deadlines_total)
        .max()
        .unwrap_or(0);
    let max_label = format!("max {:.0} µs", p.max);
    let p999_label = format!("p99.9 {:.0} µs", p.p99_9);
    let deadline_label = format!("L = {period_us:.0} µs: deadline");
    let skipped_label = format!("{skipped} deadlines skipped");
    let mut lines = vec![
        VLine {
            x: p.p99_9,
            label: &p999_label,
            color: RGBColor(44, 160, 44),
        },
        VLine {
            x: p.max,
            label: &max_label,
            color: RGBColor(255, 127, 14),
        },
    ];
    if period_us > 0.0 {
        lines.push(VLine {
            x: period_us,
            label: &deadline_label,
            color: RGBColor(200, 0, 0),
        });
    }
    let notes = [
        "",
        &skipped_label,
        "(a wake-up L or more late",
        "skips those cycles: they",
        "have no latency to count)",
    ];
    let x_max = period_us.max(p.max).max(1.0) * 1.05;
    plot::log_histogram(
        path,
        "wake-up latency (how late each cycle's loop woke)",
        "wake-up latency [µs]",
        &v,
        200,
        x_max,
        &lines,
        &notes,
    )
}

pub fn plot(log: &Log, dir: &Path) -> Result<Vec<PathBuf>, String> {
    if log.controller.is_empty() {
        return Err("no /rtmaster/controller_state messages to plot".into());
    }
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let markers = markers(log);
    let mut written = Vec::new();
    let joints = log.controller[0].error_rad.len();
    for j in 0..joints {
        let path = dir.join(format!("joint_{}.png", joint_name(log, j)));
        joint_plot(log, j, &markers, &path)?;
        written.push(path);
    }
    let path = dir.join("latency_histogram.png");
    latency_histogram(log, &path)?;
    written.push(path);
    Ok(written)
}

#[cfg(test)]
mod tests;
