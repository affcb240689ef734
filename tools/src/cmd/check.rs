//! `incise check` (being built in its issue).

use crate::Failure;

/// Arguments of `incise check`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `incise check`.
pub fn run(_args: Args) -> Result<(), Failure> {
    Err(Failure::input(anyhow::anyhow!("incise check is not built yet")))
}
