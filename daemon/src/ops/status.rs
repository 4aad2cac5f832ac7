//! `rtmaster status [--json] [--watch]`: the daemon's phase, bus verdicts, timing and every
//! joint's states and counters, laid out for 80 columns.

use super::width::{clear_screen, columns, wrap};
use super::{Target, al_text, cia_text, hold_json, name, note, row};
use crate::master::client::{self, STATUS_TIMEOUT};
use rtmaster_shared::bus::{
    AL_ERROR_FLAG, AlState, ClockMode, NOT_IN_STEADY_STATE, StatusReply, read_fixed_str,
};
use serde_json::json;
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub target: Target,
    /// Print the snapshot as JSON (keys: docs/operating.md).
    #[arg(long, conflicts_with = "raw")]
    pub json: bool,
    /// Refresh until the daemon ends (Ctrl-C to leave); on a terminal, in place.
    #[arg(long)]
    pub watch: bool,
    /// Seconds between refreshes with --watch.
    #[arg(long, value_name = "S", default_value = "1", requires = "watch")]
    pub interval: f64,
    /// Old `key=value` lines (kept for scripts written against them; prefer --json).
    #[arg(long, hide = true)]
    pub raw: bool,
}

fn us(ns: u64) -> String {
    format!("{:.0}", ns as f64 / 1000.0)
}

/// The human snapshot, every line at most `width` columns (paths and settings wrap): the
/// daemon's lines, the joints' states, their counters, then each joint's real-time settings.
pub fn render(r: &StatusReply, width: usize) -> String {
    let nw = r
        .joints()
        .iter()
        .map(|j| name(j).chars().count())
        .max()
        .unwrap_or(5)
        .max(5);
    let mut s = render_daemon(r, width);
    s.push('\n');
    s += &render_states(r, nw);
    s.push('\n');
    s += &render_counters(r, nw);
    for j in r.joints() {
        let rt = read_fixed_str(&j.rt_settings);
        if !rt.is_empty() {
            s += &wrap(&format!("rt {}: ", name(j)), rt, width, 4);
        }
    }
    s
}

/// Phase, clock, bus verdicts, timing, page faults, the log file and the RT settings.
fn render_daemon(r: &StatusReply, width: usize) -> String {
    let mut s = format!(
        "rtmaster pid {}, session {:016x}: {}\n",
        r.pid,
        r.master_id,
        r.phase_str()
    );
    s += &wrap(
        "",
        &format!(
            "{} clock, {}, period {} µs; cycle {}, control cycle {} of {}",
            ClockMode::from_u8(r.clock).as_str(),
            r.controller_str(),
            r.period_ns / 1000,
            r.cycle,
            r.control_cycle,
            r.control_cycles_planned
        ),
        width,
        2,
    );
    s += &wrap(
        "",
        &format!(
            "WKC complete {} incomplete {} zero {}; missed deadlines {}; log drops {}",
            r.wkc_complete, r.wkc_incomplete, r.wkc_zero, r.missed_deadlines, r.log_drops
        ),
        width,
        2,
    );
    s += &format!(
        "wake latency p50 {} / p99 {} / max {} µs\n",
        us(r.latency_p50_ns),
        us(r.latency_p99_ns),
        us(r.latency_max_ns)
    );
    s += &format!(
        "round trip   p50 {} / p99 {} / max {} µs\n",
        us(r.round_trip_p50_ns),
        us(r.round_trip_p99_ns),
        us(r.round_trip_max_ns)
    );
    s += &if r.rt_page_faults_minor == NOT_IN_STEADY_STATE {
        "page faults of the RT thread: not in the steady-state loop yet\n".to_string()
    } else {
        format!(
            "page faults of the RT thread in the steady-state loop: {} minor / {} major\n",
            r.rt_page_faults_minor, r.rt_page_faults_major
        )
    };
    if r.on_drive_fault == 1 {
        s += "drive faults are held until `rtmaster reset JOINT` (bus.on_drive_fault)\n";
    }
    s += &wrap("log: ", read_fixed_str(&r.log_path), width, 5);
    s += &wrap("rt: ", read_fixed_str(&r.rt_settings), width, 4);
    s
}

