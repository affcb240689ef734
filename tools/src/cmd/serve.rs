//! `incise serve` (being built in its issue).

use crate::Failure;

/// Arguments of `incise serve`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `incise serve`.
pub fn run(_args: Args) -> Result<(), Failure> {
    Err(Failure::input(anyhow::anyhow!("incise serve is not built yet")))
}
