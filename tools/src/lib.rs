//! Library side of the `incise` tool: what its subcommands share and what the tool's
//! integration tests call directly. The simulation itself is core's
//! [`incise_core::sim::Simulation`]; this crate holds only its front ends.
//!
//! - [`render`]: the headless software renderer behind `incise render`.
//! - [`journal`]: session journals and their replay.
//! - [`serve_loop`]: the core process's loop over iceoryx2 (`incise serve`, `incise demo`).

pub mod journal;
pub mod render;
pub mod serve_loop;
