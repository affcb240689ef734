//! One module per subcommand.

pub mod check;
pub mod common;
pub mod convert;
pub mod cut;
pub mod demo;
pub mod render;
pub mod replay;
pub mod run;
pub mod serve;
pub mod stress;
pub mod tradeoff;
