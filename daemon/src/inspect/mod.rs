//! `rtmaster inspect` and `rtmaster recover`: read (possibly crashed) MCAP logs.
//!
//! Everything goes through the linear reader in [`read`], which needs no footer, so a file left
//! by a killed process is summarised like a finished one (and flagged incomplete).
//!
//! `--json` keys (stable): `files[] {path, complete, messages, error}`, `complete`, `metadata`,
//! `duration_s`, `cycles_logged`, `first_cycle`, `last_cycle`, `cycles_missing`, `gaps`,
//! `messages_per_topic`, `log_drops_total`, `wkc_complete`, `wkc_incomplete`, `wkc_zero`,
//! `wkc_steady {from_cycle, complete, incomplete, zero, complete_pct, startup {cycles, zero,
//! incomplete, complete}}` (start-up counted apart, [`wkc`]), `missed_deadlines_total`,
//! `wake_latency_us`/`compute_us`/`round_trip_us`
//! `{p50, p99, p99_9, max}`, `events[] {time_s, cycle, level, kind, text}`, `decode_errors`,
//! `tracking {cycles, duration_s, joints[] {joint, rms_error_mdeg, rms_error_transient_mdeg,
//! rms_velocity_error_deg_s, gain_at_0_5_s_kgm2, gain_end_kgm2, peak_error_mdeg,
//! peak_error_time_s}}`, `window_s {from_s, to_s}` (null without `--from`/`--to`; the topic
//! counts are always of the whole log).
//!
//! On a log root (a folder of session folders) `inspect` lists the sessions instead: see
//! [`sessions`]. A window that is NaN, reversed or holds no cycle is an error (exit status 1).

pub mod csv;
pub mod load;
pub mod plot;
pub mod read;
pub mod records;
pub mod recover;
pub mod salvage;
pub mod sessions;
pub mod summary;
pub mod wkc;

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
    /// Write decoded messages as CSV to FILE: by default the control trace in `sim --csv`'s
    /// layout (`--topic trace`), or one logged topic's fields with --topic.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Topic for --csv: `trace` (the default) or a logged topic, e.g.
    /// /rtmaster/controller_state.
    #[arg(long, requires = "csv")]
    pub topic: Option<String>,
    /// Write PNG plots into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Only messages at or after this time, s since the run's start.
    #[arg(long, allow_negative_numbers = true)]
    pub from: Option<f64>,
    /// Only messages at or before this time, s since the run's start.
    #[arg(long, allow_negative_numbers = true)]
    pub to: Option<f64>,
}

/// The window of `--from`/`--to`, or what is wrong with it.
pub fn window(from_s: Option<f64>, to_s: Option<f64>) -> Result<Window, String> {
    for (flag, v) in [("--from", from_s), ("--to", to_s)] {
        if let Some(v) = v
            && !v.is_finite()
        {
            return Err(format!(
                "{flag} {v}: not a time; give seconds since the run's start, e.g. {flag} 1.5"
            ));
        }
    }
    if let (Some(f), Some(t)) = (from_s, to_s)
        && f > t
    {
        return Err(format!(
            "--from {f} is after --to {t}: the window would be empty (times are s since the run's start)"
        ));
    }
    Ok(Window { from_s, to_s })
}

/// Cycle-timing messages (one per logged cycle) inside `w`.
fn cycles_in(path: &std::path::Path, w: Window) -> Result<u64, String> {
    let mut n = 0;
    let topics = [rtmaster_shared::cdr::schema::topic::CYCLE_TIMING];
    load::scan(path, w, Some(&topics), |_, _| n += 1)?;
    Ok(n)
}

/// The error for a window that holds no cycle, with the span the log does cover.
fn empty_window(path: &std::path::Path, w: Window) -> String {
    let mut span: Option<(f64, f64)> = None;
    let covered = load::scan(
        path,
        Window::default(),
        Some(&[rtmaster_shared::cdr::schema::topic::CYCLE_TIMING]),
        |info, m| {
            if let Msg::CycleTiming(t) = m {
                let s = info.time_s(t.stamp_ns);
                span = Some(span.map_or((s, s), |(a, b)| (a.min(s), b.max(s))));
            }
        },
    )
    .ok()
    .and(span)
    .map_or("the log has no cycles at all".to_string(), |(a, b)| {
        format!("the log's cycles span {a:.3} .. {b:.3} s")
    });
    let flags: Vec<String> = [("--from", w.from_s), ("--to", w.to_s)]
        .iter()
        .filter_map(|(flag, v)| v.map(|v| format!("{flag} {v}")))
        .collect();
    format!(
        "{}: no cycle in the window {}; {covered}",
        path.display(),
        flags.join(" ")
    )
}

pub fn main(args: Args) -> Result<(), String> {
    let window = window(args.from, args.to)?;
    let windowed = window.from_s.is_some() || window.to_s.is_some();
    if sessions::is_log_root(&args.path) {
        if args.csv.is_some() || args.plot.is_some() || windowed {
            return Err(format!(
                "{} is a folder of sessions: --csv, --plot, --from and --to need one session \
                 (`rtmaster inspect {}` lists them)",
                args.path.display(),
                args.path.display()
            ));
        }
        let list = sessions::list(&args.path)?;
        if args.json {
            let text = serde_json::to_string_pretty(&list).map_err(|e| e.to_string())?;
            println!("{text}");
        } else {
            print!(
                "{}",
                crate::width::fit_to_terminal(&sessions::render(&args.path, &list))
            );
        }
        return Ok(());
    }
    if let Some(out) = &args.csv {
        // One CSV layout by default: the trace `sim --csv` and `run --csv` write.
        let t = args.topic.as_deref().unwrap_or("trace");
        let rows = csv::write(&args.path, window, t, out)?;
        // A topic may rightly have no message in a window (no event); a window without a
        // single cycle is a wrong window.
        if rows == 0 && windowed && cycles_in(&args.path, window)? == 0 {
            return Err(empty_window(&args.path, window));
        }
        eprintln!("{}: {rows} rows of {t}", out.display());
    }
    if let Some(dir) = &args.plot {
        let log = load(&args.path, window)?;
        if log.controller.is_empty() && windowed {
            return Err(empty_window(&args.path, window));
        }
        for p in plot::plot(&log, dir)? {
            eprintln!("wrote {}", p.display());
        }
    }
    if args.json || (args.csv.is_none() && args.plot.is_none()) {
        let summary = summary::summarise_path(&args.path, window)?;
        if summary.cycles_logged == 0 && windowed {
            return Err(empty_window(&args.path, window));
        }
        if args.json {
            let text = serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?;
            println!("{text}");
        } else {
            print!(
                "{}",
                crate::width::fit_to_terminal(&summary::render(&summary))
            );
        }
    }
    Ok(())
}
