//! The scaling run's options and its error: what [`scaling`](super::scaling) measures, and
//! why it refused or failed.

use std::path::PathBuf;

use incise_core::dynamics::{DynamicsError, Integrator};
use incise_core::io::MeshReadError;
use incise_core::mesh::MeshBuildError;
use incise_core::pipeline::PipelineBuildError;
use thiserror::Error;

use super::cut_options::MAX_THREADS;

/// Largest block size N of [`ScalingOptions::sizes`].
pub const MAX_SCALING_BLOCK: usize = 120;

/// What [`scaling`] measures.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalingOptions {
    /// A tet mesh to measure instead of the blocks (default `None`).
    pub mesh: Option<PathBuf>,
    /// Block sizes N, 6 N³ tets each (default 12, 26, 40, 55, 70; each in
    /// `1..=MAX_SCALING_BLOCK`).
    pub sizes: Vec<usize>,
    /// Thread counts (default 1, 2; each in `1..=MAX_THREADS`).
    pub thread_counts: Vec<usize>,
    /// Timed steps per mesh and thread count (default 10, in `1..=100000`).
    pub steps: usize,
    /// Length of each triad array (f32 entries; default 2^24, in `2^16..=2^30`).
    pub triad_len: usize,
    /// Integrator (default semi-implicit Euler).
    pub integrator: Integrator,
    /// Time step (s; default 1e-3).
    pub dt: f32,
}

impl Default for ScalingOptions {
    fn default() -> Self {
        Self {
            mesh: None,
            sizes: vec![12, 26, 40, 55, 70],
            thread_counts: vec![1, 2],
            steps: 10,
            triad_len: 16 << 20,
            integrator: Integrator::SemiImplicitEuler,
            dt: 1e-3,
        }
    }
}

impl ScalingOptions {
    /// Checks the options as [`scaling`] does before it measures anything.
    pub fn check(&self) -> Result<(), ScalingRunError> {
        if self.sizes.is_empty() {
            return Err(ScalingRunError::NoSizes);
        }
        if let Some(&n) = self
            .sizes
            .iter()
            .find(|&&n| !(1..=MAX_SCALING_BLOCK).contains(&n))
        {
            return Err(ScalingRunError::Size(n));
        }
        if self.thread_counts.is_empty() {
            return Err(ScalingRunError::NoThreadCounts);
        }
        if let Some(&t) = self
            .thread_counts
            .iter()
            .find(|&&t| !(1..=MAX_THREADS).contains(&t))
        {
            return Err(ScalingRunError::ThreadCount(t));
        }
        if !(1..=100_000).contains(&self.steps) {
            return Err(ScalingRunError::Steps(self.steps));
        }
        if !(1 << 16..=1 << 30).contains(&self.triad_len) {
            return Err(ScalingRunError::TriadLen(self.triad_len));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(ScalingRunError::Dt(self.dt));
        }
        Ok(())
    }
}

/// Why [`scaling`] failed: bad input (every variant but the last), or a rejected step.
#[derive(Debug, Error)]
pub enum ScalingRunError {
    /// No block size was given.
    #[error("sizes: give at least one block size")]
    NoSizes,
    /// A block size is outside `1..=MAX_SCALING_BLOCK`.
    #[error("sizes: each N must be in 1..={MAX_SCALING_BLOCK}, got {0}")]
    Size(usize),
    /// No thread count was given.
    #[error("thread counts: give at least one")]
    NoThreadCounts,
    /// A thread count is outside `1..=MAX_THREADS`.
    #[error("thread counts: each must be in 1..={MAX_THREADS}, got {0}")]
    ThreadCount(usize),
    /// The timed step count is outside `1..=100000`.
    #[error("steps {0} must be in 1..=100000")]
    Steps(usize),
    /// The triad length is outside `2^16..=2^30`.
    #[error("triad length {0} must be in 2^16..=2^30")]
    TriadLen(usize),
    /// The time step is not finite and positive.
    #[error("dt {0} must be finite and > 0")]
    Dt(f32),
    /// The mesh file could not be read.
    #[error("{0}")]
    MeshRead(MeshReadError),
    /// The mesh file holds triangles, not tets.
    #[error("{}: the scaling run needs a tetrahedral mesh", .0.display())]
    NotAVolume(PathBuf),
    /// The mesh file's tets do not make a valid volume.
    #[error("{}: not a valid volume: {error}", path.display())]
    Build {
        /// The mesh file.
        path: PathBuf,
        /// Why the volume was refused.
        error: MeshBuildError,
    },
    /// A pipeline with this many threads could not be started.
    #[error("cannot start the thread pool: {0}")]
    Pipeline(PipelineBuildError),
    /// The dynamics rejected a step (a property failure).
    #[error("the dynamics rejected a step: {0}")]
    Step(DynamicsError),
}

impl ScalingRunError {
    /// Whether the run itself failed (a rejected step) rather than being given bad input.
    pub fn is_property(&self) -> bool {
        matches!(self, ScalingRunError::Step(_))
    }
}
