//! The integrator vocabulary: which method steps an object, and its parameters.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A time-integration (or equilibrium) method for the mass-spring dynamics.
///
/// Names in scene files and on the command line are the snake_case variant names
/// (`explicit_euler`, `semi_implicit_euler`, `rk2`, `rk4`, `quasi_static`,
/// `ordered_quasi_static`, `implicit_euler_cg`, `implicit_euler_cholesky`).
///
/// # Examples
/// ```
/// use incise_core::dynamics::Integrator;
/// let i: Integrator = "implicit_euler_cg".parse().unwrap();
/// assert_eq!(i, Integrator::ImplicitEulerCg);
/// assert_eq!(i.to_string(), "implicit_euler_cg");
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Forward Euler: `x += dt v; v += dt a(x, v)` (both from the old state).
    ExplicitEuler,
    /// Symplectic Euler: `v += dt a(x, v); x += dt v` (the new velocity). The default.
    #[default]
    SemiImplicitEuler,
    /// Explicit midpoint (second-order Runge–Kutta).
    Rk2,
    /// Classical fourth-order Runge–Kutta.
    Rk4,
    /// Static equilibrium by damped Jacobi relaxation of every node, no inertia.
    QuasiStatic,
    /// Static relaxation outward from the contact nodes (breadth first over springs),
    /// stopping where displacements fall below a threshold: local work.
    OrderedQuasiStatic,
    /// Linearised backward Euler, solved matrix-free by preconditioned conjugate gradients.
    ImplicitEulerCg,
    /// Linearised backward Euler, solved by a sparse Cholesky factorization (faer) whose
    /// symbolic part is reused until the topology epoch changes.
    ImplicitEulerCholesky,
}

impl Integrator {
    /// Every integrator, in a fixed order.
    pub const ALL: [Integrator; 8] = [
        Integrator::ExplicitEuler,
        Integrator::SemiImplicitEuler,
        Integrator::Rk2,
        Integrator::Rk4,
        Integrator::QuasiStatic,
        Integrator::OrderedQuasiStatic,
        Integrator::ImplicitEulerCg,
        Integrator::ImplicitEulerCholesky,
    ];

    /// The snake_case name used by scene files and the CLI.
    pub fn name(self) -> &'static str {
        match self {
            Integrator::ExplicitEuler => "explicit_euler",
            Integrator::SemiImplicitEuler => "semi_implicit_euler",
            Integrator::Rk2 => "rk2",
            Integrator::Rk4 => "rk4",
            Integrator::QuasiStatic => "quasi_static",
            Integrator::OrderedQuasiStatic => "ordered_quasi_static",
            Integrator::ImplicitEulerCg => "implicit_euler_cg",
            Integrator::ImplicitEulerCholesky => "implicit_euler_cholesky",
        }
    }

    /// Whether the method is explicit (has a time-step stability limit).
    pub fn is_explicit(self) -> bool {
        matches!(
            self,
            Integrator::ExplicitEuler | Integrator::SemiImplicitEuler | Integrator::Rk2 | Integrator::Rk4
        )
    }

    /// Whether the method is (linearised) backward Euler.
    pub fn is_implicit(self) -> bool {
        matches!(
            self,
            Integrator::ImplicitEulerCg | Integrator::ImplicitEulerCholesky
        )
    }

    /// Whether the method ignores inertia and relaxes towards static equilibrium.
    pub fn is_quasi_static(self) -> bool {
        matches!(self, Integrator::QuasiStatic | Integrator::OrderedQuasiStatic)
    }
}

impl fmt::Display for Integrator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An integrator name that names no integrator.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
#[error(
    "unknown integrator {name:?} (expected one of: explicit_euler, semi_implicit_euler, rk2, rk4, quasi_static, ordered_quasi_static, implicit_euler_cg, implicit_euler_cholesky)"
)]
pub struct IntegratorParseError {
    /// The name given.
    pub name: String,
}

impl FromStr for Integrator {
    type Err = IntegratorParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let key = s.trim().to_ascii_lowercase().replace('-', "_");
        Integrator::ALL
            .into_iter()
            .find(|i| i.name() == key)
            .ok_or_else(|| IntegratorParseError { name: s.to_owned() })
    }
}

/// How the spring forces are summed per node (both give the same bits for any
/// thread count).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForceAccumulation {
    /// Each node walks its springs and recomputes each spring's force from its own
    /// end (every spring is evaluated twice, no scratch traffic).
    NodeGather,
    /// Spring forces are computed once into a scratch column (in parallel), then
    /// gathered per node in node→spring CSR order. The default: it measured 1.2–1.4×
    /// faster than [`Self::NodeGather`] on the 10k-, 100k- and 1M-tet blocks (see
    /// `docs/bench/history/dynamics.md`).
    #[default]
    SpringScratch,
}

/// Parameters of every integrator (unused ones are ignored by a method).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct IntegratorParameters {
    /// Time step in seconds; default 1e-3.
    pub dt: f32,
    /// Viscous drag per unit mass (1/s), a force `-drag m v` on every node; default 0.
    pub viscous_drag: f32,
    /// Relative residual at which conjugate gradients stop; default 1e-6.
    pub cg_tolerance: f32,
    /// Most conjugate-gradient iterations per step; default 500.
    pub cg_max_iterations: u32,
    /// Relaxation sweeps per quasi-static step; default 10.
    pub quasi_static_iterations: u32,
    /// Displacement below which ordered quasi-static stops spreading outward (mesh
    /// units); default 1e-6.
    pub quasi_static_threshold: f32,
    /// Relaxation factor of the quasi-static sweeps (0 < ω < 1 for Jacobi); default 0.9.
    pub quasi_static_relaxation: f32,
    /// How spring forces are summed; default [`ForceAccumulation::SpringScratch`].
    pub force_accumulation: ForceAccumulation,
}

impl Default for IntegratorParameters {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            viscous_drag: 0.0,
            cg_tolerance: 1e-6,
            cg_max_iterations: 500,
            quasi_static_iterations: 10,
            quasi_static_threshold: 1e-6,
            quasi_static_relaxation: 0.9,
            force_accumulation: ForceAccumulation::SpringScratch,
        }
    }
}

impl IntegratorParameters {
    /// Default parameters with time step `dt`.
    pub fn with_dt(dt: f32) -> Self {
        Self {
            dt,
            ..Self::default()
        }
    }

    /// The first parameter out of its domain, as `(name, value)`.
    pub fn invalid(&self) -> Option<(&'static str, f64)> {
        let p = self;
        let checks: [(&'static str, f32, bool); 5] = [
            ("dt", p.dt, p.dt > 0.0 && p.dt.is_finite()),
            (
                "viscous_drag",
                p.viscous_drag,
                p.viscous_drag >= 0.0 && p.viscous_drag.is_finite(),
            ),
            (
                "cg_tolerance",
                p.cg_tolerance,
                p.cg_tolerance > 0.0 && p.cg_tolerance.is_finite(),
            ),
            (
                "quasi_static_threshold",
                p.quasi_static_threshold,
                p.quasi_static_threshold >= 0.0 && p.quasi_static_threshold.is_finite(),
            ),
            (
                "quasi_static_relaxation",
                p.quasi_static_relaxation,
                p.quasi_static_relaxation > 0.0 && p.quasi_static_relaxation < 2.0,
            ),
        ];
        checks.into_iter().find(|c| !c.2).map(|c| (c.0, c.1 as f64))
    }
}
