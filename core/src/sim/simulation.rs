//! [`Simulation`]: a scene, its pipeline and the tools that push and cut it; what it is
//! built from and what it exposes. The step itself is `step.rs`.

use std::path::PathBuf;

use glam::Vec3;
use thiserror::Error;

use crate::collision::node_path::TetEndPierce;
use crate::collision::{Aabb, Bvh, ExcludedFeatures, SweptHit};
use crate::cut::{CutHit, CutParameters, ObjectCutter};
use crate::mesh::{DeformableObject, ObjectKind};
use crate::pipeline::{Pipeline, PipelineBuildError};
use crate::scene::Scene;
use crate::sim::scene_file::{LoadedScene, Needs, ToolSpec};
use crate::sim::types::{Pose, PoseError, SimTotals, ToolForce, ToolStats};
use crate::tool::{
    ContactParameters, ForceParameters, LoopCautery, Scissors, Tool, ToolContact, ToolForceModel,
    ToolMeshError, read_tool_mesh,
};

/// Why a [`Simulation`] could not be built.
#[derive(Debug, Error)]
pub enum SimulationBuildError {
    /// The simulation's thread pool could not be started.
    #[error("cannot start the simulation thread pool: {0}")]
    Pipeline(PipelineBuildError),
    /// A tool's mesh file could not be read.
    #[error("tool {id}: {}: {error}", path.display())]
    ToolMesh {
        /// The tool's id.
        id: u32,
        /// The tool mesh file.
        path: PathBuf,
        /// What is wrong with it.
        error: ToolMeshError,
    },
    /// A tool's kind is none of scalpel, scissors, loop.
    #[error("tool {id}: unknown kind {kind:?} (expected scalpel, scissors or loop)")]
    UnknownToolKind {
        /// The tool's id.
        id: u32,
        /// The kind given.
        kind: String,
    },
}

#[derive(Debug)]
pub(crate) struct ToolRuntime {
    pub(crate) spec: ToolSpec,
    pub(crate) tool: Tool,
    /// The latest pose received (the tool moves to it at the next step).
    pub(crate) current: Option<Pose>,
    pub(crate) jaw: f32,
    /// One contact state per object.
    pub(crate) contacts: Vec<ToolContact>,
    pub(crate) allowed_angle: f32,
    pub(crate) model: ToolForceModel,
    pub(crate) force: ToolForce,
    pub(crate) stats: ToolStats,
}

/// A scene, its pipeline and its tools: the library's entry point. Set each tool's pose
/// and jaw, [`Simulation::step`], read the force models and results.
///
/// # Examples
/// ```
/// use incise_core::cut::CutParameters;
/// use incise_core::sim::{Pose, Simulation, scene_file::{LoadedScene, Needs, ToolSpec}};
/// use incise_core::dynamics::{Integrator, IntegratorParameters};
/// use incise_core::mesh::SurfaceBuilder;
/// use incise_core::scene::{Scene, procedural::sheet};
/// use glam::{Quat, Vec3};
///
/// let m = sheet(8, 8, 1.0, 1.0);
/// let mut scene = Scene::new(Integrator::SemiImplicitEuler, IntegratorParameters::with_dt(1e-3));
/// scene.add_object(SurfaceBuilder::new(m.positions, m.triangles).build().unwrap());
/// let loaded = LoadedScene {
///     scene,
///     names: vec!["sheet".into()],
///     tools: vec![ToolSpec::new("scalpel", 0.2)],
///     threads: 1,
///     needs: Needs::default(),
/// };
/// let mut sim = Simulation::new(loaded, CutParameters::default()).unwrap();
/// let pose = Pose { position: Vec3::new(0.5, 0.5, 0.5), orientation: Quat::IDENTITY };
/// sim.set_tool_pose(0, pose).unwrap();
/// sim.step().unwrap();
/// assert!(!sim.force(0).unwrap().touching);
/// ```
#[derive(Debug)]
pub struct Simulation {
    pub(crate) scene: Scene,
    pub(crate) pipeline: Pipeline,
    pub(crate) names: Vec<String>,
    pub(crate) needs: Needs,
    pub(crate) tools: Vec<ToolRuntime>,
    /// A BVH per object a tool can cut, over what its cut query tests: the triangles of
    /// a surface, the tets of a volume (none for an object no tool touches).
    pub(crate) bvhs: Vec<Option<Bvh<Aabb>>>,
    /// A BVH over the boundary triangles of each volume a tool can touch (the push
    /// query; none for surfaces, whose `bvhs` entry serves both queries).
    pub(crate) boundary_bvhs: Vec<Option<Bvh<Aabb>>>,
    /// One cutter per object, shared by every tool (one set of crack tips per mesh).
    pub(crate) cutters: Vec<Option<ObjectCutter>>,
    /// Contact parameters per object (scaled to its mean edge length).
    pub(crate) contact_params: Vec<ContactParameters>,
    pub(crate) force_params: ForceParameters,
    pub(crate) excluded: ExcludedFeatures,
    pub(crate) cut_hits: Vec<CutHit>,
    pub(crate) normals: Vec<Vec3>,
    pub(crate) tet_hits: Vec<SweptHit>,
    /// Where the cutting edges' boundaries crossed tet faces this step.
    pub(crate) tet_ends: Vec<TetEndPierce>,
    pub(crate) totals: SimTotals,
    pub(crate) dynamics_enabled: bool,
}

