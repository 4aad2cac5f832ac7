//! PNG figures (plotters), shared by `sim --report` and `inspect --plot`.
//!
//! Every panel keeps its legend in a column to the right of the plot, so a legend can never sit
//! on the data, and every time plot draws the log's events as vertical dashed lines named in that
//! legend, so a spike can be tied to the bus event under it.
//!
//! Font sizes are not free: plotters' TrueType path rasterises each glyph into a square of the
//! font size with the pen at its left edge, and at 13 px DejaVu Sans loses most of its "j" (the
//! "joint" legends of the first report figures). [`LEGEND_FONT_PX`] and [`AXIS_FONT_PX`] are
//! sizes that render every glyph of our labels; a test guards them.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::Path;

/// One named series of (x, y) points.
pub struct Series<'a> {
    pub name: &'a str,
    pub points: &'a [(f64, f64)],
}

/// A vertical marker at a time: one event of the log (`kind` as logged, e.g. `JointLost`), and
/// the joint it is about, if any (named in the legend: a joint's figure also marks the others').
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    pub time_s: f64,
    pub kind: String,
    pub joint: Option<String>,
}

/// Series colours in order: the first series of every panel is blue, the second red, …
/// (the sweep's line figures, `sweep/lines.rs`, draw with the same).
pub const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(127, 127, 127),
];

pub const LEGEND_FONT_PX: f64 = 15.0;
pub const AXIS_FONT_PX: f64 = 15.0;
const TITLE_FONT_PX: f64 = 22.0;
pub const LEGEND_WIDTH_PX: u32 = 250;
pub const FIGURE_WIDTH_PX: u32 = 1300;
const PANEL_HEIGHT_PX: u32 = 260;

/// The colour of an event kind's markers: faults dark, losses red, recoveries green, timing
/// orange, bookkeeping grey, so a reader knows the kind before reading the legend.
pub fn marker_color(kind: &str) -> RGBColor {
    match kind {
        "JointLost" => RGBColor(200, 0, 0),
        "JointRecovered" => RGBColor(0, 150, 60),
        "QuickStop" => RGBColor(150, 0, 150),
        "DeadlineMissed" => RGBColor(240, 140, 0),
        "ControllerFault" | "Diverged" | "LogWriteFailed" | "DriveFault" => RGBColor(0, 0, 0),
        "BusStall" => RGBColor(120, 0, 0),
        "RunStarted" | "RunFinished" => RGBColor(130, 130, 130),
        "JointStateChanged" => RGBColor(0, 120, 200),
        _ => RGBColor(140, 90, 40),
    }
}

fn e(err: impl std::fmt::Display) -> String {
    format!("plot: {err}")
}

/// The finite bounds of the points, widened when degenerate.
fn bounds<'a>(points: impl Iterator<Item = &'a (f64, f64)>) -> Option<(f64, f64, f64, f64)> {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    (x0 <= x1).then_some((x0, x1, y0, y1))
}

/// Legend rows: (sample style, text). Drawn top-down in the column right of a panel.
enum Key {
    Line(RGBColor),
    Dashed(RGBColor),
    Text,
}

fn legend_row_px() -> i32 {
    (LEGEND_FONT_PX * 1.45) as i32
}

fn draw_legend(
    area: &DrawingArea<BitMapBackend, Shift>,
    rows: &[(Key, String)],
) -> Result<(), String> {
    let font = ("sans-serif", LEGEND_FONT_PX).into_font();
    let row_px = legend_row_px();
    for (i, (key, text)) in rows.iter().enumerate() {
        let y = 14 + i as i32 * row_px;
        let mid = y + (LEGEND_FONT_PX * 0.5) as i32;
        match key {
            Key::Line(c) => {
                area.draw(&PathElement::new(
                    vec![(6, mid), (30, mid)],
                    c.stroke_width(3),
                ))
                .map_err(e)?;
            }
            Key::Dashed(c) => {
                for x in [6, 16, 26] {
                    area.draw(&PathElement::new(
                        vec![(x, mid), (x + 5, mid)],
                        c.stroke_width(3),
                    ))
                    .map_err(e)?;
                }
            }
            Key::Text => {}
        }
        let x = if matches!(key, Key::Text) { 6 } else { 38 };
        area.draw(&Text::new(text.clone(), (x, y), font.clone()))
            .map_err(e)?;
    }
    Ok(())
}

