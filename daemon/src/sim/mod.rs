//! `rtmaster sim`: the paper's experiment in one process — controller at the cycle rate on encoder
//! counts, the exact coupled leg model, no bus. Prints a Table-1-shaped table, `--json`, `--csv`.

mod csv;
mod divergence;
mod plant;
mod report;
mod report_figures;
mod run;

pub use divergence::DivergenceCheck;
pub use run::{Gap, SimOptions, SimOutcome, simulate, simulate_with, simulate_with_delay};

use crate::logger::{self, RunInfo};
pub use crate::master::ScenarioArg;
use rtmaster_shared::config::{Config, ControllerKind, GainLaw, SlidingUnit};
use rtmaster_shared::record::{EventKind, EventLevel, EventRecord, NO_JOINT};
use std::path::PathBuf;
use std::time::Instant;

/// `--controller`: one controller (a name of `ControllerKind::ALL`), `both` (the paper's pair:
/// ST-TDC and TDC) or `all` (every controller).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerChoice {
    One(ControllerKind),
    Both,
    All,
}

impl std::str::FromStr for ControllerChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "both" => Ok(ControllerChoice::Both),
            "all" => Ok(ControllerChoice::All),
            _ => s.parse().map(ControllerChoice::One),
        }
    }
}

fn controller_choice() -> impl clap::builder::TypedValueParser<Value = ControllerChoice> {
    use clap::builder::TypedValueParser as _;
    let mut names = ControllerKind::names().to_vec();
    names.extend(["both", "all"]);
    clap::builder::PossibleValuesParser::new(names)
        .map(|s| s.parse::<ControllerChoice>().expect("a listed name"))
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (default: the built-in one, `rtmaster config --print-default`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Simulated time, s (default: `cycle.duration_s`, 24 s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// A controller, `both` (ST-TDC and TDC, the paper's pair) or `all`.
    #[arg(long, value_parser = controller_choice(), default_value = "both")]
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
    /// Apply each new torque this long after t_k (a bus's transport delay), µs; rounded to sub-steps.
    #[arg(long, default_value_t = 0.0)]
    pub torque_delay_us: f64,
    /// `CYCLE:PERIODS`: from control cycle CYCLE the master does not run for PERIODS periods while
    /// the leg's physics does (the drives hold their torque): a realtime stall, deterministic.
    /// Repeatable.
    #[arg(long, value_name = "CYCLE:PERIODS", value_parser = parse_gap)]
    pub inject_gap: Vec<Gap>,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the per-cycle trace (t, q_d, q, e, τ, m, s per joint) to this CSV file.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write MCAP logs into this folder (one session per controller); as `run --log-dir`.
    #[arg(long = "log-dir", alias = "log", value_name = "DIR")]
    pub log: Option<PathBuf>,
    /// Do not write MCAP logs.
    #[arg(long)]
    pub no_log: bool,
    /// Run the whole reproduction study and write `reproduction.md` and figures into DIR.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
}

fn parse_gap(s: &str) -> Result<Gap, String> {
    let (c, p) = s
        .split_once(':')
        .ok_or_else(|| format!("{s:?}: expected CYCLE:PERIODS"))?;
    let num = |what: &str, v: &str| {
        v.parse::<u64>()
            .map_err(|_| format!("{s:?}: {what} {v:?} is not a whole number"))
    };
    let periods = num("PERIODS", p)?;
    if periods == 0 {
        return Err(format!("{s:?}: PERIODS must be at least 1"));
    }
    Ok(Gap {
        at: num("CYCLE", c)?,
        periods,
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum UnitArg {
    Rad,
    Deg,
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
    if args.inject_gap.len() > crate::master::MAX_STALLS {
        return Err(format!(
            "--inject-gap given {} times: at most {} gaps per run",
            args.inject_gap.len(),
            crate::master::MAX_STALLS
        ));
    }
    cfg.validate("command line").map_err(|e| e.to_string())?;
    Ok(cfg)
}

fn sim_event(
    cfg: &Config,
    cycle: u64,
    level: EventLevel,
    kind: EventKind,
    joint: u8,
    value: f64,
) -> EventRecord {
    EventRecord {
        cycle,
        scheduled_ns: cycle * cfg.cycle.period_ns,
        level,
        kind,
        joint,
        value,
        value2: 0.0,
    }
}

/// The log's last word on a run: finished, or where it diverged.
fn end_event(cfg: &Config, o: &SimOutcome) -> EventRecord {
    match &o.divergence {
        Some(d) => {
            let joint = cfg
                .joint_names()
                .position(|n| n == d.joint)
                .map_or(NO_JOINT, |j| j as u8);
            sim_event(
                cfg,
                d.cycle,
                EventLevel::Error,
                EventKind::Diverged,
                joint,
                d.value,
            )
        }
        None => sim_event(
            cfg,
            o.cycles_run.saturating_sub(1),
            EventLevel::Info,
            EventKind::RunFinished,
            NO_JOINT,
            o.cycles_run as f64,
        ),
    }
}

pub fn kinds(choice: ControllerChoice) -> Vec<ControllerKind> {
    match choice {
        ControllerChoice::One(k) => vec![k],
        ControllerChoice::Both => vec![ControllerKind::StTdc, ControllerKind::Tdc],
        ControllerChoice::All => {
            let mut v = vec![ControllerKind::StTdc, ControllerKind::Tdc];
            let rest: Vec<_> = ControllerKind::ALL
                .into_iter()
                .filter(|k| !v.contains(k))
                .collect();
            v.extend(rest);
            v
        }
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

/// One controller's run as `main` hands it to its thread: the outcome, the trace rows (with
/// `--csv`) and the log session written (unless `--no-log`).
type RunResult = Result<(SimOutcome, Vec<csv::TraceRow>, Option<PathBuf>), String>;

/// What every controller's run of one `rtmaster sim` shares.
struct RunSetup<'a> {
    cfg: &'a Config,
    check: DivergenceCheck,
    opts: SimOptions<'a>,
    want_trace: bool,
    log_dir: Option<PathBuf>,
    stamp: String,
}

/// Controller `kind`'s run, with its log session `<stamp>-<kind>` when logging.
fn run_controller(s: &RunSetup, kind: ControllerKind) -> RunResult {
    let cfg = s.cfg;
    let mut trace = Vec::new();
    let log = match &s.log_dir {
        Some(dir) => {
            let session = format!("{}-{}", s.stamp, kind.as_str());
            let mut info = RunInfo::from_config(cfg, &session, "sim", "none (simulation)");
            info.controller = kind.as_str().to_string();
            let (producer, handle) = logger::start(cfg, dir, info)
                .map_err(|e| format!("starting the log in {}: {e}", dir.display()))?;
            let period = cfg.cycle.period_ns as f64;
            let started = sim_event(
                cfg,
                0,
                EventLevel::Info,
                EventKind::RunStarted,
                NO_JOINT,
                period,
            );
            producer.push_event_waiting(&started);
            Some((producer, handle, dir.join(session)))
        }
        None => None,
    };
    let outcome = simulate_with(cfg, kind, &s.check, &s.opts, &mut |r| {
        if s.want_trace {
            trace.push(csv::TraceRow::from_record(r));
        }
        if let Some((producer, _, _)) = &log {
            // The simulation outruns real time: wait for room rather than drop.
            producer.push_cycle_waiting(r);
        }
    });
    let session = match log {
        Some((producer, handle, session)) => {
            producer.push_event_waiting(&end_event(cfg, &outcome));
            handle
                .finish()
                .map_err(|e| format!("finishing the log {}: {e}", session.display()))?;
            Some(session)
        }
        None => None,
    };
    Ok((outcome, trace, session))
}

pub fn main(args: Args) -> Result<(), String> {
    let cfg = configure(&args)?;
    if let Some(dir) = &args.report {
        return report::write_report(&cfg, dir);
    }
    let started = Instant::now();
    let setup = RunSetup {
        cfg: &cfg,
        check: DivergenceCheck::default(),
        opts: SimOptions {
            delay_substeps: (args.torque_delay_us * 1e3 / cfg.model.substep_ns as f64)
                .round()
                .max(0.0) as u32,
            gaps: &args.inject_gap,
        },
        want_trace: args.csv.is_some(),
        log_dir: (!args.no_log && cfg.log.enabled).then(|| {
            args.log
                .clone()
                .unwrap_or_else(|| PathBuf::from(&cfg.log.dir))
        }),
        stamp: logger::session_name("sim"),
    };
    // Each controller runs on its own thread: the runs are independent.
    let results: Vec<RunResult> = std::thread::scope(|scope| {
        let handles: Vec<_> = kinds(args.controller)
            .into_iter()
            .map(|kind| {
                let setup = &setup;
                scope.spawn(move || run_controller(setup, kind))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("sim thread"))
            .collect()
    });
    let wall_s = started.elapsed().as_secs_f64();
    let mut runs = Vec::new();
    let mut sessions = Vec::new();
    for r in results {
        let (outcome, trace, session) = r?;
        runs.push((outcome, trace));
        sessions.extend(session);
    }
    if let Some(path) = &args.csv {
        csv::write(path, &cfg, &runs).map_err(|e| format!("writing {}: {e}", path.display()))?;
    }
    let outcomes: Vec<&SimOutcome> = runs.iter().map(|(o, _)| o).collect();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report::json(&cfg, &outcomes, wall_s)).expect("json")
        );
    } else {
        let text = report::text(&cfg, &outcomes, wall_s);
        print!("{}", rtmaster::width::fit_to_terminal(&text));
        for s in &sessions {
            println!("log: {}", s.display());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
