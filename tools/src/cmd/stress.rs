//! `incise stress` (being built in its issue).

use crate::Failure;

/// Arguments of `incise stress`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `incise stress`.
pub fn run(_args: Args) -> Result<(), Failure> {
    Err(Failure::input(anyhow::anyhow!("incise stress is not built yet")))
}
