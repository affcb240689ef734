//! What a cut run takes ([`CutRunOptions`]), what it reports while it runs
//! ([`CutRunProgress`]) and why it can fail ([`CutRunError`]).

use std::path::PathBuf;

use incise_core::dynamics::Integrator;
use incise_core::io::MeshReadError;
use incise_core::mesh::WellFormedError;
use incise_core::sim::scene_file::SceneBuildError;
use incise_core::sim::{Pose, PoseError, SimulationBuildError, SimulationStepError};
use thiserror::Error;

/// Largest block size of [`MeshSource::Block`] (6 N³ tets: 48 million at 200).
pub const MAX_BLOCK: usize = 200;

/// Largest thread count of a run's pool.
pub const MAX_THREADS: usize = 256;

/// Where the mesh to cut comes from.
#[derive(Clone, Debug)]
pub enum MeshSource {
    /// A mesh file (any format [`incise_core::io::read_mesh`] reads).
    File(PathBuf),
    /// A generated tet block of N×N×N unit cubes, 6 tets each (N in `1..=MAX_BLOCK`).
    Block(usize),
}

/// What the mesh is cut as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CutKind {
    /// A single surface.
    Surface,
    /// A surface and an inner copy, joined by springs.
    Layered,
    /// A tetrahedral volume.
    Volume,
}

impl CutKind {
    /// The kind's name in scene files and reports (`surface`, `layered`, `volume`).
    pub fn name(self) -> &'static str {
        match self {
            CutKind::Surface => "surface",
            CutKind::Layered => "layered",
            CutKind::Volume => "volume",
        }
    }
}

/// The cutting tool.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CutTool {
    /// One active edge (the default).
    #[default]
    Scalpel,
    /// Two blades closing.
    Scissors,
    /// A wire of several active edges.
    Loop,
}

impl CutTool {
    /// The tool kind's name in scene files and reports (`scalpel`, `scissors`, `loop`).
    pub fn name(self) -> &'static str {
        match self {
            CutTool::Scalpel => "scalpel",
            CutTool::Scissors => "scissors",
            CutTool::Loop => "loop",
        }
    }
}

/// One sample of a stroke: the tool's pose and jaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StrokePoint {
    /// Tool pose (position in mesh units, unit quaternion).
    pub pose: Pose,
    /// Jaw angle (radians; ignored by a scalpel).
    pub jaw: f32,
}

/// What [`super::cut_run`] cuts, with what, and how.
#[derive(Clone, Debug)]
pub struct CutRunOptions {
    /// The mesh to cut.
    pub mesh: MeshSource,
    /// What the mesh is cut as (default `None`: a volume for a tet mesh, else a surface).
    pub kind: Option<CutKind>,
    /// Tool (default scalpel; scissors and loop need a `stroke`).
    pub tool: CutTool,
    /// Integrator (default semi-implicit Euler).
    pub integrator: Integrator,
    /// Threads of the simulation's pool (default 1, at most [`MAX_THREADS`]).
    pub threads: usize,
    /// The stroke's samples, at least two (default `None`: generated from the bounding box).
    pub stroke: Option<Vec<StrokePoint>>,
    /// Time step (s; default 1e-3).
    pub dt: f32,
    /// How far the blade moves per interaction loop, in mean edge lengths (default 0.33,
    /// in `(0, 10]`).
    pub advance: f32,
    /// Blade length (mesh units; default `None`: from the bounding box).
    pub blade_length: Option<f32>,
    /// Layer thickness of a layered surface (default `None`: 2 % of the box's diagonal).
    pub layer_thickness: Option<f32>,
}

impl CutRunOptions {
    /// The defaults above, cutting `mesh`.
    pub fn new(mesh: MeshSource) -> Self {
        Self {
            mesh,
            kind: None,
            tool: CutTool::Scalpel,
            integrator: Integrator::SemiImplicitEuler,
            threads: 1,
            stroke: None,
            dt: 1e-3,
            advance: 0.33,
            blade_length: None,
            layer_thickness: None,
        }
    }
}

/// How far a cut run is, passed to its progress callback after every interaction loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CutRunProgress {
    /// Interaction loops done.
    pub done: u64,
    /// Interaction loops in the stroke.
    pub total: u64,
    /// Primitives cut permanently so far.
    pub primitives_cut: usize,
}

/// Why [`super::cut_run`] failed: bad input (every variant but the last two), or a
/// checked property of the run that does not hold ([`CutRunError::is_property`]).
#[derive(Debug, Error)]
pub enum CutRunError {
    /// The mesh file could not be read.
    #[error("{0}")]
    MeshRead(MeshReadError),
    /// The block size is outside `1..=MAX_BLOCK`.
    #[error("block size {0} must be in 1..={MAX_BLOCK}")]
    BlockSize(usize),
    /// A tet mesh was asked to be cut as a surface or a layered surface.
    #[error("{mesh}: a tetrahedral mesh cannot be cut as a surface")]
    VolumeAsSurface {
        /// The mesh file, or `block N`.
        mesh: String,
    },
    /// A triangle mesh was asked to be cut as a volume.
    #[error("{mesh}: a triangle mesh cannot be cut as a volume")]
    SurfaceAsVolume {
        /// The mesh file.
        mesh: String,
    },
    /// The thread count is outside `1..=MAX_THREADS`.
    #[error("threads {0} must be in 1..={MAX_THREADS}")]
    Threads(usize),
    /// The time step is not finite and positive.
    #[error("dt {0} must be finite and > 0")]
    Dt(f32),
    /// The advance per loop is outside `(0, 10]`.
    #[error("advance {0} must be in (0, 10]")]
    Advance(f32),
    /// Scissors and loop have no generated stroke.
    #[error(
        "tool {} needs a stroke with its jaw column (the generated stroke is a scalpel's)",
        .0.name()
    )]
    ToolNeedsStroke(CutTool),
    /// The stroke has fewer than two samples.
    #[error("a stroke needs at least two samples, got {0}")]
    StrokeTooShort(usize),
    /// A stroke sample's pose or jaw is not finite, or its quaternion not of unit length.
    #[error("stroke sample {0}: not a finite pose with a unit quaternion and a finite jaw")]
    StrokeSample(usize),
    /// The object could not be built from the mesh.
    #[error("{mesh}: cannot build a {} object: {error}", .kind.name())]
    Build {
        /// The mesh file, or `block N`.
        mesh: String,
        /// What it was to be built as.
        kind: CutKind,
        /// Why it was refused.
        error: SceneBuildError,
    },
    /// The blade length is not finite and positive.
    #[error("blade length {0} must be finite and > 0")]
    BladeLength(f32),
    /// The simulation could not be built.
    #[error("{0}")]
    Simulation(SimulationBuildError),
    /// The simulation refused a stroke pose.
    #[error("stroke pose: {0}")]
    Pose(PoseError),
    /// The simulation rejected a step (a property failure).
    #[error("the simulation rejected a step: {0}")]
    Step(SimulationStepError),
    /// The cut object is not well formed after the run (a property failure).
    #[error("the cut object is not well formed: {0}")]
    NotWellFormed(WellFormedError),
}

impl CutRunError {
    /// Whether the run itself failed a checked property (a rejected step, a malformed
    /// cut object) rather than being given bad input.
    pub fn is_property(&self) -> bool {
        matches!(self, CutRunError::Step(_) | CutRunError::NotWellFormed(_))
    }
}