/// One row a joint: AL and CiA 402 states, AL status and error codes (`-` until it answered), a
/// note; `nw` is the joint column's width.
fn render_states(r: &StatusReply, nw: usize) -> String {
    let mut s = row(&[
        ("joint", nw, false),
        ("AL", 11, false),
        ("CiA 402", 22, false),
        ("AL code", 7, false),
        ("error", 6, false),
        ("note", 0, false),
    ]);
    for j in r.joints() {
        let seen = j.seen != 0;
        let code = |c: u16| {
            if seen {
                format!("0x{c:04X}")
            } else {
                "-".into()
            }
        };
        s += &row(&[
            (name(j), nw, false),
            (&al_text(j), 11, false),
            (cia_text(j), 22, false),
            (&code(j.al_status_code), 7, false),
            (&code(j.error_code), 6, false),
            (&note(j), 0, false),
        ]);
    }
    s
}

/// One row a joint: misses, losses, recoveries and rejected frames.
fn render_counters(r: &StatusReply, nw: usize) -> String {
    let mut s = row(&[
        ("joint", nw, false),
        ("misses now", 10, true),
        ("misses", 9, true),
        ("lost", 6, true),
        ("recovered", 9, true),
        ("rejected", 9, true),
    ]);
    for j in r.joints() {
        s += &row(&[
            (name(j), nw, false),
            (&j.consecutive_misses.to_string(), 10, true),
            (&j.misses_total.to_string(), 9, true),
            (&j.lost_events.to_string(), 6, true),
            (&j.recoveries.to_string(), 9, true),
            (&j.rejected_frames.to_string(), 9, true),
        ]);
    }
    s
}

/// `status --json`: stable keys, documented in docs/operating.md.
pub fn to_json(r: &StatusReply) -> serde_json::Value {
    let faults = if r.rt_page_faults_minor == NOT_IN_STEADY_STATE {
        serde_json::Value::Null
    } else {
        json!({"minor": r.rt_page_faults_minor, "major": r.rt_page_faults_major})
    };
    let joints: Vec<serde_json::Value> = r
        .joints()
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let seen = j.seen != 0;
            let when_seen = |v: serde_json::Value| if seen { v } else { serde_json::Value::Null };
            json!({
                "name": name(j),
                "bus_index": i,
                "leg": read_fixed_str(&j.leg_name),
                "seen": seen,
                "lost": j.lost != 0,
                "al_state": when_seen(AlState::from_u8(j.al_state).map(|a| a.as_str()).into()),
                "al_error": j.al_state & AL_ERROR_FLAG != 0,
                "al_status_code": j.al_status_code,
                "cia402_state": when_seen(super::cia_text(j).into()),
                "statusword": j.statusword,
                "error_code": j.error_code,
                "hold": hold_json(j),
                "hold_al_state": if j.hold == 0 {
                    serde_json::Value::Null
                } else {
                    AlState::from_u8(j.hold_al_state).map(|a| a.as_str()).into()
                },
                "identity_check": identity_check(j.identity_state),
                "consecutive_misses": j.consecutive_misses,
                "misses_total": j.misses_total,
                "lost_events": j.lost_events,
                "recoveries": j.recoveries,
                "rejected_frames": j.rejected_frames,
                "position_counts": j.position_actual_inc,
                "rt_settings": read_fixed_str(&j.rt_settings),
            })
        })
        .collect();
    json!({
        "pid": r.pid,
        "session": format!("{:016x}", r.master_id),
        "phase": r.phase_str(),
        "clock": ClockMode::from_u8(r.clock).as_str(),
        "controller": r.controller_str(),
        "period_ns": r.period_ns,
        "cycle": r.cycle,
        "control_cycle": r.control_cycle,
        "control_cycles_planned": r.control_cycles_planned,
        "wkc": {"complete": r.wkc_complete, "incomplete": r.wkc_incomplete, "zero": r.wkc_zero},
        "missed_deadlines": r.missed_deadlines,
        "log_drops": r.log_drops,
        "wake_latency_ns": {"p50": r.latency_p50_ns, "p99": r.latency_p99_ns, "max": r.latency_max_ns},
        "round_trip_ns": {
            "p50": r.round_trip_p50_ns, "p99": r.round_trip_p99_ns, "max": r.round_trip_max_ns
        },
        "rt_page_faults": faults,
        "on_drive_fault": if r.on_drive_fault == 1 { "hold" } else { "acknowledge" },
        "log_path": read_fixed_str(&r.log_path),
        "rt_settings": read_fixed_str(&r.rt_settings),
        "joints": joints,
    })
}

