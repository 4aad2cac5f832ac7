//! The figures of a sweep: line plots for one key, heat maps for two (per-joint RMS of each
//! controller, the TDC/ST-TDC ratio with its ratio-1 contour, the divergence boundary).
//! Panels show the first leg's joints; the CSV holds every joint.

use super::Sweep;
use super::colors::{self, DIVERGED, axis_label};
use super::grid::Axis;
use super::heatmap::{self, Heat, Panel, Scale};
use super::lines::{self, Line, LinePanel};
use plotters::style::WHITE;
use rtmaster_shared::config::{Config, ControllerKind, JOINTS_PER_LEG};
use std::path::{Path, PathBuf};

fn title(kind: ControllerKind) -> &'static str {
    kind.label()
}

/// RMS after 0.5 s of joint `j`, `None` if the run diverged.
fn rms(s: &Sweep, cell: usize, kind: ControllerKind, j: usize) -> Option<f64> {
    let r = s.run(cell, kind)?;
    if r.outcome.divergence.is_some() {
        return None;
    }
    r.outcome.table.joints.get(j).map(|t| t.rms_error_mdeg)
}

fn divergence_time(s: &Sweep, cell: usize, kind: ControllerKind) -> Option<f64> {
    s.run(cell, kind)?
        .outcome
        .divergence
        .as_ref()
        .map(|d| d.time_s)
}

fn x_of(axis: &Axis, i: usize) -> f64 {
    axis.values[i].as_f64().unwrap_or(i as f64)
}

fn ticks(axis: &Axis) -> Vec<String> {
    axis.values.iter().map(|v| v.to_string()).collect()
}

pub fn draw(base: &Config, s: &Sweep, dir: &Path) -> Result<Vec<PathBuf>, String> {
    let joints: Vec<String> = base
        .joint_names()
        .take(JOINTS_PER_LEG)
        .map(String::from)
        .collect();
    match s.axes.len() {
        1 => line_plots(s, &joints, dir, 0, None),
        2 => {
            let mut files = heat_maps(s, &joints, dir)?;
            // A short axis (e.g. two durations) also reads well as a family of curves.
            for (short, long) in [(1, 0), (0, 1)] {
                if s.axes[short].values.len() <= 4 && s.axes[long].values.len() > 4 {
                    files.extend(line_plots(s, &joints, dir, long, Some(short))?);
                    break;
                }
            }
            Ok(files)
        }
        _ => Ok(Vec::new()),
    }
}

/// RMS per joint and divergence time against axis `along`; one line per controller (and per value of
/// axis `family`, if given).
fn line_plots(
    s: &Sweep,
    joints: &[String],
    dir: &Path,
    along: usize,
    family: Option<usize>,
) -> Result<Vec<PathBuf>, String> {
    let axis = &s.axes[along];
    let groups = family_groups(s, family);
    let mut panels: Vec<LinePanel> = joints
        .iter()
        .enumerate()
        .map(|(j, name)| LinePanel {
            y_label: format!("{name} RMS e [10⁻³ deg]"),
            lines: controller_lines(s, &groups, along, true, |c, k| rms(s, c, k, j)),
            log: false,
            y_range: None,
        })
        .collect();
    let (lo, hi) = panels
        .iter()
        .flat_map(|p| &p.lines)
        .flat_map(|l| &l.points)
        .filter_map(|p| p.1)
        .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    let log = lo > 0.0 && hi / lo > 10.0;
    for p in &mut panels {
        p.log = log;
    }
    panels.push(LinePanel {
        y_label: "diverged at t [s]".into(),
        lines: controller_lines(s, &groups, along, false, |c, k| divergence_time(s, c, k)),
        log: false,
        y_range: Some((
            0.0,
            s.cells
                .iter()
                .map(|c| c.cfg.cycle.duration_s)
                .fold(0.0, f64::max),
        )),
    });
    let name = if family.is_some() {
        "lines.png"
    } else {
        "sweep.png"
    };
    let path = dir.join(name);
    lines::draw(
        &path,
        &format!("RMS tracking error after 0.5 s against {}", axis.key.name),
        &axis_label(&axis.key.name, axis.key.scale),
        &panels,
        "× at the top of a panel: that run diverged (no RMS); bottom panel: when it diverged (absent = ran to the end)",
    )?;
    Ok(vec![path])
}

