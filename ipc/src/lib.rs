pub mod stroke;
pub mod wire;
pub use wire::*;
