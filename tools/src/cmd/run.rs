//! `incise run` (being built in its issue).

use crate::Failure;

/// Arguments of `incise run`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `incise run`.
pub fn run(_args: Args) -> Result<(), Failure> {
    Err(Failure::input(anyhow::anyhow!("incise run is not built yet")))
}