/// The cells of each family of lines, with the family's label: all cells unlabelled without
/// `family`, else one group per value of axis `family` (", KEY = VALUE").
fn family_groups(s: &Sweep, family: Option<usize>) -> Vec<(String, Vec<usize>)> {
    let fam_values = family.map_or(1, |f| s.axes[f].values.len());
    (0..fam_values)
        .map(|fv| {
            let label = family.map_or(String::new(), |f| {
                format!(", {} = {}", s.axes[f].key.name, s.axes[f].values[fv])
            });
            let cells = s
                .cells
                .iter()
                .filter(|c| family.is_none_or(|f| c.coords[f] == fv))
                .map(|c| c.index)
                .collect();
            (label, cells)
        })
        .collect()
}

/// One line per controller and group: `y(cell, controller)` against axis `along`.
fn controller_lines(
    s: &Sweep,
    groups: &[(String, Vec<usize>)],
    along: usize,
    mark_missing: bool,
    y: impl Fn(usize, ControllerKind) -> Option<f64>,
) -> Vec<Line> {
    let axis = &s.axes[along];
    let mut lines = Vec::new();
    for &k in &s.kinds {
        for (label, cells) in groups {
            lines.push(Line {
                name: format!("{}{label}", title(k)),
                points: cells
                    .iter()
                    .map(|&c| (x_of(axis, s.cells[c].coords[along]), y(c, k)))
                    .collect(),
                mark_missing,
            });
        }
    }
    lines
}

/// `values[iy][ix]` over axis 0 (x) and axis 1 (y).
fn grid_of<T>(s: &Sweep, f: impl Fn(usize) -> T) -> Vec<Vec<T>> {
    let (nx, ny) = (s.axes[0].values.len(), s.axes[1].values.len());
    (0..ny)
        .map(|iy| (0..nx).map(|ix| f(ix * ny + iy)).collect())
        .collect()
}

fn heat_maps(s: &Sweep, joints: &[String], dir: &Path) -> Result<Vec<PathBuf>, String> {
    let (ax, ay) = (&s.axes[0], &s.axes[1]);
    let (x_label, y_label) = (
        axis_label(&ax.key.name, ax.key.scale),
        axis_label(&ay.key.name, ay.key.scale),
    );
    let (x_ticks, y_ticks) = (ticks(ax), ticks(ay));
    let mut files = Vec::new();
    // One colour scale for every controller's RMS map, so the maps compare by colour.
    let all: Vec<f64> = s
        .kinds
        .iter()
        .flat_map(|&k| {
            (0..s.cells.len())
                .flat_map(move |c| (0..joints.len()).filter_map(move |j| rms(s, c, k, j)))
        })
        .filter(|v| *v > 0.0 && v.is_finite())
        .collect();
    let (lo, hi) = all
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo > hi { (1.0, 10.0) } else { (lo, hi) };
    for &k in &s.kinds {
        let panels = joints
            .iter()
            .enumerate()
            .map(|(j, name)| Panel {
                caption: name.clone(),
                values: grid_of(s, |c| rms(s, c, k, j)),
                contour: None,
                staircase: false,
            })
            .collect();
        let path = dir.join(format!("rms_{}.png", k.as_str()));
        heatmap::draw(
            &path,
            &Heat {
                title: &format!("{}: RMS tracking error after 0.5 s", title(k)),
                x_label: &x_label,
                y_label: &y_label,
                x_ticks: &x_ticks,
                y_ticks: &y_ticks,
                panels,
                scale: Scale {
                    lo: lo.log10(),
                    hi: hi.log10(),
                    log: true,
                    map: colors::viridis,
                    label: "RMS e [10⁻³ deg] (log)".into(),
                },
                missing: DIVERGED,
                note: "grey: the run diverged (no RMS)",
            },
        )?;
        files.push(path);
    }
    if s.kinds.contains(&ControllerKind::Tdc) && s.kinds.contains(&ControllerKind::StTdc) {
        files.push(ratio_map(
            s, joints, dir, &x_label, &y_label, &x_ticks, &y_ticks,
        )?);
    }
    files.push(divergence_map(
        s, dir, &x_label, &y_label, &x_ticks, &y_ticks,
    )?);
    Ok(files)
}

