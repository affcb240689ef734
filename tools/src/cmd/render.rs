//! `incise render` (being built in its issue).

use crate::Failure;

/// Arguments of `incise render`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `incise render`.
pub fn run(_args: Args) -> Result<(), Failure> {
    Err(Failure::input(anyhow::anyhow!("incise render is not built yet")))
}