/// Characters of a legend's indented text row that fit the legend column.
const LEGEND_NAME_CHARS: usize = 26;

/// `names` comma-separated in rows of at most `width` characters, at most `rows` rows; what does
/// not fit is counted ("+3 more"), so a legend row never runs past the figure's edge.
pub fn wrap_names<'a>(
    names: impl Iterator<Item = &'a str>,
    width: usize,
    rows: usize,
) -> Vec<String> {
    let names: Vec<&str> = names.collect();
    let mut out: Vec<String> = Vec::new();
    for (i, name) in names.iter().enumerate() {
        let rest = names.len() - i;
        let more = format!("+{rest} more");
        match out.last_mut() {
            Some(line) if line.len() + 2 + name.len() <= width => {
                line.push_str(", ");
                line.push_str(name);
                continue;
            }
            _ => {}
        }
        if out.len() == rows {
            // No row left: the last one gives up its tail to say how many are missing.
            let line = out.last_mut().expect("rows > 0");
            while line.len() + 2 + more.len() > width && line.contains(", ") {
                let cut = line.rfind(", ").expect("checked");
                line.truncate(cut);
            }
            let shown: usize = out.iter().map(|l| l.split(", ").count()).sum();
            let line = out.last_mut().expect("rows > 0");
            line.push_str(&format!(", +{} more", names.len() - shown));
            return out;
        }
        out.push(name.to_string());
    }
    out
}

