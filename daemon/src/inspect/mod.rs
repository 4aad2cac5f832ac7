//! `rtmaster inspect` and `rtmaster recover`: read (possibly crashed) MCAP logs.
//!
//! Everything goes through the linear reader in [`read`], which needs no footer, so a file left
//! by a killed process is summarised like a finished one (and flagged incomplete).
//!
//! `--json` keys (stable): `files[] {path, complete, messages, error}`, `complete`, `metadata`,
//! `duration_s`, `cycles_logged`, `first_cycle`, `last_cycle`, `cycles_missing`, `gaps`,
//! `messages_per_topic`, `log_drops_total`, `wkc_complete`, `wkc_incomplete`, `wkc_zero`,
//! `missed_deadlines_total`, `wake_latency_us`/`compute_us`/`round_trip_us`
//! `{p50, p99, p99_9, max}`, `events[] {time_s, cycle, level, kind, text}`, `decode_errors`,
//! `tracking {cycles, duration_s, joints[] {joint, rms_error_mdeg, rms_error_transient_mdeg,
//! rms_velocity_error_deg_s, gain_at_0_5_s_kgm2, gain_end_kgm2, peak_error_mdeg,
//! peak_error_time_s}}`.

pub mod csv;
pub mod load;
pub mod plot;
pub mod read;
pub mod recover;
pub mod summary;

pub use load::{Log, LogInfo, Msg, Window, load, scan};
pub use recover::{RecoverArgs, recover};
pub use summary::{Summary, summarise, summarise_path};

use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// An .mcap file or a session folder (`<session>_0.mcap`, `_1`, … read in order).
    pub path: PathBuf,
    /// Print the summary as JSON (keys documented in docs/logging.md).
    #[arg(long)]
    pub json: bool,
    /// Write one topic's decoded messages as CSV to FILE (needs --topic).
    #[arg(long, value_name = "FILE", requires = "topic")]
    pub csv: Option<PathBuf>,
    /// Topic for --csv, e.g. /rtmaster/controller_state.
    #[arg(long)]
    pub topic: Option<String>,
    /// Write PNG plots into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Only messages at or after this time, s since the run's start.
    #[arg(long)]
    pub from: Option<f64>,
    /// Only messages at or before this time, s since the run's start.
    #[arg(long)]
    pub to: Option<f64>,
}

pub fn main(args: Args) -> Result<(), String> {
    let window = Window {
        from_s: args.from,
        to_s: args.to,
    };
    if let (Some(out), Some(t)) = (&args.csv, &args.topic) {
        let rows = csv::write(&args.path, window, t, out)?;
        eprintln!("{}: {rows} rows of {t}", out.display());
    }
    if let Some(dir) = &args.plot {
        let log = load(&args.path, window)?;
        for p in plot::plot(&log, dir)? {
            eprintln!("wrote {}", p.display());
        }
    }
    if args.json || (args.csv.is_none() && args.plot.is_none()) {
        let summary = summary::summarise_path(&args.path, window)?;
        if args.json {
            let text = serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?;
            println!("{text}");
        } else {
            print!("{}", summary::render(&summary));
        }
    }
    Ok(())
}
