//! The core's simulation as the CLI runs it: a scene, its step pipeline, and the tools
//! that push and cut it, stepped from tool poses (scripted offline, or received from the
//! haptic process), with a force model per tool.
//!
//! One [`Simulation::step`] is the pipeline of DESIGN.md: tool kinematics (each
//! [`incise_core::tool::Tool`] moves to its latest pose and jaw; a loop steps its wire) →
//! BVH refit and swept queries per active edge → push or cut per edge
//! ([`incise_core::tool::ToolContact`]; one cutter per object takes the hits of every
//! tool) → re-mesh what the tools have left and patch the BVH → dynamics → the force
//! model per tool (the average of its contact forces and K).
//!
//! Every kind of object is cut and pushed. A surface or layered surface has one BVH over
//! its triangles (cut and push queries) and a [`incise_core::cut::SurfaceCutter`]; a
//! volume has a BVH over its tets (the cut query, skipping the volume cutter's excluded
//! features; an edge embedded in the tissue also pushes the tet edges it sweeps), a
//! second BVH over its boundary triangles (the push query; rebuilt when a cut changes
//! the boundary) and a [`incise_core::cut::VolumeCutter`], both cutters
//! behind [`ObjectCutter`]. `incise cut`, `incise run`,
//! `incise serve` and `incise demo` all drive this one type. Tools come from the scene's
//! `[[tools]]` ([`build_tool`]); see `docs/tools.md`.

pub mod hash;
pub mod serve_loop;

use std::time::Instant;

use anyhow::{Context, bail};
use glam::{Mat3, Quat, Vec3};
use incise_core::collision::{Aabb, Bvh, ExcludedFeatures, SweptHit};
use incise_core::cut::{CutCounters, CutHit, CutOutcome, CutParameters, ObjectCutter};
use incise_core::dynamics::Integrator;
use incise_core::mesh::ObjectKind;
use incise_core::pipeline::Pipeline;
use incise_core::scene::Scene;
use incise_core::tool::{
    ContactParameters, ForceParameters, LoopCautery, Scissors, Tool, ToolContact, ToolForceModel, ToolPose,
    read_tool_mesh,
};
use serde::Serialize;

use crate::scene_file::{LoadedScene, Needs, ToolSpec};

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
    /// Largest |F| the model may give anywhere (N): the larger of the scene's largest
    /// breaking force (no contact force exceeds its material's: the tissue cuts first) and
    /// |F0|. The haptic loop clamps `F0 + K (x − x0)` to it, so a stale model extrapolated
    /// along the tool's motion never renders more than the tissue can resist.
    pub max_force: f32,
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
    /// Collision detection (swept active edges against primitives, the pushes, and the
    /// BVH refits before them).
    pub collision: f64,
    /// The part of `collision` spent refitting BVHs to the moved nodes before the
    /// queries (every step with dynamics on).
    pub refit: f64,
    /// Cutting: records and re-meshing, including the object update.
    pub cut: f64,
    /// Dynamics (force accumulation and integration).
    pub dynamics: f64,
    /// Force-model evaluation.
    pub force_model: f64,
}

/// What one tool did over a run (per tool, its own).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ToolStats {
    /// Steps with some active edge in contact.
    pub contact_steps: u64,
    /// Steps with some active edge cutting.
    pub cut_steps: u64,
    /// Steps with some active edge pushing (and none cutting).
    pub push_steps: u64,
    /// Hits handed to the cutters.
    pub cut_hits: u64,
    /// Node displacements applied by pushes.
    pub displaced: u64,
    /// Largest magnitude of the force model's F0 (N).
    pub max_force: f32,
    /// Largest change of F0 between two steps (N).
    pub max_force_jump: f32,
}

#[derive(Debug)]
struct ToolRuntime {
    spec: ToolSpec,
    tool: Tool,
    /// The latest pose received (the tool moves to it at the next step).
    current: Option<Pose>,
    jaw: f32,
    /// One contact state per object.
    contacts: Vec<ToolContact>,
    allowed_angle: f32,
    model: ToolForceModel,
    force: ToolForce,
    stats: ToolStats,
}

