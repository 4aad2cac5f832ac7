//! `rtmaster inspect` and `rtmaster recover`: read (possibly crashed) MCAP logs.

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn main(_args: Args) -> Result<(), String> {
    Err("not implemented yet".into())
}
