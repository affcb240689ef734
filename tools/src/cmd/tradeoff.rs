//! `incise tradeoff` (being built in its issue).

use crate::Failure;

/// Arguments of `incise tradeoff`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `incise tradeoff`.
pub fn run(_args: Args) -> Result<(), Failure> {
    Err(Failure::input(anyhow::anyhow!(
        "incise tradeoff is not built yet"
    )))
}
