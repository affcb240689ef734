//! `incise demo` (being built in its issue).

use crate::Failure;

/// Arguments of `incise demo`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `incise demo`.
pub fn run(_args: Args) -> Result<(), Failure> {
    Err(Failure::input(anyhow::anyhow!("incise demo is not built yet")))
}
