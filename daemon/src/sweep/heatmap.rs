//! A row of heat-map panels over a 2-D grid with one colour bar, optional zero contours.

use super::colors::{log_tick_label, short};
use super::contour::{sign_edges, zero_contour};
use plotters::prelude::*;
use std::path::Path;

/// One panel: `values[iy][ix]`, `None` drawn in the figure's `missing` colour.
pub struct Panel {
    pub caption: String,
    pub values: Vec<Vec<Option<f64>>>,
    /// Draw the zero contour of this field (NaN where undefined) in black.
    pub contour: Option<Vec<Vec<f64>>>,
    /// Draw the contour along cell edges (a yes/no field, like diverged or not) instead of
    /// interpolating between cell centres.
    pub staircase: bool,
}

/// How values become colours.
pub struct Scale {
    pub lo: f64,
    pub hi: f64,
    /// Values are mapped through log10 (lo and hi are then log10 bounds).
    pub log: bool,
    pub map: fn(f64) -> RGBColor,
    pub label: String,
}

impl Scale {
    fn t(&self, v: f64) -> f64 {
        let x = if self.log { v.log10() } else { v };
        if self.hi > self.lo {
            (x - self.lo) / (self.hi - self.lo)
        } else {
            0.5
        }
    }
}

pub struct Heat<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub x_ticks: &'a [String],
    pub y_ticks: &'a [String],
    pub panels: Vec<Panel>,
    pub scale: Scale,
    pub missing: RGBColor,
    /// What the missing colour and the contour mean, printed under the panels.
    pub note: &'a str,
}

fn e(err: impl std::fmt::Display) -> String {
    err.to_string()
}

/// Every n-th tick so at most ~8 labels show.
fn tick(ticks: &[String], v: f64) -> String {
    let i = v.round();
    if (v - i).abs() > 1e-6 || i < 0.0 || i as usize >= ticks.len() {
        return String::new();
    }
    let every = ticks.len().div_ceil(8).max(1);
    if (i as usize).is_multiple_of(every) {
        ticks[i as usize].clone()
    } else {
        String::new()
    }
}

pub fn draw(path: &Path, h: &Heat<'_>) -> Result<(), String> {
    let cols = h.panels.len().clamp(1, 3);
    let rows = h.panels.len().div_ceil(cols).max(1);
    let (panel_w, panel_h, bar_w) = (420u32, 380u32, 130u32);
    let width = panel_w * cols as u32 + bar_w;
    let height = panel_h * rows as u32 + 70;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (top, footer) = root.split_vertically(height - 28);
    footer
        .draw(&Text::new(h.note, (12, 6), ("sans-serif", 14).into_font()))
        .map_err(e)?;
    let top = top.titled(h.title, ("sans-serif", 20)).map_err(e)?;
    let (main, bar) = top.split_horizontally(width - bar_w);
    let areas = main.split_evenly((rows, cols));
    let nx = h.x_ticks.len();
    let ny = h.y_ticks.len();
    for (area, p) in areas.iter().zip(&h.panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(&p.caption, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(42)
            .y_label_area_size(62)
            .build_cartesian_2d(-0.5f64..(nx as f64 - 0.5), -0.5f64..(ny as f64 - 0.5))
            .map_err(e)?;
        let xf = |v: &f64| tick(h.x_ticks, *v);
        let yf = |v: &f64| tick(h.y_ticks, *v);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(nx * 2 + 1)
            .y_labels(ny * 2 + 1)
            .x_label_formatter(&xf)
            .y_label_formatter(&yf)
            .x_desc(h.x_label)
            .y_desc(h.y_label)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        let mut rects = Vec::with_capacity(nx * ny);
        for (iy, row) in p.values.iter().enumerate() {
            for (ix, v) in row.iter().enumerate() {
                let color = match v {
                    Some(v) if v.is_finite() => (h.scale.map)(h.scale.t(*v)),
                    _ => h.missing,
                };
                let (x, y) = (ix as f64, iy as f64);
                rects.push(Rectangle::new(
                    [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                    color.filled(),
                ));
            }
        }
        chart.draw_series(rects).map_err(e)?;
        if let Some(field) = &p.contour {
            let segments = if p.staircase {
                sign_edges(field)
            } else {
                zero_contour(field)
            };
            chart
                .draw_series(
                    segments
                        .into_iter()
                        .map(|(a, b)| PathElement::new(vec![a, b], BLACK.stroke_width(3))),
                )
                .map_err(e)?;
        }
    }
    colour_bar(&bar, &h.scale)
}

fn colour_bar(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    s: &Scale,
) -> Result<(), String> {
    let (lo, hi) = if s.hi > s.lo {
        (s.lo, s.hi)
    } else {
        (s.lo - 1.0, s.lo + 1.0)
    };
    let n = 100;
    let slice = |i: usize| lo + (hi - lo) * i as f64 / n as f64;
    let builder = |area| {
        let mut b = ChartBuilder::on(area);
        b.margin_top(40)
            .margin_bottom(50)
            .margin_right(8)
            .y_label_area_size(62);
        b
    };
    // Log scales are drawn in log10 units with many candidate ticks, labelled at 1, 2, 5 × 10^k.
    let mut chart = builder(area)
        .build_cartesian_2d(0f64..1f64, lo..hi)
        .map_err(e)?;
    let log = s.log;
    let yf = |v: &f64| {
        if log { log_tick_label(*v) } else { short(*v) }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(if log { 60 } else { 7 })
        .y_label_formatter(&yf)
        .y_desc(s.label.as_str())
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    chart
        .draw_series((0..n).map(|i| {
            let t = (i as f64 + 0.5) / n as f64;
            Rectangle::new([(0.0, slice(i)), (1.0, slice(i + 1))], (s.map)(t).filled())
        }))
        .map_err(e)?;
    Ok(())
}
