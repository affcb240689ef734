//! `incise cut` (being built in its issue).

use crate::Failure;

/// Arguments of `incise cut`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `incise cut`.
pub fn run(_args: Args) -> Result<(), Failure> {
    Err(Failure::input(anyhow::anyhow!("incise cut is not built yet")))
}
