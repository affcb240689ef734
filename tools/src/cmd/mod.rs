//! One module per subcommand.

pub mod check;
pub mod convert;
pub mod demo;
pub mod render;
pub mod tradeoff;
