//! `rtmaster run`: the real-time master daemon.

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn main(_args: Args) -> Result<(), String> {
    Err("not implemented yet".into())
}
