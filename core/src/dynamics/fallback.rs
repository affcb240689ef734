//! A scene's fallback for an object whose dynamics step was rejected (see
//! [`crate::pipeline`] for how the pipeline applies it).

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

use crate::dynamics::Integrator;

/// A scene's fallback for an object whose step was rejected (non-finite state, solver
/// failure); default [`Fallback::None`] (a scene file's default is
/// [`Fallback::RECOMMENDED`]).
///
/// Parsed from `"none"`, `"substeps:N"` (2 ≤ N ≤ 1024) or an integrator name.
///
/// # Examples
/// ```
/// use incise_core::dynamics::Integrator;
/// use incise_core::dynamics::Fallback;
/// assert_eq!("substeps:8".parse::<Fallback>().unwrap(), Fallback::Substeps(8));
/// assert_eq!("implicit_euler_cg".parse::<Fallback>().unwrap(), Fallback::Integrator(Integrator::ImplicitEulerCg));
/// assert!("substeps:1".parse::<Fallback>().is_err());
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Fallback {
    /// No fallback: the step's error ends the step (the objects are left as they were).
    #[default]
    None,
    /// From the rejected step on, that object takes `n` substeps of `dt / n` with the
    /// scene's integrator.
    Substeps(u32),
    /// From the rejected step on, that object is stepped with this integrator.
    Integrator(Integrator),
}

impl Fallback {
    /// Implicit Euler by conjugate gradients: stable at any stiffness and time step, so
    /// the instability that rejected the step cannot come back.
    pub const RECOMMENDED: Fallback = Fallback::Integrator(Integrator::ImplicitEulerCg);
}

/// Largest substep count a fallback may ask for.
pub const MAX_SUBSTEPS: u32 = 1024;

/// Why a fallback name was refused.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
#[error(
    "unknown fallback {name:?} (expected none, substeps:N with 2 <= N <= {MAX_SUBSTEPS}, or an integrator name)"
)]
pub struct FallbackParseError {
    /// The name given.
    pub name: String,
}

impl FromStr for Fallback {
    type Err = FallbackParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || FallbackParseError { name: s.to_owned() };
        let key = s.trim().to_ascii_lowercase();
        if key == "none" {
            return Ok(Fallback::None);
        }
        if let Some(n) = key.strip_prefix("substeps:") {
            let n: u32 = n.trim().parse().map_err(|_| err())?;
            return if (2..=MAX_SUBSTEPS).contains(&n) {
                Ok(Fallback::Substeps(n))
            } else {
                Err(err())
            };
        }
        key.parse().map(Fallback::Integrator).map_err(|_| err())
    }
}

impl fmt::Display for Fallback {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fallback::None => f.write_str("none"),
            Fallback::Substeps(n) => write!(f, "substeps:{n}"),
            Fallback::Integrator(i) => f.write_str(i.name()),
        }
    }
}
