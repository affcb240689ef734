//! `incise convert` (being built in its issue).

use crate::Failure;

/// Arguments of `incise convert`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `incise convert`.
pub fn run(_args: Args) -> Result<(), Failure> {
    Err(Failure::input(anyhow::anyhow!("incise convert is not built yet")))
}