pub fn identity_check(state: u8) -> &'static str {
    use crate::master::board::identity;
    match state {
        identity::OK => "ok",
        identity::MISMATCH => "mismatch",
        identity::REQUESTED => "requested",
        _ => "not done",
    }
}

/// The old `--raw` lines (tests and scripts read them; unchanged).
fn render_raw(r: &StatusReply) -> String {
    let faults = |v: u64| {
        if v == NOT_IN_STEADY_STATE {
            "na".to_string()
        } else {
            v.to_string()
        }
    };
    let mut s = format!(
        "pid={} phase={} cycle={} wkc_complete={} wkc_incomplete={} wkc_zero={} missed={} page_faults_minor={} page_faults_major={}\n",
        r.pid,
        r.phase_str(),
        r.cycle,
        r.wkc_complete,
        r.wkc_incomplete,
        r.wkc_zero,
        r.missed_deadlines,
        faults(r.rt_page_faults_minor),
        faults(r.rt_page_faults_major)
    );
    s += &format!("rt={}\n", read_fixed_str(&r.rt_settings));
    for j in r.joints() {
        s += &format!(
            "joint={} al=0x{:02X} cia={} lost={} lost_events={} recoveries={} misses={} seen={}\n",
            name(j),
            j.al_state,
            j.cia402_state,
            j.lost,
            j.lost_events,
            j.recoveries,
            j.misses_total,
            j.seen
        );
    }
    for j in r.joints() {
        s += &format!("joint_rt={} {}\n", name(j), read_fixed_str(&j.rt_settings));
    }
    s
}

fn print_once(args: &StatusArgs, r: &StatusReply) {
    if args.json {
        println!("{}", to_json(r));
    } else if args.raw {
        print!("{}", render_raw(r));
    } else {
        print!("{}", render(r, columns()));
    }
}

pub fn status_main(args: StatusArgs) -> Result<(), String> {
    let names = args.target.names()?;
    if !args.watch {
        let r = client::status(&names, STATUS_TIMEOUT)?;
        print_once(&args, &r);
        return Ok(());
    }
    if !(args.interval > 0.0 && args.interval.is_finite()) {
        return Err(format!(
            "--interval {}: must be a positive number of seconds",
            args.interval
        ));
    }
    watch(&names, Duration::from_secs_f64(args.interval), |r| {
        if args.json {
            println!("{}", to_json(r));
        } else {
            print!("{}", clear_screen());
            print!("{}", render(r, columns()));
            println!(
                "(every {} s until the daemon ends; Ctrl-C leaves)",
                args.interval
            );
        }
    })
}

/// Ask every `every` and hand each snapshot to `show`, until the daemon has gone (after it
/// answered at least once: success) or never answered (an error).
pub fn watch(
    names: &rtmaster_shared::bus::ServiceNames,
    every: Duration,
    mut show: impl FnMut(&StatusReply),
) -> Result<(), String> {
    use std::io::Write;
    let mut seen = false;
    loop {
        match client::status(names, STATUS_TIMEOUT) {
            Ok(r) => {
                seen = true;
                show(&r);
                if std::io::stdout().flush().is_err() {
                    // stdout closed (a pager quit): nothing more to show.
                    return Ok(());
                }
                if r.phase == crate::master::board::phase::FINISHED {
                    eprintln!(
                        "rtmaster: the daemon on prefix {:?} has finished",
                        names.prefix
                    );
                    return Ok(());
                }
            }
            Err(e) if seen => {
                eprintln!(
                    "rtmaster: the daemon on prefix {:?} is gone ({e})",
                    names.prefix
                );
                return Ok(());
            }
            Err(e) => return Err(e),
        }
        std::thread::sleep(every);
    }
}
