//! `rtmaster sim`: the closed loop in one process against the exact model.

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn main(_args: Args) -> Result<(), String> {
    Err("not implemented yet".into())
}
