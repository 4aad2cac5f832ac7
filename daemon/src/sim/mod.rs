//! `rtmaster sim`: the paper's experiment in one process — controller at the cycle rate on encoder
//! counts, the exact coupled leg model, no bus. Prints a Table-1-shaped table, `--json`, `--csv`.

mod csv;
mod divergence;
mod report;
mod report_figures;
mod run;

pub use divergence::DivergenceCheck;
pub use run::{SimOutcome, simulate};

use rtmaster_shared::config::{Config, ControllerKind, GainLaw, ScenarioName, SlidingUnit};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerChoice {
    Tdc,
    StTdc,
    Both,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (default: the built-in one, `rtmaster config --print-default`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Simulated time, s (default: `cycle.duration_s`, 24 s).
    #[arg(long)]
    pub duration: Option<f64>,
    #[arg(long, value_enum, default_value = "both")]
    pub controller: ControllerChoice,
    /// Scenario (default: the configuration's, `paper`).
    #[arg(long, value_enum)]
    pub scenario: Option<ScenarioArg>,
    /// Override the unit of s in the gain law.
    #[arg(long, value_enum)]
    pub sliding_unit: Option<UnitArg>,
    /// Override the adaptation low-pass cut-off, Hz (0 = off).
    #[arg(long)]
    pub adaptation_filter_hz: Option<f64>,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the per-cycle trace (t, q_d, q, e, τ, m, s per joint) to this CSV file.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write MCAP logs into this folder (one session per controller).
    #[arg(long, value_name = "DIR")]
    pub log: Option<PathBuf>,
    /// Do not write MCAP logs.
    #[arg(long)]
    pub no_log: bool,
    /// Run the whole reproduction study and write `reproduction.md` and figures into DIR.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ScenarioArg {
    Paper,
    Upright,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum UnitArg {
    Rad,
    Deg,
}

impl From<ScenarioArg> for ScenarioName {
    fn from(s: ScenarioArg) -> Self {
        match s {
            ScenarioArg::Paper => ScenarioName::Paper,
            ScenarioArg::Upright => ScenarioName::Upright,
        }
    }
}

/// The configuration a sim run uses: file or default, then the command line's overrides, validated.
pub fn configure(args: &Args) -> Result<Config, String> {
    let mut cfg = Config::load_or_default(args.config.as_deref()).map_err(|e| e.to_string())?;
    if let Some(s) = args.scenario {
        cfg = cfg.with_scenario(s.into());
    }
    if let Some(d) = args.duration {
        cfg.cycle.duration_s = d;
    }
    if let Some(u) = args.sliding_unit {
        cfg.controller.st_tdc.sliding_unit = match u {
            UnitArg::Rad => SlidingUnit::Rad,
            UnitArg::Deg => SlidingUnit::Deg,
        };
    }
    if let Some(f) = args.adaptation_filter_hz {
        cfg.controller.st_tdc.adaptation_filter_hz = f;
    }
    cfg.validate("command line").map_err(|e| e.to_string())?;
    Ok(cfg)
}

pub fn kinds(choice: ControllerChoice) -> Vec<ControllerKind> {
    match choice {
        ControllerChoice::Tdc => vec![ControllerKind::Tdc],
        ControllerChoice::StTdc => vec![ControllerKind::StTdc],
        ControllerChoice::Both => vec![ControllerKind::StTdc, ControllerKind::Tdc],
    }
}

/// One line naming the ST-TDC reading in force (unit of s, filter, law).
pub fn reading(cfg: &Config) -> String {
    let st = &cfg.controller.st_tdc;
    let filter = if st.adaptation_filter_hz > 0.0 {
        format!("adaptation low-pass {} Hz", st.adaptation_filter_hz)
    } else {
        "no adaptation filter".to_string()
    };
    let law = match st.law {
        GainLaw::Clamped => "clamped",
        GainLaw::Literal => "literal",
    };
    format!(
        "s in {}/s, {filter}, gain law {law}, m0 = {}",
        st.sliding_unit.as_str(),
        st.initial_gain_kgm2
    )
}

pub fn main(args: Args) -> Result<(), String> {
    if let Some(dir) = &args.report {
        let cfg = configure(&args)?;
        return report::write_report(&cfg, dir);
    }
    let cfg = configure(&args)?;
    let check = DivergenceCheck::default();
    let started = Instant::now();
    let kinds = kinds(args.controller);
    let want_trace = args.csv.is_some();
    // Each controller runs on its own thread: the runs are independent.
    let results: Vec<(SimOutcome, Vec<csv::TraceRow>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = kinds
            .iter()
            .map(|&kind| {
                let cfg = &cfg;
                scope.spawn(move || {
                    let mut trace = Vec::new();
                    let outcome = simulate(cfg, kind, &check, &mut |r| {
                        if want_trace {
                            trace.push(csv::TraceRow::from_record(r));
                        }
                    });
                    (outcome, trace)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("sim thread"))
            .collect()
    });
    let wall_s = started.elapsed().as_secs_f64();
    if let Some(path) = &args.csv {
        csv::write(path, &cfg, &results).map_err(|e| format!("writing {}: {e}", path.display()))?;
    }
    let outcomes: Vec<&SimOutcome> = results.iter().map(|(o, _)| o).collect();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report::json(&cfg, &outcomes, wall_s)).expect("json")
        );
    } else {
        print!("{}", report::text(&cfg, &outcomes, wall_s));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
