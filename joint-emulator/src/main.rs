//! `joint-emulator`: one emulated joint controller on the bus.
//!
//! It sleeps until the master's frame wakes it (event listener, `ppoll` bounded by the watchdog),
//! takes the newest frame of its leg, runs its drive's state machines, integrates its replica of the
//! leg to the next sync instant and publishes its physics state and its reply. Nothing else runs
//! on the cyclic path; the mailbox is only answered between frames.

mod bus_io;
mod drive;
mod joint;
mod replica;
mod rt;

use clap::Parser;
use rtmaster_shared::config::{Config, JOINTS_PER_LEG};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "joint-emulator",
    version,
    about = "One emulated joint: drive state machines, watchdog, encoder and a replica of its leg"
)]
pub struct Args {
    /// Joint name as in the configuration (e.g. r_knee_pitch).
    #[arg(long)]
    joint: String,
    /// Configuration file (default: the built-in one).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Service prefix (overrides bus.service_prefix).
    #[arg(long)]
    prefix: Option<String>,
}

/// Who this process is on the bus.
pub struct JointSpec {
    pub name: String,
    pub leg: usize,
    pub in_leg: usize,
    pub bus_index: usize,
}

fn run(args: Args) -> Result<(), String> {
    let mut cfg = Config::load_or_default(args.config.as_deref()).map_err(|e| e.to_string())?;
    if let Some(p) = args.prefix {
        cfg.bus.service_prefix = p;
    }
    let (leg, in_leg) = cfg.find_joint(&args.joint).ok_or_else(|| {
        let known: Vec<&str> = cfg.joint_names().collect();
        format!(
            "joint {:?} is not in the configuration (known: {})",
            args.joint,
            known.join(", ")
        )
    })?;
    let spec = JointSpec {
        name: args.joint.clone(),
        leg,
        in_leg,
        bus_index: leg * JOINTS_PER_LEG + in_leg,
    };
    rt::install_signal_handlers();
    let rt = &cfg.realtime;
    for r in rt::setup(rt.emulator_priority, rt.emulator_cpu, rt.lock_memory) {
        eprintln!(
            "joint-emulator {}: warning: real-time setting refused, carrying on: {r}",
            spec.name
        );
    }
    bus_io::serve(&cfg, &spec)
}

fn main() -> ExitCode {
    let args = Args::parse();
    let name = args.joint.clone();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("joint-emulator {name}: error: {e}");
            ExitCode::FAILURE
        }
    }
}