fn ratio_map(
    s: &Sweep,
    joints: &[String],
    dir: &Path,
    x_label: &str,
    y_label: &str,
    x_ticks: &[String],
    y_ticks: &[String],
) -> Result<PathBuf, String> {
    let ratio = |c: usize, j: usize| {
        Some(rms(s, c, ControllerKind::Tdc, j)? / rms(s, c, ControllerKind::StTdc, j)?)
            .filter(|r| r.is_finite() && *r > 0.0)
    };
    // Symmetric about 1, saturating at ×10 either way: the interesting range is 0.5–2, and one
    // extreme cell should not wash the rest out.
    let mut span = 0.05f64;
    for c in 0..s.cells.len() {
        for j in 0..joints.len() {
            if let Some(r) = ratio(c, j) {
                span = span.max(r.log10().abs());
            }
        }
    }
    let span = span.min(1.0);
    let panels = joints
        .iter()
        .enumerate()
        .map(|(j, name)| Panel {
            caption: name.clone(),
            values: grid_of(s, |c| ratio(c, j)),
            contour: Some(grid_of(s, |c| ratio(c, j).map_or(f64::NAN, f64::log10))),
            staircase: false,
        })
        .collect();
    let path = dir.join("ratio.png");
    heatmap::draw(
        &path,
        &Heat {
            title: "RMS ratio TDC / ST-TDC after 0.5 s (> 1: ST-TDC tracks better)",
            x_label,
            y_label,
            x_ticks,
            y_ticks,
            panels,
            scale: Scale {
                lo: -span,
                hi: span,
                log: true,
                map: colors::diverging,
                label: "TDC / ST-TDC (log; saturates past ×10)".into(),
            },
            missing: DIVERGED,
            note: "black line: ratio 1 (the controllers tie); grey: either run diverged",
        },
    )?;
    Ok(path)
}

fn divergence_map(
    s: &Sweep,
    dir: &Path,
    x_label: &str,
    y_label: &str,
    x_ticks: &[String],
    y_ticks: &[String],
) -> Result<PathBuf, String> {
    let longest = s
        .cells
        .iter()
        .map(|c| c.cfg.cycle.duration_s)
        .fold(0.0, f64::max);
    let panels = s
        .kinds
        .iter()
        .map(|&k| Panel {
            caption: title(k).to_string(),
            values: grid_of(s, |c| divergence_time(s, c, k)),
            contour: Some(grid_of(s, |c| {
                if divergence_time(s, c, k).is_some() {
                    -1.0
                } else {
                    1.0
                }
            })),
            staircase: true,
        })
        .collect();
    let path = dir.join("divergence.png");
    heatmap::draw(
        &path,
        &Heat {
            title: "Divergence: when each run diverged (white: it ran to the end)",
            x_label,
            y_label,
            x_ticks,
            y_ticks,
            panels,
            scale: Scale {
                lo: 0.0,
                hi: longest,
                log: false,
                map: colors::viridis,
                label: "diverged at t [s]".into(),
            },
            missing: WHITE,
            note: "white: ran to the end without diverging; black line: the divergence boundary",
        },
    )?;
    Ok(path)
}
