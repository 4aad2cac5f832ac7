//! `rtmaster launch`: the daemon (in this process) plus one joint-emulator process per joint,
//! live progress on a terminal, a timing summary and the results at the end.

mod children;
mod json;
mod netns;

use crate::master;
use children::{Children, EmulatorProgram};
use rtmaster_shared::bus::ServiceNames;
use rtmaster_shared::record::EventKind;
use std::fmt::Write as _;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Everything `rtmaster run` takes: the daemon runs in this process.
    #[command(flatten)]
    pub run: master::Args,
    /// A joint-emulator binary (or wrapper) to run per joint, given the standalone binary's
    /// arguments (default: this executable's own `joint-emulator` subcommand).
    #[arg(long, value_name = "FILE")]
    pub emulator: Option<PathBuf>,
    /// `JOINT_NAME:CYCLE:COUNT:DELAY_US`: passed to that joint's emulator as
    /// `--inject-slow-reply CYCLE:COUNT:DELAY_US` (repeatable; docs/performance.md).
    #[arg(long, value_name = "JOINT_NAME:CYCLE:COUNT:DELAY_US", hide = true)]
    pub inject_slow_reply: Vec<String>,
    /// Print the final summary as one JSON object (stable keys: docs/live.md) instead of text.
    #[arg(long)]
    pub json: bool,
    /// `JOINT_NAME:CYCLE`: passed to that joint's emulator as `--inject-restart CYCLE`: from that
    /// bus cycle on it answers as a new process for its slot would (another instance id, drive
    /// and leg from power-on), with no gap (repeatable; docs/reliability.md).
    #[arg(long, value_name = "JOINT_NAME:CYCLE", hide = true)]
    pub inject_restart: Vec<String>,
}

/// A per-joint injection of `launch` (`flag` `JOINT_NAME:REST`, REST being `fields` whole numbers
/// separated by `:`): (joint, REST as the emulator's argument), checked against the configuration
/// so a typo fails at once rather than injecting nothing.
fn per_joint(
    flag: &str,
    usage: &str,
    fields: usize,
    given: &[String],
    joints: &[String],
) -> Result<std::collections::HashMap<String, String>, String> {
    let mut out = std::collections::HashMap::new();
    for g in given {
        let Some((joint, rest)) = g.split_once(':') else {
            return Err(format!("{flag} {g:?}: expected {usage}"));
        };
        if !joints.iter().any(|j| j == joint) {
            return Err(format!(
                "{flag} {g:?}: no joint {joint:?} (known: {})",
                joints.join(", ")
            ));
        }
        let parts: Vec<&str> = rest.split(':').collect();
        if parts.len() != fields || parts.iter().any(|p| p.parse::<u64>().is_err()) {
            return Err(format!("{flag} {g:?}: expected {usage} (whole numbers)"));
        }
        out.insert(joint.to_string(), rest.to_string());
    }
    Ok(out)
}

/// Each joint's extra emulator arguments from `launch`'s injection flags.
fn emulator_extras(
    args: &Args,
    joints: &[String],
) -> Result<std::collections::HashMap<String, Vec<String>>, String> {
    let slow = per_joint(
        "--inject-slow-reply",
        "JOINT_NAME:CYCLE:COUNT:DELAY_US",
        3,
        &args.inject_slow_reply,
        joints,
    )?;
    let restart = per_joint(
        "--inject-restart",
        "JOINT_NAME:CYCLE",
        1,
        &args.inject_restart,
        joints,
    )?;
    let mut out: std::collections::HashMap<String, Vec<String>> = Default::default();
    for (flag, m) in [("--inject-slow-reply", slow), ("--inject-restart", restart)] {
        for (j, v) in m {
            out.entry(j).or_default().extend([flag.to_string(), v]);
        }
    }
    Ok(out)
}

/// Which program runs a joint: by default this very executable with its hidden `joint-emulator`
/// subcommand (so `cargo run -p rtmaster -- launch` needs no second binary), else `--emulator FILE`
/// with the standalone binary's arguments.
fn emulator_program(given: Option<PathBuf>) -> Result<EmulatorProgram, String> {
    if let Some(exe) = given {
        return Ok(EmulatorProgram {
            exe,
            leading_args: Vec::new(),
        });
    }
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate this executable: {e}"))?;
    Ok(EmulatorProgram {
        exe,
        leading_args: vec!["joint-emulator".into()],
    })
}

/// Print the results; a closed stdout (the reader is gone) is not an error, any other failure is.
fn write_results(text: &str) -> Result<(), String> {
    let mut stdout = std::io::stdout().lock();
    match stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
    {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(format!("cannot write the results to stdout: {e}"))
        }
        _ => Ok(()),
    }
}