/// Builds the core tool a spec describes.
pub fn build_tool(spec: &ToolSpec) -> Result<Tool, SimulationBuildError> {
    Ok(match spec.kind.as_str() {
        "scalpel" => match &spec.mesh {
            Some(path) => {
                let (mesh, edges) = read_tool_mesh(path).map_err(|error| SimulationBuildError::ToolMesh {
                    id: spec.id,
                    path: path.clone(),
                    error,
                })?;
                Tool::from_mesh(mesh, edges)
            }
            None => Tool::scalpel(spec.blade_length),
        },
        "scissors" => Tool::scissors(Scissors {
            jaw_min: spec.jaw_min,
            jaw_max: spec.jaw_max,
            ..Scissors::new(spec.blade_length)
        }),
        "loop" => Tool::loop_cautery(LoopCautery {
            edges: spec.edges,
            jaw_max: spec.jaw_max,
            frequency: spec.wire_stiffness.sqrt() / std::f32::consts::TAU,
            ..LoopCautery::new(spec.loop_radius)
        }),
        other => {
            return Err(SimulationBuildError::UnknownToolKind {
                id: spec.id,
                kind: other.to_owned(),
            });
        }
    })
}

impl ToolRuntime {
    /// The runtime of the tool `spec` describes, with one contact state per object
    /// (`objects` of them), at rest with its jaw open.
    fn new(spec: ToolSpec, objects: usize) -> Result<Self, SimulationBuildError> {
        Ok(Self {
            tool: build_tool(&spec)?,
            current: None,
            jaw: spec.jaw_max,
            contacts: (0..objects).map(|_| ToolContact::new()).collect(),
            allowed_angle: spec.allowed_angle,
            model: ToolForceModel::default(),
            force: ToolForce::default(),
            stats: ToolStats::default(),
            spec,
        })
    }
}

/// One optional BVH per object.
type ObjectBvhs = Vec<Option<Bvh<Aabb>>>;

/// The query BVHs of `objects` when there is a tool (`any_tool`): per object, the cut
/// query's (over a surface's triangles or a volume's tets) and, for a volume, the push
/// query's over its boundary triangles.
fn query_bvhs(objects: &[DeformableObject], any_tool: bool) -> (ObjectBvhs, ObjectBvhs) {
    let bvhs = objects
        .iter()
        .map(|o| {
            any_tool.then(|| match o.tets() {
                Some(tets) => Bvh::build_tets(o.nodes().positions(), tets),
                None => Bvh::build_triangles(o.nodes().positions(), o.triangles()),
            })
        })
        .collect();
    let boundary_bvhs = objects
        .iter()
        .map(|o| {
            (any_tool && o.kind() == ObjectKind::Volume)
                .then(|| Bvh::build_triangles(o.nodes().positions(), o.triangles()))
        })
        .collect();
    (bvhs, boundary_bvhs)
}

impl Simulation {
    /// Builds the simulation of a loaded scene; `cut` parameterises every cutter.
    pub fn new(loaded: LoadedScene, cut: CutParameters) -> Result<Self, SimulationBuildError> {
        let pipeline = Pipeline::new(loaded.threads).map_err(SimulationBuildError::Pipeline)?;
        let objects = loaded.scene.objects();
        let contact_params: Vec<ContactParameters> =
            objects.iter().map(ContactParameters::for_object).collect();
        let mut tools = Vec::new();
        for spec in loaded.tools {
            tools.push(ToolRuntime::new(spec, objects.len())?);
        }
        let any_tool = !tools.is_empty();
        let (bvhs, boundary_bvhs) = query_bvhs(objects, any_tool);
        let cutters = objects
            .iter()
            .map(|o| any_tool.then(|| ObjectCutter::for_object(o, cut)))
            .collect();
        Ok(Self {
            scene: loaded.scene,
            pipeline,
            names: loaded.names,
            needs: loaded.needs,
            tools,
            bvhs,
            boundary_bvhs,
            cutters,
            contact_params,
            force_params: ForceParameters::default(),
            excluded: ExcludedFeatures::new(),
            cut_hits: Vec::new(),
            normals: Vec::new(),
            tet_hits: Vec::new(),
            tet_ends: Vec::new(),
            totals: SimTotals::default(),
            dynamics_enabled: true,
        })
    }

