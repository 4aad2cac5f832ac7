//! `--plot DIR`: PNGs of tracking error, gain, sliding variable and torque per joint, and a
//! wake-up latency histogram.

use super::load::Log;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

type Series<'a> = (&'a str, Box<dyn Fn(usize, usize) -> f64 + 'a>);

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-12);
    (lo - pad, hi + pad)
}

fn err(e: impl std::fmt::Display) -> String {
    format!("plot: {e}")
}

fn joint_plot(log: &Log, joint: usize, path: &Path) -> Result<(), String> {
    let name = log
        .joint_names
        .get(joint)
        .cloned()
        .unwrap_or_else(|| format!("joint{joint}"));
    let time: Vec<f64> = log
        .controller
        .iter()
        .map(|m| log.time_s(m.stamp_ns))
        .collect();
    let (t0, t1) = range(time.iter().copied());
    let series: [Series<'_>; 4] = [
        (
            "tracking error e [1e-3 deg]",
            Box::new(|k, j| log.controller[k].error_rad[j].to_degrees() * 1e3),
        ),
        (
            "gain M [kg m^2]",
            Box::new(|k, j| log.controller[k].gain_kgm2[j]),
        ),
        (
            "sliding variable s",
            Box::new(|k, j| log.controller[k].sliding[j]),
        ),
        (
            "torque command [N m]",
            Box::new(|k, j| log.controller[k].torque_cmd_nm[j]),
        ),
    ];
    let root = BitMapBackend::new(path, (1200, 1200)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let panels = root.split_evenly((4, 1));
    for (area, (label, value)) in panels.iter().zip(series.iter()) {
        let n = log.controller.len();
        let (lo, hi) = range((0..n).map(|k| value(k, joint)));
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{name}: {label}"), ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1, lo..hi)
            .map_err(err)?;
        chart.configure_mesh().x_desc("t [s]").draw().map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                (0..n).map(|k| (time[k], value(k, joint))),
                &BLUE,
            ))
            .map_err(err)?;
    }
    root.present().map_err(err)
}

fn latency_histogram(log: &Log, path: &Path) -> Result<(), String> {
    let v: Vec<f64> = log.timing.iter().map(|t| t.wake_latency_us).collect();
    let (lo, hi) = range(v.iter().copied());
    let bins = 100usize;
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0u32; bins];
    for x in &v {
        let b = (((x - lo) / width) as usize).min(bins - 1);
        counts[b] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1);
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("wake-up latency", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(lo..hi, 0u32..top + top / 10 + 1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("latency [us]")
        .y_desc("cycles")
        .draw()
        .map_err(err)?;
    chart
        .draw_series(counts.iter().enumerate().map(|(i, &c)| {
            let x0 = lo + i as f64 * width;
            Rectangle::new([(x0, 0), (x0 + width, c)], BLUE.filled())
        }))
        .map_err(err)?;
    root.present().map_err(err)
}

pub fn plot(log: &Log, dir: &Path) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut written = Vec::new();
    if log.controller.is_empty() {
        return Err("no /rtmaster/controller_state messages to plot".into());
    }
    let joints = log.controller[0].error_rad.len();
    for j in 0..joints {
        let name = log
            .joint_names
            .get(j)
            .cloned()
            .unwrap_or_else(|| format!("joint{j}"));
        let path = dir.join(format!("joint_{name}.png"));
        joint_plot(log, j, &path)?;
        written.push(path);
    }
    let path = dir.join("latency_histogram.png");
    latency_histogram(log, &path)?;
    written.push(path);
    Ok(written)
}
