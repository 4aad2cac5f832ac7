//! Stacked line panels over one swept key; a diverged point breaks its line and is marked with a
//! cross at the top of the panel.

use super::colors::{log_tick_label, short};
use crate::plot::COLORS;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

pub struct Line {
    pub name: String,
    /// (x, y); `None` where the run diverged (or, in a divergence-time panel, where it did not).
    pub points: Vec<(f64, Option<f64>)>,
    /// Mark the `None` points with a cross at the top of the panel.
    pub mark_missing: bool,
}

pub struct LinePanel {
    pub y_label: String,
    pub lines: Vec<Line>,
    /// y on a log axis (for errors spanning decades).
    pub log: bool,
    /// Fixed y range (the divergence-time panel spans the run), else fitted to the data.
    pub y_range: Option<(f64, f64)>,
}

fn e(err: impl std::fmt::Display) -> String {
    err.to_string()
}

fn bounds(panel: &LinePanel) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for l in &panel.lines {
        for &(x, y) in &l.points {
            x0 = x0.min(x);
            x1 = x1.max(x);
            if let Some(y) = y.filter(|y| y.is_finite() && (!panel.log || *y > 0.0)) {
                let y = if panel.log { y.log10() } else { y };
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if x0 > x1 {
        (x0, x1) = (0.0, 1.0);
    }
    if x1 - x0 < 1e-12 {
        (x0, x1) = (x0 - 0.5, x1 + 0.5);
    }
    if y0 > y1 {
        (y0, y1) = (0.0, 1.0);
    }
    if y1 - y0 < 1e-12 {
        (y0, y1) = (y0 - 0.5, y1 + 0.5);
    }
    let pad = 0.08 * (y1 - y0);
    let xpad = 0.03 * (x1 - x0);
    (x0 - xpad, x1 + xpad, y0 - pad, y1 + 2.5 * pad)
}

pub fn draw(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[LinePanel],
    note: &str,
) -> Result<(), String> {
    let height = 220 * panels.len() as u32 + 80;
    let root = BitMapBackend::new(path, (920, height)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (top, footer) = root.split_vertically(height - 26);
    footer
        .draw(&Text::new(note, (12, 4), ("sans-serif", 14).into_font()))
        .map_err(e)?;
    let top = top.titled(title, ("sans-serif", 20)).map_err(e)?;
    for (n, (area, panel)) in top
        .split_evenly((panels.len(), 1))
        .iter()
        .zip(panels)
        .enumerate()
    {
        // Legend on the right, outside the data.
        let (plot, legend) = area.split_horizontally(670);
        draw_panel(&plot, x_label, panel)?;
        // One legend, beside the first panel: every panel has the same lines.
        if n == 0 {
            draw_legend(&legend, &panel.lines)?;
        }
    }
    root.present()
        .map_err(|err| format!("writing {}: {err}", path.display()))
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// One panel's axes and lines: each line's defined points as strokes with dots, its missing
/// points (where marked) as crosses at the top.
fn draw_panel(plot: &Area, x_label: &str, panel: &LinePanel) -> Result<(), String> {
    let (x0, x1, mut y0, mut y1) = bounds(panel);
    if let Some((lo, hi)) = panel.y_range {
        (y0, y1) = (lo, hi + 0.1 * (hi - lo));
    }
    let mut chart = ChartBuilder::on(plot)
        .margin(8)
        .x_label_area_size(38)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    let log = panel.log;
    let yf = |v: &f64| {
        if log { log_tick_label(*v) } else { short(*v) }
    };
    let mut mesh = chart.configure_mesh();
    // Grid lines cost more PNG bytes than they help a reader here: ticks only.
    mesh.disable_x_mesh();
    if log {
        // Many candidate ticks, labelled only where 10^v is 1, 2 or 5 × 10^k.
        mesh.y_labels(60).disable_y_mesh();
    }
    mesh.x_desc(x_label)
        .y_desc(panel.y_label.as_str())
        .y_label_formatter(&yf)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(e)?;
    let top_y = y1 - 0.04 * (y1 - y0);
    for (i, l) in panel.lines.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        for s in strokes(&l.points, log).iter().filter(|s| !s.is_empty()) {
            chart
                .draw_series(LineSeries::new(s.iter().copied(), color.stroke_width(2)))
                .map_err(e)?;
            chart
                .draw_series(s.iter().map(|&p| Circle::new(p, 2, color.filled())))
                .map_err(e)?;
        }
        if l.mark_missing {
            chart
                .draw_series(
                    l.points
                        .iter()
                        .filter(|p| p.1.is_none())
                        .map(|&(x, _)| Cross::new((x, top_y), 5, color.stroke_width(2))),
                )
                .map_err(e)?;
        }
    }
    Ok(())
}

/// Consecutive defined points form one stroke (y as drawn: log10 on a log axis); an undefined
/// point, or one a log axis cannot show, ends it.
fn strokes(points: &[(f64, Option<f64>)], log: bool) -> Vec<Vec<(f64, f64)>> {
    let ty = |y: f64| if log { y.log10() } else { y };
    let mut run: Vec<(f64, f64)> = Vec::new();
    let mut strokes = Vec::new();
    for &(x, y) in points {
        match y.filter(|y| y.is_finite() && (!log || *y > 0.0)) {
            Some(y) => run.push((x, ty(y))),
            None => strokes.push(std::mem::take(&mut run)),
        }
    }
    strokes.push(run);
    strokes
}

fn draw_legend(legend: &Area, lines: &[Line]) -> Result<(), String> {
    for (i, l) in lines.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let y = 20 + 22 * i as i32;
        legend
            .draw(&PathElement::new(
                vec![(8, y), (34, y)],
                color.stroke_width(3),
            ))
            .map_err(e)?;
        legend
            .draw(&Text::new(
                l.name.as_str(),
                (40, y - 7),
                ("sans-serif", 14).into_font(),
            ))
            .map_err(e)?;
    }
    Ok(())
}