    /// Turns dynamics off (`incise cut` cuts the rest shape; default on).
    pub fn set_dynamics(&mut self, on: bool) {
        self.dynamics_enabled = on;
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }
    /// Object names.
    pub fn names(&self) -> &[String] {
        &self.names
    }
    /// Runs `f` on one of the simulation's own pool threads, so the steps it takes run
    /// their kernels there without handing each step over to the pool. A host that calls
    /// [`Self::step`] from its own thread hands each step over: rayon's injector then
    /// allocates one block per 63 steps. Inside `run`, a steady-state step (no cut)
    /// allocates nothing (`tests/tests/no_alloc_sim.rs`).
    pub fn run<R: Send>(&mut self, f: impl FnOnce(&mut Self) -> R + Send) -> R {
        let pool = std::sync::Arc::clone(self.pipeline.pool_handle());
        pool.install(|| f(self))
    }
    /// The pipeline: its stage timers, counters and which objects run on a fallback.
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }
    /// Running totals.
    pub fn totals(&self) -> &SimTotals {
        &self.totals
    }
    /// Tool ids, in scene order.
    pub fn tool_ids(&self) -> Vec<u32> {
        self.tools.iter().map(|t| t.spec.id).collect()
    }
    /// Tool specs, in scene order.
    pub fn tool_specs(&self) -> Vec<&ToolSpec> {
        self.tools.iter().map(|t| &t.spec).collect()
    }
    /// What tool `id` did so far.
    pub fn tool_stats(&self, id: u32) -> Option<&ToolStats> {
        self.tools.iter().find(|t| t.spec.id == id).map(|t| &t.stats)
    }
    /// The core tool `id` (its kind, pose and active edges).
    pub fn tool(&self, id: u32) -> Option<&Tool> {
        self.tools.iter().find(|t| t.spec.id == id).map(|t| &t.tool)
    }
    /// What the scene needs (texture, haptics).
    pub fn needs(&self) -> Needs {
        self.needs
    }
    /// The cutter of object `i` (none for an object no tool can cut): a surface cutter
    /// for a surface or layered surface, a volume cutter for a volume.
    pub fn cutter(&self, i: usize) -> Option<&ObjectCutter> {
        self.cutters.get(i).and_then(|c| c.as_ref())
    }
    /// The cut-query BVH of object `i`: over its triangles (a surface) or its tets (a
    /// volume); none for an object no tool can touch.
    pub fn bvh(&self, i: usize) -> Option<&Bvh<Aabb>> {
        self.bvhs.get(i).and_then(|b| b.as_ref())
    }
    /// The push-query BVH of volume `i`, over its boundary triangles (none for a surface,
    /// whose [`Self::bvh`] serves both queries, or an object no tool can touch).
    pub fn boundary_bvh(&self, i: usize) -> Option<&Bvh<Aabb>> {
        self.boundary_bvhs.get(i).and_then(|b| b.as_ref())
    }

    /// Sets the jaw of tool `id` (radians; scissors, loop) for the next step; a
    /// non-finite jaw is refused and counted (the tool keeps its jaw).
    pub fn set_tool_jaw(&mut self, id: u32, jaw: f32) -> Result<(), PoseError> {
        let Some(tool) = self.tools.iter_mut().find(|t| t.spec.id == id) else {
            self.totals.rejected_poses += 1;
            return Err(PoseError::UnknownTool(id));
        };
        if !jaw.is_finite() {
            self.totals.rejected_poses += 1;
            return Err(PoseError::NonFinite(id));
        }
        tool.jaw = jaw;
        Ok(())
    }

    /// Sets the pose of tool `id` for the next step. A non-finite or non-unit pose is
    /// refused and counted; the tool keeps its previous pose (frozen, not dragged).
    pub fn set_tool_pose(&mut self, id: u32, pose: Pose) -> Result<(), PoseError> {
        let r = self.validate_pose(id, pose);
        if r.is_err() {
            self.totals.rejected_poses += 1;
            return r;
        }
        let tool = self
            .tools
            .iter_mut()
            .find(|t| t.spec.id == id)
            .expect("validated");
        tool.current = Some(Pose {
            position: pose.position,
            orientation: pose.orientation.normalize(),
        });
        Ok(())
    }

    fn validate_pose(&self, id: u32, pose: Pose) -> Result<(), PoseError> {
        if !self.tools.iter().any(|t| t.spec.id == id) {
            return Err(PoseError::UnknownTool(id));
        }
        if !pose.position.is_finite() || !pose.orientation.is_finite() {
            return Err(PoseError::NonFinite(id));
        }
        let n = pose.orientation.length();
        if (n - 1.0).abs() > 1e-3 {
            return Err(PoseError::NotUnit(id, n));
        }
        Ok(())
    }

    /// Forgets the previous pose of every tool, so the next pose starts a new sweep
    /// instead of cutting across the gap (a restarted haptic process).
    pub fn reacquire_tools(&mut self) {
        for t in &mut self.tools {
            t.tool.reacquire();
        }
    }

    /// The contact state of tool `id` against object `i` (its edges' modes, held nodes
    /// and raw contact forces).
    pub fn contact(&self, id: u32, i: usize) -> Option<&ToolContact> {
        self.tools
            .iter()
            .find(|t| t.spec.id == id)
            .and_then(|t| t.contacts.get(i))
    }

    /// The current force model of tool `id`.
    pub fn force(&self, id: u32) -> Option<ToolForce> {
        self.tools.iter().find(|t| t.spec.id == id).map(|t| t.force)
    }
}
