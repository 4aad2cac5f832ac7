//! `rtmaster launch`: the daemon plus one joint-emulator process per joint.

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn main(_args: Args) -> Result<(), String> {
    Err("not implemented yet".into())
}