pub fn main(args: Args) -> Result<(), master::Exit> {
    // `--transport ethercat` makes its own veth pair (netns.rs): `bus.interface` is its end.
    let mut own_wire = args.run.clone();
    own_wire.interface = Some(netns::MASTER_IFACE.into());
    let (mut cfg, kind, clock) = own_wire.configure()?;
    let ethercat = cfg.bus.transport == rtmaster_shared::config::BusTransport::Ethercat;
    if !ethercat {
        (cfg, _, _) = args.run.configure()?;
    } else if let Some(i) = &args.run.interface {
        return Err(format!(
            "--interface {i}: launch --transport ethercat makes its own veth pair; for a wire of \
             your own, start the master with `rtmaster run --transport ethercat --interface {i}`"
        )
        .into());
    }
    let inject = args.run.inject.resolve(&cfg)?;
    let emulator = emulator_program(args.emulator.clone())?;
    let prefix = ServiceNames::from_config(&cfg).prefix;
    let joints: Vec<String> = cfg.joint_names().map(String::from).collect();
    let total = cfg.cycle_count();
    let extras = emulator_extras(&args, &joints)?;
    let mut wire = if ethercat {
        let c = args.run.config.as_deref();
        Some(netns::EthercatWire::start(
            &mut cfg, c, clock, &emulator, &extras,
        )?)
    } else {
        None
    };
    let cfg_for_watch = cfg.clone();
    let running = master::start(cfg, kind, clock, args.run.csv, inject)?;
    let board = running.board.clone();
    if let Some(w) = &wire {
        w.share_rt_lines(&board);
    }
    let start = Instant::now();
    while !board.bus_ready.load(Relaxed) && !running.is_finished() {
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut children = Children::new(board.clone());
    // Behind an EtherCAT segment the joints run already (its start-up needs them).
    if !running.is_finished() && wire.is_none() {
        for (index, j) in joints.iter().enumerate() {
            let extra = extras.get(j).cloned().unwrap_or_default();
            if let Err(e) = children.spawn(
                &emulator,
                j,
                index,
                args.run.config.as_deref(),
                &prefix,
                &extra,
            ) {
                board.stop.store(true, Relaxed);
                let _ = running.wait();
                children.stop_all();
                return Err(e.into());
            }
        }
    }
    let tty = std::io::stderr().is_terminal();
    let mut last_print = Instant::now();
    let mut startup = master::StartupWatch::new();
    while !running.is_finished() {
        std::thread::sleep(Duration::from_millis(20));
        if let Some(msg) = children.check_exits() {
            eprintln!("\rrtmaster launch: {msg}");
        }
        if let Some(msg) = wire.as_mut().and_then(netns::EthercatWire::check_exits) {
            eprintln!("\rrtmaster launch: {msg}");
        }
        if let Some(line) = startup.poll(&board, &cfg_for_watch) {
            eprintln!("\rrtmaster launch: {line}");
        }
        if tty && last_print.elapsed() > Duration::from_millis(200) {
            last_print = Instant::now();
            let kc = board.control_cycle.load(Relaxed);
            // One line that fits 80 columns, rewritten in place (issue 16).
            eprint!(
                "\r{:>5.1} s control {:>5.1}/{:.0} s WKC ok {:>6} inc {:>3} zero {:>3} miss {:>3} max {:>4.0} µs",
                start.elapsed().as_secs_f64(),
                kc as f64 * 1e-3,
                total as f64 * 1e-3,
                board.wkc_complete.load(Relaxed),
                board.wkc_incomplete.load(Relaxed),
                board.wkc_zero.load(Relaxed),
                board.missed_deadlines.load(Relaxed),
                board.latency.max_ns() as f64 / 1000.0
            );
            let _ = std::io::stderr().flush();
        }
    }
    if tty {
        eprintln!();
    }
    let summary = running.wait();
    children.stop_all();
    if let Some(w) = wire.take() {
        w.stop();
    }
    if args.json {
        let rt = board
            .emulator_rt
            .lock()
            .map(|v| v.clone())
            .unwrap_or_default();
        let exit = summary.exit();
        write_results(&format!(
            "{}\n",
            json::summary(&summary, &joints, &rt, &exit)
        ))?;
        return exit;
    }
    // The results go out in one write: a reader that closed stdout early (`launch | head -1`)
    // ends the output quietly; the exit status still says how the run went.
    let mut out = String::new();
    let _ = writeln!(out, "{}", summary.render_timing());
    if !summary.reached_control() {
        let _ = writeln!(
            out,
            "Tracking: no table, control never started (see the reason below)."
        );
    } else if summary.count(EventKind::ControllerFault) > 0 {
        // As `sim` does for divergence: numbers from a run that ended in a fault are not results.
        let _ = writeln!(
            out,
            "Tracking: no table, the run ended in a controller fault (see the events below)."
        );
    } else {
        let _ = writeln!(
            out,
            "{}",
            summary.table.render(&format!(
                "Tracking ({}, {} clock)",
                kind.as_str(),
                clock.as_str()
            ))
        );
    }
    out.push_str(&summary.render_events());
    let emulator_rt = board
        .emulator_rt
        .lock()
        .map(|v| v.clone())
        .unwrap_or_default();
    for (i, j) in joints.iter().enumerate() {
        let line = emulator_rt.get(i).filter(|l| !l.is_empty());
        let rt = line.map_or("not reported", String::as_str);
        out.push_str(&crate::ops::width::wrap(&format!("rt {j}: "), rt, 80, 4));
    }
    out.push_str(&summary.render_log());
    write_results(&out)?;
    summary.exit()
}
