//! Library side of the `incise` tool: what its subcommands share and what other crates
//! and the tool's integration tests call directly.
//!
//! - [`render`]: the headless software renderer behind `incise render`.

pub mod render;