/// Draw stacked panels sharing the x axis; each panel has its own y label (with its unit) and
/// series. No event markers: for plots that are not against time.
pub fn panels(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[(&str, Vec<Series<'_>>)],
) -> Result<(), String> {
    draw_panels(path, title, x_label, panels, None)
}

/// As [`panels`], against time, with every marker inside the x range drawn as a dashed vertical
/// line on every panel and its kind (with how many) in the legend; "events: none" when there are
/// none, so an empty plot is known to be empty rather than unmarked.
pub fn time_panels(
    path: &Path,
    title: &str,
    panels: &[(&str, Vec<Series<'_>>)],
    markers: &[Marker],
) -> Result<(), String> {
    draw_panels(path, title, "t [s]", panels, Some(markers))
}

fn draw_panels(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[(&str, Vec<Series<'_>>)],
    markers: Option<&[Marker]>,
) -> Result<(), String> {
    let height = PANEL_HEIGHT_PX * panels.len() as u32 + 40;
    let root = BitMapBackend::new(path, (FIGURE_WIDTH_PX, height)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let root = root
        .titled(title, ("sans-serif", TITLE_FONT_PX))
        .map_err(e)?;
    // One x range for all panels, so their time axes line up.
    let (x0, x1) = bounds(
        panels
            .iter()
            .flat_map(|(_, s)| s.iter().flat_map(|s| s.points)),
    )
    .map_or(
        (0.0, 1.0),
        |(a, b, _, _)| if b > a { (a, b) } else { (a - 0.5, b + 0.5) },
    );
    let shown: Vec<&Marker> = markers
        .unwrap_or(&[])
        .iter()
        .filter(|m| m.time_s >= x0 && m.time_s <= x1)
        .collect();
    let mut event_rows = event_legend_rows(markers.is_some(), &shown);
    let areas = root.split_evenly((panels.len(), 1));
    for (index, (area, (y_label, series))) in areas.iter().zip(panels).enumerate() {
        let (plot_area, legend_area) = area.split_horizontally(FIGURE_WIDTH_PX - LEGEND_WIDTH_PX);
        let axes = (x_label, *y_label, x0, x1);
        let mut rows = draw_panel(&plot_area, axes, series, &shown)?;
        let last = index + 1 == panels.len();
        fill_legend_column(&mut rows, &mut event_rows, last);
        draw_legend(&legend_area, &rows)?;
    }
    root.present()
        .map_err(|err| format!("writing {}: {err}", path.display()))
}

/// The events' legend rows: each kind shown (with how many, in its marker's colour) and the
/// joints it concerns; "events: none" on a time plot without any; nothing on other plots.
fn event_legend_rows(time_plot: bool, shown: &[&Marker]) -> VecDeque<(Key, String)> {
    let mut kinds: BTreeMap<&str, (usize, BTreeSet<&str>)> = BTreeMap::new();
    for m in shown {
        let (n, joints) = kinds.entry(m.kind.as_str()).or_default();
        *n += 1;
        joints.extend(m.joint.as_deref());
    }
    let mut event_rows = VecDeque::new();
    if time_plot {
        if kinds.is_empty() {
            event_rows.push_back((Key::Text, "events: none".to_string()));
        }
        for (kind, (n, joints)) in &kinds {
            event_rows.push_back((Key::Dashed(marker_color(kind)), format!("{kind} ×{n}")));
            event_rows.extend(
                wrap_names(joints.iter().copied(), LEGEND_NAME_CHARS, 2)
                    .into_iter()
                    .map(|l| (Key::Text, format!("    {l}"))),
            );
        }
    }
    event_rows
}

/// One panel: axes over `x0..x1` (`axes`: x label, y label, x0, x1) and the series' fitted y
/// range, the shown markers as dashed lines, then the series; returns the series' legend rows.
fn draw_panel(
    plot_area: &DrawingArea<BitMapBackend, Shift>,
    (x_label, y_label, x0, x1): (&str, &str, f64, f64),
    series: &[Series<'_>],
    shown: &[&Marker],
) -> Result<Vec<(Key, String)>, String> {
    let (mut y0, mut y1) =
        bounds(series.iter().flat_map(|s| s.points)).map_or((0.0, 1.0), |(_, _, a, b)| (a, b));
    if y1 - y0 < 1e-12 {
        y0 -= 1.0;
        y1 += 1.0;
    }
    let pad = 0.05 * (y1 - y0);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let mut chart = ChartBuilder::on(plot_area)
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", AXIS_FONT_PX))
        .axis_desc_style(("sans-serif", AXIS_FONT_PX))
        .draw()
        .map_err(e)?;
    for m in shown {
        let c = marker_color(&m.kind);
        chart
            .draw_series(DashedLineSeries::new(
                [(m.time_s, y0), (m.time_s, y1)],
                6,
                4,
                c.stroke_width(1),
            ))
            .map_err(e)?;
    }
    let mut rows = Vec::new();
    for (i, s) in series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(
                s.points.iter().copied().filter(|p| p.1.is_finite()),
                color.stroke_width(1),
            ))
            .map_err(e)?;
        rows.push((Key::Line(color), s.name.to_string()));
    }
    Ok(rows)
}

/// The event kinds once: the lines are the same on every panel, so their legend starts beside
/// the top one and flows on into the next panels' columns when it is long. `rows` holds the
/// panel's series; the events that fit are moved from `event_rows` below them.
fn fill_legend_column(
    rows: &mut Vec<(Key, String)>,
    event_rows: &mut VecDeque<(Key, String)>,
    last: bool,
) {
    let room = (PANEL_HEIGHT_PX as usize - 20) / legend_row_px() as usize;
    if last && event_rows.len() > room.saturating_sub(rows.len()) {
        // The last column: cut, saying so, rather than draw past the figure's edge.
        event_rows.truncate(room.saturating_sub(rows.len() + 1));
        event_rows.push_back((Key::Text, "(more event kinds: inspect)".to_string()));
    }
    while rows.len() < room
        && let Some(row) = event_rows.pop_front()
    {
        rows.push(row);
    }
}

/// A vertical line on a histogram: where, its legend text, its colour.
pub struct VLine<'a> {
    pub x: f64,
    pub label: &'a str,
    pub color: RGBColor,
}

/// A histogram of `values` in `bins` equal bins over `0..x_max`, counts on a log axis so a
/// single cycle in the tail is as visible as the bulk; values beyond `x_max` go in the last bin.
/// `notes`: lines of text under the legend.
#[allow(clippy::too_many_arguments)]
pub fn log_histogram(
    path: &Path,
    title: &str,
    x_label: &str,
    values: &[f64],
    bins: usize,
    x_max: f64,
    lines: &[VLine<'_>],
    notes: &[&str],
) -> Result<(), String> {
    let bins = bins.max(1);
    let x_max = if x_max > 0.0 && x_max.is_finite() {
        x_max
    } else {
        1.0
    };
    let width = x_max / bins as f64;
    let mut counts = vec![0u64; bins];
    for &v in values.iter().filter(|v| v.is_finite()) {
        counts[((v.max(0.0) / width) as usize).min(bins - 1)] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64;
    let root = BitMapBackend::new(path, (FIGURE_WIDTH_PX, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let root = root
        .titled(title, ("sans-serif", TITLE_FONT_PX))
        .map_err(e)?;
    let (plot_area, legend_area) = root.split_horizontally(FIGURE_WIDTH_PX - LEGEND_WIDTH_PX);
    // The bars start below 1 so that a bin holding one cycle still shows.
    let floor = 0.5;
    let mut chart = ChartBuilder::on(&plot_area)
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..x_max, (floor..top * 2.0).log_scale())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("cycles (log scale)")
        .label_style(("sans-serif", AXIS_FONT_PX))
        .axis_desc_style(("sans-serif", AXIS_FONT_PX))
        .draw()
        .map_err(e)?;
    let mut rows = vec![(Key::Line(COLORS[0]), format!("{} cycles", values.len()))];
    // Lines first: a bar in the tail stays visible on top of the line that marks it.
    for l in lines {
        chart
            .draw_series(DashedLineSeries::new(
                [(l.x, floor), (l.x, top * 2.0)],
                8,
                4,
                l.color.stroke_width(2),
            ))
            .map_err(e)?;
        rows.push((Key::Dashed(l.color), l.label.to_string()));
    }
    chart
        .draw_series(
            counts
                .iter()
                .enumerate()
                .filter(|(_, c)| **c > 0)
                .map(|(i, &c)| {
                    let x = i as f64 * width;
                    Rectangle::new([(x, floor), (x + width, c as f64)], COLORS[0].filled())
                }),
        )
        .map_err(e)?;
    rows.extend(notes.iter().map(|n| (Key::Text, n.to_string())));
    draw_legend(&legend_area, &rows)?;
    root.present()
        .map_err(|err| format!("writing {}: {err}", path.display()))
}

/// Keep at most about `max` points, so a 90 s trace draws quickly: the lowest and the highest
/// point of each bucket, in time order, so a one-cycle spike survives (every n-th would drop it).
pub fn decimate(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max.max(2) {
        return points.to_vec();
    }
    let size = points.len().div_ceil((max / 2).max(1));
    let mut out = Vec::with_capacity(max + 2);
    for chunk in points.chunks(size) {
        let finite = || chunk.iter().enumerate().filter(|(_, p)| p.1.is_finite());
        let lo = finite()
            .min_by(|a, b| a.1.1.total_cmp(&b.1.1))
            .map(|(i, _)| i);
        let hi = finite()
            .max_by(|a, b| a.1.1.total_cmp(&b.1.1))
            .map(|(i, _)| i);
        match (lo, hi) {
            (Some(a), Some(b)) if a == b => out.push(chunk[a]),
            (Some(a), Some(b)) => {
                out.push(chunk[a.min(b)]);
                out.push(chunk[a.max(b)]);
            }
            _ => out.push(chunk[0]),
        }
    }
    out
}

pub mod png_check;

#[cfg(test)]
mod tests;
