//! The core's simulation as the CLI runs it: a scene, its step pipeline, and the tools
//! that cut it, stepped from tool poses (scripted offline, or received from the haptic
//! process), with a force model per tool.
//!
//! One [`Simulation::step`] is the pipeline of DESIGN.md: tool kinematics → collision →
//! cut (re-mesh what the tool has left) → dynamics → force model. `incise cut`, `incise
//! run`, `incise serve` and `incise demo` all drive this one type, so the same stroke gives
//! the same cut whichever command runs it.

pub mod hash;
pub mod serve_loop;

use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use glam::{Quat, Vec3};
use incise_core::collision::{
    Aabb, Bvh, ExcludedFeatures, Primitives, SweptEdge, SweptHit, SweptQueryWorkspace, swept_hits,
};
use incise_core::cut::{CutCounters, CutHit, CutOutcome, CutParameters, Scalpel, SurfaceCutter};
use incise_core::mesh::ObjectKind;
use incise_core::pipeline::Pipeline;
use incise_core::scene::Scene;
use serde::Serialize;

use crate::scene_file::{LoadedScene, ToolSpec};

/// A tool's pose: origin and orientation (the scalpel's blade runs along −z, cuts along +x).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Tool origin (mesh units).
    pub position: Vec3,
    /// Unit quaternion.
    pub orientation: Quat,
}

/// Why a pose was refused (the tool keeps its previous pose).
#[derive(Clone, Debug, PartialEq)]
pub enum PoseError {
    /// No tool has this id.
    UnknownTool(u32),
    /// A coordinate or quaternion component is NaN or infinite.
    NonFinite(u32),
    /// The quaternion is not of unit length (within 1e-3).
    NotUnit(u32, f32),
}

impl std::error::Error for PoseError {}

impl std::fmt::Display for PoseError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PoseError::UnknownTool(id) => write!(f, "no tool has id {id}"),
            PoseError::NonFinite(id) => write!(f, "tool {id}: pose is not finite"),
            PoseError::NotUnit(id, n) => write!(f, "tool {id}: orientation has norm {n}, not 1"),
        }
    }
}

/// The force a user feels from one tool, as a local linear model `F(x) = F0 + K (x − x0)`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ToolForce {
    /// Force at `x0` (N).
    pub f0: [f32; 3],
    /// Stiffness, row-major 3×3 (N per mesh unit).
    pub k: [f32; 9],
    /// Linearisation point: the tool position.
    pub x0: [f32; 3],
    /// The tool touches tissue.
    pub touching: bool,
    /// The tool is cutting.
    pub cutting: bool,
}

/// Running totals of a simulation, as the reports print them.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SimTotals {
    /// Steps taken.
    pub steps: u64,
    /// Primitives re-meshed permanently.
    pub primitives_cut: usize,
    /// Permanent primitives created.
    pub primitives_created: usize,
    /// Nodes created by cuts.
    pub nodes_created: usize,
    /// Re-meshes skipped (pattern not handled; mesh untouched).
    pub skipped_cases: usize,
    /// Re-meshes whose plan failed validation (mesh untouched).
    pub failed_remeshes: usize,
    /// Poses refused (non-finite, not unit, unknown tool).
    pub rejected_poses: u64,
    /// Seconds in each stage, summed over steps.
    pub stage_seconds: StageSeconds,
}

impl SimTotals {
    /// Adds what one cutter step did (its counters before and after, and its outcome).
    fn add_cut(&mut self, before: &CutCounters, after: &CutCounters, out: &CutOutcome) {
        self.primitives_cut += after.primitives_cut - before.primitives_cut;
        self.primitives_created += after.primitives_created - before.primitives_created;
        self.nodes_created += after.nodes_created - before.nodes_created;
        self.skipped_cases += after.skipped_cases() - before.skipped_cases();
        self.failed_remeshes += out.failures.len();
    }
}

/// Per-stage time totals (seconds).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StageSeconds {
    /// Collision detection (swept active edges against primitives).
    pub collision: f64,
    /// Cutting: records and re-meshing, including the object update.
    pub cut: f64,
    /// Dynamics (force accumulation and integration).
    pub dynamics: f64,
    /// Force-model evaluation.
    pub force_model: f64,
}

