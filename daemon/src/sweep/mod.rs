//! `rtmaster sweep`: `sim` over a grid of settings, on every core — where each controller tracks
//! better and where it diverges (docs/robustness.md).
//!
//! Every cell is a validated configuration run by `sim`'s own `simulate_with_delay`, so a cell is
//! bit for bit what `rtmaster sim` prints for the same settings.

mod colors;
mod contour;
mod figures;
mod grid;
mod heatmap;
mod keys;
mod lines;
mod output;
mod runner;
mod study;

use crate::sim::ScenarioArg;
use rtmaster_shared::config::{Config, ControllerKind};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// An axis: KEY=FROM:TO:STEP (inclusive), KEY=V1,V2,… or KEY=V (a fixed override). KEY is a
    /// configuration key (`controller.lambda_per_s`, `drive.encoder_bits`, `robot.drives[2].coulomb_friction_nm`),
    /// `KEY*` to scale it, or a pseudo-key (`sim.torque_delay_us`, `scenario.gravity_scale`,
    /// `robot.inertia_scale`, `robot.mass_scale`, `robot.friction_scale`). Repeat for more axes.
    #[arg(long, value_name = "KEY=SPEC")]
    pub vary: Vec<String>,
    /// Controllers to run in every cell.
    #[arg(long, value_parser = crate::master::controller_arg(), value_delimiter = ',', default_values = ["tdc", "st-tdc"])]
    pub controllers: Vec<ControllerKind>,
    /// Simulated time of every cell, s (default: `cycle.duration_s`, 24 s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Scenario (default: the configuration's, `paper`).
    #[arg(long, value_enum)]
    pub scenario: Option<ScenarioArg>,
    /// Base configuration file (default: the built-in one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Output folder: sweep.csv, sweep.json, figures (default `sweep`; with --study, `docs`).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run the documented maps and write DIR/robustness.md with figures in DIR/robustness/.
    #[arg(long, conflicts_with = "vary")]
    pub study: bool,
    /// With --study: values per axis of each map (the committed study uses the default).
    #[arg(long, default_value_t = study::DEFAULT_POINTS)]
    pub study_points: usize,
}

/// The base configuration every cell starts from: file or default, scenario, duration, validated.
fn base_config(args: &Args) -> Result<Config, String> {
    let mut cfg = Config::load_or_default(args.config.as_deref()).map_err(|e| e.to_string())?;
    if let Some(s) = args.scenario {
        cfg = cfg.with_scenario(s.into());
    }
    if let Some(d) = args.duration {
        cfg.cycle.duration_s = d;
    }
    cfg.validate("command line").map_err(|e| e.to_string())?;
    Ok(cfg)
}

fn threads(args: &Args) -> Result<usize, String> {
    match args.threads {
        Some(0) => Err("--threads must be at least 1".into()),
        Some(n) => Ok(n),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

/// A finished sweep, in memory: what the outputs, figures and the study read.
pub struct Sweep {
    pub axes: Vec<grid::Axis>,
    pub cells: Vec<runner::Cell>,
    pub kinds: Vec<ControllerKind>,
    pub runs: Vec<runner::Run>,
    pub cost: runner::Cost,
}

impl Sweep {
    /// The run of controller `kind` in cell `cell`.
    pub fn run(&self, cell: usize, kind: ControllerKind) -> Option<&runner::Run> {
        let k = self.kinds.iter().position(|&x| x == kind)?;
        self.runs.get(cell * self.kinds.len() + k)
    }
}

/// Parse, build every cell, run.
pub fn sweep(
    base: &Config,
    vary: &[String],
    kinds: &[ControllerKind],
    threads: usize,
) -> Result<Sweep, String> {
    let axes = grid::parse_axes(vary, base)?;
    let cells = runner::cells(base, 0.0, &axes)?;
    let (runs, cost) = runner::run_all(&cells, kinds, threads);
    Ok(Sweep {
        axes,
        cells,
        kinds: kinds.to_vec(),
        runs,
        cost,
    })
}

/// Write sweep.csv, sweep.json and the figures into `dir`; the figure file names.
pub fn write_outputs(
    base: &Config,
    s: &Sweep,
    dir: &Path,
    command: &str,
) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    let joints: Vec<&str> = base.joint_names().collect();
    output::write(
        &dir.join("sweep.csv"),
        &output::csv(&s.axes, &s.cells, &s.runs, &joints),
    )?;
    let json = output::json(base, &s.axes, &s.cells, &s.runs, &s.cost, command);
    output::write(
        &dir.join("sweep.json"),
        &serde_json::to_string_pretty(&json).expect("json"),
    )?;
    figures::draw(base, s, dir)
}

/// The closing lines: what ran, what it cost, where it diverged.
pub fn summary(s: &Sweep) -> String {
    let c = &s.cost;
    let cells = s.cells.len();
    let mut out = format!(
        "{cells} cell(s) × {} controller(s) = {} runs on {} thread(s) in {:.1} s wall; CPU {:.3} s per run, {:.3} s per cell\n",
        s.kinds.len(),
        c.runs,
        c.threads,
        c.wall_s,
        c.cpu_s / c.runs.max(1) as f64,
        c.cpu_s / cells.max(1) as f64,
    );
    for &k in &s.kinds {
        let diverged = (0..cells)
            .filter(|&i| s.run(i, k).is_some_and(|r| r.outcome.divergence.is_some()))
            .count();
        out.push_str(&format!(
            "  {}: diverged in {diverged} of {cells} cell(s)\n",
            k.as_str()
        ));
    }
    out
}

pub fn main(args: Args) -> Result<(), String> {
    let base = base_config(&args)?;
    let threads = threads(&args)?;
    if args.study {
        let dir = args.out.clone().unwrap_or_else(|| PathBuf::from("docs"));
        return study::run(&base, &dir, threads, args.study_points);
    }
    let kinds: Vec<ControllerKind> = {
        let mut k: Vec<ControllerKind> = Vec::new();
        for &c in &args.controllers {
            if !k.contains(&c) {
                k.push(c);
            }
        }
        k
    };
    let s = sweep(&base, &args.vary, &kinds, threads)?;
    let dir = args.out.clone().unwrap_or_else(|| PathBuf::from("sweep"));
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let figures = write_outputs(&base, &s, &dir, &command)?;
    print!("{}", summary(&s));
    println!("wrote {}", dir.join("sweep.csv").display());
    println!("wrote {}", dir.join("sweep.json").display());
    for f in figures {
        println!("wrote {}", f.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests;
