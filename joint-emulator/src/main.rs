//! The standalone `joint-emulator` binary: everything is in the library (src/lib.rs).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    joint_emulator::main(joint_emulator::Args::parse())
}
