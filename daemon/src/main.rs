//! `rtmaster`: the master daemon and its tools. Each subcommand lives in its own module.

mod launch;
mod master;
mod ops;
mod sdnotify;
mod sim;
mod sweep;

use clap::{Parser, Subcommand};
use rtmaster::{inspect, logger, plot};
use rtmaster_shared::config::{Config, DEFAULT_TOML};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "rtmaster",
    version,
    about = "1 kHz real-time joint master with TDC / ST-TDC, logging every cycle to MCAP"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The daemon: the real-time master loop over iceoryx2.
    Run(master::Args),
    /// The main job: the daemon plus one joint-emulator process per joint, then a results table.
    Launch(launch::Args),
    /// The closed loop in one process against the exact leg model (no bus).
    Sim(sim::Args),
    /// `sim` over a grid of settings on every core: RMS and divergence maps (docs/robustness.md).
    Sweep(sweep::Args),
    /// Summarise, tabulate, export or plot an MCAP log (file or session folder).
    Inspect(inspect::Args),
    /// Copy every readable message of a (crashed) log into a finished, indexed MCAP file.
    Recover(inspect::RecoverArgs),
    /// Finish every crashed log under a log folder in place (what `run` does at its start).
    Salvage(inspect::salvage::SalvageArgs),
    /// Feed synthetic records through the logger (crash tests, benchmark).
    #[command(hide = true)]
    LogSelftest(logger::selftest::Args),
    /// Configuration tools (with no flag: this help, exit status 2).
    #[command(arg_required_else_help = true)]
    Config(ConfigArgs),
    /// Ask the running daemon for joint states, WKC, latency and misses.
    Status(ops::StatusArgs),
    /// Ask the running daemon to stop (joints to SAFE-OP, log finished).
    Stop(master::StatusArgs),
    /// Who is on the bus: bus index, leg, identity, AL and CiA 402 state of each joint.
    Slaves(ops::SlavesArgs),
    /// The latest cycle's process data: RxPDO and TxPDO fields, control/statusword decoded.
    Pdo(ops::PdoArgs),
    /// Acknowledge a joint's drive fault or AL error, end its hold, bring it back to OP.
    Reset(ops::ResetArgs),
    /// Hold a joint in INIT, PRE-OP or SAFE-OP (torque off), or release it back to OP.
    State(ops::StateArgs),
    /// Read the controller parameters; --set changes those safe to change at runtime.
    Gains(ops::GainsArgs),
    /// One joint's emulator, as the `joint-emulator` binary: what `launch` starts per joint.
    #[command(hide = true)]
    JointEmulator(joint_emulator::Args),
    /// A software EtherCAT segment on a network interface, one ESC per joint (docs/ethercat.md).
    #[command(hide = true)]
    EscSegment(master::ethercat_segment::SegmentArgs),
}

#[derive(Debug, clap::Args)]
struct ConfigArgs {
    /// Print the built-in default configuration (TOML).
    #[arg(long)]
    print_default: bool,
    /// Check a configuration file and report the first error (key, value, file).
    #[arg(long, value_name = "FILE")]
    check: Option<std::path::PathBuf>,
}

fn config_main(args: ConfigArgs) -> Result<(), String> {
    if args.print_default {
        print!("{DEFAULT_TOML}");
    }
    if let Some(path) = args.check {
        Config::load(&path).map_err(|e| e.to_string())?;
        println!("{}: ok", path.display());
    }
    Ok(())
}

/// For a command that only prints what it reads: a reader that closes stdout early (`inspect … |
/// head`) ends it quietly by SIGPIPE's default action, as with `cat` or `grep`, instead of a
/// "Broken pipe" panic (Rust's runtime ignores SIGPIPE, so every later print would fail).
fn end_quietly_on_closed_stdout() {
    // SAFETY: restores a signal's default disposition; no handler involved.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // Help, version and usage errors, cut to the terminal's width (issue 16).
        Err(e) => {
            let text = ops::width::wrap_help(&e.render().to_string(), ops::width::columns());
            if e.use_stderr() {
                eprint!("{text}");
            } else {
                print!("{text}");
            }
            return ExitCode::from(e.exit_code().clamp(0, 255) as u8);
        }
    };
    let result: Result<(), master::Exit> = match cli.command {
        // Prints and exits as the standalone binary does (its own error prefix).
        Command::JointEmulator(a) => return joint_emulator::main(a),
        Command::Run(a) => master::main(a),
        Command::EscSegment(a) => master::ethercat_segment::main(a).map_err(master::Exit::from),
        Command::Launch(a) => launch::main(a),
        Command::Sim(a) => sim::main(a).map_err(master::Exit::from),
        Command::Sweep(a) => sweep::main(a).map_err(master::Exit::from),
        Command::Inspect(a) => {
            end_quietly_on_closed_stdout();
            inspect::main(a).map_err(master::Exit::from)
        }
        Command::Recover(a) => {
            inspect::recover::main(a).map_err(|(code, reason)| master::Exit { code, reason })
        }
        Command::Salvage(a) => inspect::salvage::main(a).map_err(master::Exit::from),
        Command::LogSelftest(a) => logger::selftest::main(a).map_err(master::Exit::from),
        Command::Config(a) => config_main(a).map_err(master::Exit::from),
        Command::Status(a) => ops::status_main(a).map_err(master::Exit::from),
        Command::Stop(a) => master::stop_main(a).map_err(master::Exit::from),
        Command::Slaves(a) => ops::slaves_main(a).map_err(master::Exit::from),
        Command::Pdo(a) => ops::pdo_main(a).map_err(master::Exit::from),
        Command::Reset(a) => ops::reset_main(a).map_err(master::Exit::from),
        Command::State(a) => ops::state_main(a).map_err(master::Exit::from),
        Command::Gains(a) => ops::gains_main(a).map_err(master::Exit::from),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprint!("{}", ops::width::err_wrap("rtmaster: error: ", &e.reason));
            ExitCode::from(e.code)
        }
    }
}