/// A scene, its pipeline and its tools.
#[derive(Debug)]
pub struct Simulation {
    scene: Scene,
    pipeline: Pipeline,
    names: Vec<String>,
    needs: Needs,
    tools: Vec<ToolRuntime>,
    /// A BVH per object a tool can cut, over what its cut query tests: the triangles of
    /// a surface, the tets of a volume (none for an object no tool touches).
    bvhs: Vec<Option<Bvh<Aabb>>>,
    /// A BVH over the boundary triangles of each volume a tool can touch (the push
    /// query; none for surfaces, whose `bvhs` entry serves both queries).
    boundary_bvhs: Vec<Option<Bvh<Aabb>>>,
    /// One cutter per object, shared by every tool (one set of crack tips per mesh).
    cutters: Vec<Option<ObjectCutter>>,
    /// Contact parameters per object (scaled to its mean edge length).
    contact_params: Vec<ContactParameters>,
    force_params: ForceParameters,
    excluded: ExcludedFeatures,
    cut_hits: Vec<CutHit>,
    normals: Vec<Vec3>,
    tet_hits: Vec<SweptHit>,
    /// Where the cutting edges' boundaries crossed tet faces this step.
    tet_ends: Vec<incise_core::collision::node_path::TetEndPierce>,
    totals: SimTotals,
    dynamics_enabled: bool,
}

