//! Library side of the `incise` tool: what its subcommands share and what other crates
//! and the tool's integration tests call directly.
//!
//! - [`render`]: the headless software renderer behind `incise render`.
//! - [`scene_file`]: TOML scene files.
//! - [`journal`]: session journals and their replay.
//! - [`sim`]: the simulation every command drives, and the core process loop.

pub mod journal;
pub mod render;
pub mod scene_file;
pub mod sim;