#[derive(Debug)]
struct ToolRuntime {
    spec: ToolSpec,
    scalpel: Scalpel,
    previous: Option<Pose>,
    current: Option<Pose>,
    /// One cutter per object (surfaces and layered surfaces only).
    cutters: Vec<Option<SurfaceCutter>>,
    /// One query workspace per object (remembers the primitives hit last).
    queries: Vec<SweptQueryWorkspace>,
    force: ToolForce,
    contact_steps: u64,
}

/// A scene, its pipeline and its tools.
#[derive(Debug)]
pub struct Simulation {
    scene: Scene,
    pipeline: Pipeline,
    names: Vec<String>,
    tools: Vec<ToolRuntime>,
    /// A BVH per object a tool can cut (none for an object no tool touches).
    bvhs: Vec<Option<Bvh<Aabb>>>,
    excluded: ExcludedFeatures,
    hits: Vec<SweptHit>,
    cut_hits: Vec<CutHit>,
    totals: SimTotals,
    dynamics_enabled: bool,
}

/// Smoothing factor of the force model between steps (0..1; 1 = no smoothing): keeps
/// the force continuous when a primitive is re-meshed.
const FORCE_SMOOTHING: f32 = 0.2;

impl Simulation {
    /// Builds the simulation of a loaded scene; `cut` parameterises every cutter.
    pub fn new(loaded: LoadedScene, cut: CutParameters) -> anyhow::Result<Self> {
        let pipeline = Pipeline::new(loaded.threads).context("cannot start the simulation thread pool")?;
        let n = loaded.scene.objects().len();
        let mut tools = Vec::new();
        for spec in loaded.tools {
            if spec.kind != "scalpel" {
                bail!(
                    "tool {}: {} is not supported yet (scalpel only)",
                    spec.id,
                    spec.kind
                );
            }
            let cutters = loaded
                .scene
                .objects()
                .iter()
                .map(|o| (o.kind() != ObjectKind::Volume).then(|| SurfaceCutter::new(cut)))
                .collect::<Vec<_>>();
            debug_assert_eq!(cutters.len(), n);
            tools.push(ToolRuntime {
                scalpel: Scalpel {
                    length: spec.blade_length,
                },
                spec,
                previous: None,
                current: None,
                queries: (0..n).map(|_| SweptQueryWorkspace::new()).collect(),
                cutters,
                force: ToolForce::default(),
                contact_steps: 0,
            });
        }
        let bvhs = loaded
            .scene
            .objects()
            .iter()
            .map(|o| {
                (!tools.is_empty() && o.kind() != ObjectKind::Volume)
                    .then(|| Bvh::build_triangles(o.nodes().positions(), o.triangles()))
            })
            .collect();
        Ok(Self {
            scene: loaded.scene,
            pipeline,
            names: loaded.names,
            tools,
            bvhs,
            excluded: ExcludedFeatures::new(),
            hits: Vec::new(),
            cut_hits: Vec::new(),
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
    /// Running totals.
    pub fn totals(&self) -> &SimTotals {
        &self.totals
    }
    /// Tool ids, in scene order.
    pub fn tool_ids(&self) -> Vec<u32> {
        self.tools.iter().map(|t| t.spec.id).collect()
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
            t.previous = None;
        }
    }

    /// The current force model of tool `id`.
    pub fn force(&self, id: u32) -> Option<ToolForce> {
        self.tools.iter().find(|t| t.spec.id == id).map(|t| t.force)
    }

    /// One step: cut with every tool that moved, then dynamics, then the force models.
    pub fn step(&mut self) -> anyhow::Result<()> {
        for ti in 0..self.tools.len() {
            self.step_tool(ti);
        }
        if self.dynamics_enabled {
            let t = Instant::now();
            self.pipeline
                .step(&mut self.scene)
                .context("dynamics step rejected")?;
            self.totals.stage_seconds.dynamics += t.elapsed().as_secs_f64();
        }
        self.totals.steps += 1;
        Ok(())
    }

    fn step_tool(&mut self, ti: usize) {
        let tool = &mut self.tools[ti];
        let Some(cur) = tool.current else { return };
        let prev = tool.previous.unwrap_or(cur);
        tool.previous = Some(cur);
        let e0 = tool.scalpel.active_edge(prev.position, prev.orientation);
        let e1 = tool.scalpel.active_edge(cur.position, cur.orientation);
        let normal = tool
            .scalpel
            .sweep_normal((prev.position, prev.orientation), (cur.position, cur.orientation));
        let mut touching = false;
        let mut cutting = false;
        let mut collision = Duration::ZERO;
        let mut cut = Duration::ZERO;
        let sweep = SweptEdge::new(e0.0, e0.1, e1.0, e1.1);
        for (oi, cutter) in tool.cutters.iter_mut().enumerate() {
            let (Some(cutter), Some(bvh)) = (cutter, &mut self.bvhs[oi]) else {
                continue;
            };
            let obj = &mut self.scene.objects_mut()[oi];
            let t = Instant::now();
            swept_hits(
                bvh,
                obj.nodes().positions(),
                obj.triangles(),
                &self.excluded,
                &sweep,
                &mut tool.queries[oi],
                &mut self.hits,
            );
            self.cut_hits.clear();
            self.cut_hits.extend(self.hits.iter().map(CutHit::from));
            collision += t.elapsed();
            touching |= !self.cut_hits.is_empty();
            let t = Instant::now();
            let before = cutter.counters().clone();
            let out = cutter.step(obj, &self.cut_hits, normal);
            patch_bvh(bvh, obj, &out);
            cut += t.elapsed();
            cutting |= out.primitives_cut > 0 || !cutter.records().is_empty();
            self.totals.add_cut(&before, cutter.counters(), &out);
        }
        self.totals.stage_seconds.collision += collision.as_secs_f64();
        self.totals.stage_seconds.cut += cut.as_secs_f64();
        let t = Instant::now();
        // Cutting resistance: the material's breaking force against the cut motion,
        // smoothed so that re-meshing never makes it jump.
        let motion = cur.position - prev.position;
        let breaking = self
            .scene
            .objects()
            .first()
            .map_or(0.0, |o| o.material().breaking_force);
        let target = if cutting || touching {
            -motion.normalize_or_zero() * breaking
        } else {
            Vec3::ZERO
        };
        let old = Vec3::from_array(tool.force.f0);
        let f0 = if motion.length_squared() > 0.0 || target == Vec3::ZERO {
            old + (target - old) * FORCE_SMOOTHING
        } else {
            old
        };
        tool.force = ToolForce {
            f0: f0.to_array(),
            k: [0.0; 9],
            x0: cur.position.to_array(),
            touching,
            cutting,
        };
        if touching {
            tool.contact_steps += 1;
        }
        self.totals.stage_seconds.force_model += t.elapsed().as_secs_f64();
    }

    /// The tools are withdrawn: re-meshes every record still open.
    pub fn finish(&mut self) {
        for tool in &mut self.tools {
            for (oi, cutter) in tool.cutters.iter_mut().enumerate() {
                let Some(cutter) = cutter else { continue };
                let before = cutter.counters().clone();
                let obj = &mut self.scene.objects_mut()[oi];
                let out = cutter.finish(obj);
                if let Some(bvh) = &mut self.bvhs[oi] {
                    patch_bvh(bvh, obj, &out);
                }
                self.totals.add_cut(&before, cutter.counters(), &out);
            }
            tool.force = ToolForce::default();
        }
    }
}

/// Replaces the BVH leaves of every triangle a re-mesh removed, inserted or changed in
/// place, then tightens the touched paths (rebuilding if the quality degraded).
fn patch_bvh(bvh: &mut Bvh<Aabb>, obj: &incise_core::mesh::DeformableObject, out: &CutOutcome) {
    if out.removed_triangles.is_empty()
        && out.inserted_triangles.is_empty()
        && out.modified_triangles.is_empty()
    {
        return;
    }
    let tris = obj.triangles();
    let p = obj.nodes().positions();
    let mut slots: Vec<usize> = out
        .removed_triangles
        .iter()
        .chain(&out.inserted_triangles)
        .chain(&out.modified_triangles)
        .copied()
        .collect();
    slots.sort_unstable();
    slots.dedup();
    for &s in &slots {
        bvh.remove(s as u32);
    }
    for &s in &slots {
        if tris.is_alive(s) {
            bvh.insert(s as u32, tris.bounds::<Aabb>(s, p));
        }
    }
    bvh.finish_update(p, tris);
}