/// Builds the core tool a spec describes.
pub fn build_tool(spec: &ToolSpec) -> anyhow::Result<Tool> {
    Ok(match spec.kind.as_str() {
        "scalpel" => match &spec.mesh {
            Some(path) => {
                let (mesh, edges) =
                    read_tool_mesh(path).with_context(|| format!("tool {}: {}", spec.id, path.display()))?;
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
        other => bail!(
            "tool {}: unknown kind {other:?} (expected scalpel, scissors or loop)",
            spec.id
        ),
    })
}

impl Simulation {
    /// Builds the simulation of a loaded scene; `cut` parameterises every cutter.
    pub fn new(loaded: LoadedScene, cut: CutParameters) -> anyhow::Result<Self> {
        let pipeline = Pipeline::new(loaded.threads).context("cannot start the simulation thread pool")?;
        let n = loaded.scene.objects().len();
        let contact_params: Vec<ContactParameters> = loaded
            .scene
            .objects()
            .iter()
            .map(ContactParameters::for_object)
            .collect();
        let mut tools = Vec::new();
        for spec in loaded.tools {
            tools.push(ToolRuntime {
                tool: build_tool(&spec)?,
                current: None,
                jaw: spec.jaw_max,
                contacts: (0..n).map(|_| ToolContact::new()).collect(),
                allowed_angle: spec.allowed_angle,
                model: ToolForceModel::default(),
                force: ToolForce::default(),
                stats: ToolStats::default(),
                spec,
            });
        }
        let any_tool = !tools.is_empty();
        let objects = loaded.scene.objects();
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

    /// One step: move the tools, push or cut with each against every object it can
    /// touch (one cutter per object takes every tool's hits), then dynamics, then the
    /// force models.
    pub fn step(&mut self) -> anyhow::Result<()> {
        let dt = self.scene.parameters().dt;
        for t in &mut self.tools {
            if let Some(p) = t.current {
                let pose = ToolPose {
                    position: p.position,
                    orientation: p.orientation,
                    jaw: t.jaw,
                };
                // A loop's wire feels what the tissue exerted on it in the last step.
                t.tool.feel_contacts(&t.contacts);
                t.tool.set_pose(pose, dt);
            }
        }
        for oi in 0..self.scene.objects().len() {
            self.step_object(oi);
        }
        if self.dynamics_enabled {
            let t = Instant::now();
            self.pipeline
                .step(&mut self.scene)
                .context("dynamics step rejected")?;
            self.totals.stage_seconds.dynamics += t.elapsed().as_secs_f64();
        }
        let t = Instant::now();
        self.update_forces();
        self.totals.stage_seconds.force_model += t.elapsed().as_secs_f64();
        self.totals.steps += 1;
        Ok(())
    }

    /// Contact and cut of every tool against object `oi`.
    fn step_object(&mut self, oi: usize) {
        match self.cutters[oi] {
            Some(ObjectCutter::Surface(_)) => self.step_surface(oi),
            Some(ObjectCutter::Volume(_)) => self.step_volume(oi),
            None => {}
        }
    }

    /// Contact and cut of every tool against surface `oi`.
    fn step_surface(&mut self, oi: usize) {
        // Only ordered quasi-static reads the contact nodes.
        let ordered = matches!(self.scene.integrator(), Integrator::OrderedQuasiStatic);
        let (Some(ObjectCutter::Surface(cutter)), Some(bvh)) = (&mut self.cutters[oi], &mut self.bvhs[oi])
        else {
            return;
        };
        let obj = &mut self.scene.objects_mut()[oi];
        let t = Instant::now();
        if self.dynamics_enabled {
            // Dynamics moved the nodes since the last query.
            bvh.refit(
                obj.nodes().positions(),
                obj.triangles(),
                Some(self.pipeline.pool()),
            );
            self.totals.stage_seconds.refit += t.elapsed().as_secs_f64();
        }
        self.cut_hits.clear();
        self.normals.clear();
        for tool in &mut self.tools {
            if tool.tool.pose().is_none() {
                continue;
            }
            let params = ContactParameters {
                allowed_angle: tool.allowed_angle,
                ..self.contact_params[oi]
            };
            let s = tool.contacts[oi].step(
                &tool.tool,
                obj,
                bvh,
                &self.excluded,
                &params,
                &mut self.cut_hits,
                &mut self.normals,
            );
            tool.stats.cut_hits += s.cut_hits as u64;
            tool.stats.displaced += s.displaced as u64;
        }
        // Where the tools touch this object: the nodes their edges hold and the nodes of
        // the primitives they hit. Ordered quasi-static starts its sweeps there (an empty
        // list means "no contact": it sweeps every node, as before).
        let mut contact: Vec<u32> = Vec::new();
        if ordered {
            for tool in &self.tools {
                for e in 0..tool.tool.current_edges().len() {
                    contact.extend_from_slice(tool.contacts[oi].held(e));
                }
            }
            let tris = obj.triangles();
            for h in &self.cut_hits {
                let tri = h.triangle();
                if tris.is_alive(tri) {
                    contact.extend_from_slice(&tris.get(tri));
                }
            }
            contact.sort_unstable();
            contact.dedup();
        }
        self.totals.stage_seconds.collision += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let before = cutter.counters().clone();
        let out = cutter.step_multi(obj, &self.cut_hits, &self.normals);
        patch_bvh(bvh, obj, &out);
        self.totals.add_cut(&before, cutter.counters(), &out);
        self.totals.stage_seconds.cut += t.elapsed().as_secs_f64();
        if ordered {
            self.scene.set_contact_nodes(oi, contact);
        }
    }

    /// Contact and cut of every tool against volume `oi`: tet hits for the cut, the
    /// boundary triangles for the push, the volume cutter, the BVH patches.
    fn step_volume(&mut self, oi: usize) {
        let ordered = matches!(self.scene.integrator(), Integrator::OrderedQuasiStatic);
        let (Some(ObjectCutter::Volume(cutter)), Some(tet_bvh), Some(boundary)) = (
            &mut self.cutters[oi],
            &mut self.bvhs[oi],
            &mut self.boundary_bvhs[oi],
        ) else {
            return;
        };
        let obj = &mut self.scene.objects_mut()[oi];
        let Some(tets) = obj.tets() else { return };
        let t = Instant::now();
        if self.dynamics_enabled {
            // Dynamics moved the nodes since the last query.
            let pool = Some(self.pipeline.pool());
            tet_bvh.refit(obj.nodes().positions(), tets, pool);
            boundary.refit(obj.nodes().positions(), obj.triangles(), pool);
            self.totals.stage_seconds.refit += t.elapsed().as_secs_f64();
        }
        self.tet_hits.clear();
        self.tet_ends.clear();
        for tool in &mut self.tools {
            if tool.tool.pose().is_none() {
                continue;
            }
            let params = ContactParameters {
                allowed_angle: tool.allowed_angle,
                ..self.contact_params[oi]
            };
            let s = tool.contacts[oi].step_volume(
                &tool.tool,
                obj,
                boundary,
                tet_bvh,
                cutter.excluded(),
                &params,
                &mut self.tet_hits,
            );
            self.tet_ends
                .extend_from_slice(tool.contacts[oi].volume_end_pierces());
            tool.stats.cut_hits += s.cut_hits as u64;
            tool.stats.displaced += s.displaced as u64;
        }
        // The nodes the tools hold and the nodes of the tets they cut: where ordered
        // quasi-static starts its sweeps.
        let mut contact: Vec<u32> = Vec::new();
        if ordered {
            for tool in &self.tools {
                for e in 0..tool.tool.current_edges().len() {
                    contact.extend_from_slice(tool.contacts[oi].held(e));
                }
            }
            if let Some(tets) = obj.tets() {
                for h in &self.tet_hits {
                    let s = h.primitive() as usize;
                    if tets.is_alive(s) {
                        contact.extend_from_slice(&tets.get(s));
                    }
                }
            }
            contact.sort_unstable();
            contact.dedup();
        }
        self.totals.stage_seconds.collision += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let before = cutter.counters().clone();
        let out = cutter.step_with_ends(obj, &self.tet_hits, &self.tet_ends, Vec3::ZERO);
        patch_volume_bvhs(tet_bvh, boundary, obj, &out);
        self.totals.add_cut(&before, cutter.counters(), &out);
        self.totals.stage_seconds.cut += t.elapsed().as_secs_f64();
        if ordered {
            self.scene.set_contact_nodes(oi, contact);
        }
    }

    /// Per tool: the average of its contact forces over every object, and K.
    fn update_forces(&mut self) {
        let breaking = self
            .scene
            .objects()
            .iter()
            .map(|o| o.material().breaking_force)
            .fold(0.0f32, f32::max);
        for tool in &mut self.tools {
            let Some(pose) = tool.tool.pose() else { continue };
            let (mut f, mut k, mut n, mut cutting) = (Vec3::ZERO, Mat3::ZERO, 0, false);
            for c in &tool.contacts {
                let (cf, ck, cn, cc) = c.contact_sum();
                f += cf;
                k += ck;
                n += cn;
                cutting |= cc;
            }
            let target = (n > 0).then(|| (f / n as f32, k * (1.0 / n as f32), cutting));
            let old = tool.model.f0;
            tool.model.update(target, pose.position, &self.force_params);
            let m = &tool.model;
            tool.force = ToolForce {
                f0: m.f0.to_array(),
                k: m.k.transpose().to_cols_array(),
                x0: m.x0.to_array(),
                touching: m.touching,
                cutting: m.cutting,
                max_force: breaking.max(m.f0.length()),
            };
            let s = &mut tool.stats;
            s.contact_steps += m.touching as u64;
            s.cut_steps += m.cutting as u64;
            s.push_steps += (m.touching && !m.cutting) as u64;
            s.max_force = s.max_force.max(m.f0.length());
            s.max_force_jump = s.max_force_jump.max((m.f0 - old).length());
        }
    }

    /// The tools are withdrawn: re-meshes every record still open.
    pub fn finish(&mut self) {
        for (oi, cutter) in self.cutters.iter_mut().enumerate() {
            let Some(cutter) = cutter else { continue };
            let before = cutter.counters().clone();
            let obj = &mut self.scene.objects_mut()[oi];
            let out = cutter.finish(obj);
            match (&mut self.bvhs[oi], &mut self.boundary_bvhs[oi]) {
                (Some(tets), Some(boundary)) => patch_volume_bvhs(tets, boundary, obj, &out),
                (Some(bvh), None) => patch_bvh(bvh, obj, &out),
                _ => {}
            }
            self.totals.add_cut(&before, cutter.counters(), &out);
        }
        for tool in &mut self.tools {
            for c in &mut tool.contacts {
                c.release();
            }
            tool.model = ToolForceModel::default();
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
    let slots = out
        .removed_triangles
        .iter()
        .chain(&out.inserted_triangles)
        .chain(&out.modified_triangles)
        .copied();
    bvh.replace_leaves(slots, obj.nodes().positions(), obj.triangles());
}

/// Patches a volume's BVHs after a re-mesh: the tet BVH leaf by leaf from the removed
/// and inserted tets; the boundary BVH from the triangle slots the outcome names when
/// the cutter patched the boundary locally, else rebuilt (its slots may all be new).
fn patch_volume_bvhs(
    tets_bvh: &mut Bvh<Aabb>,
    boundary: &mut Bvh<Aabb>,
    obj: &incise_core::mesh::DeformableObject,
    out: &CutOutcome,
) {
    if out.removed_tets.is_empty() && out.inserted_tets.is_empty() {
        return;
    }
    let Some(tets) = obj.tets() else { return };
    let p = obj.nodes().positions();
    let slots = out.removed_tets.iter().chain(&out.inserted_tets).copied();
    tets_bvh.replace_leaves(slots, p, tets);
    if out.boundary_patched {
        patch_bvh(boundary, obj, out);
    } else {
        *boundary = Bvh::build_triangles(p, obj.triangles());
    }
}
