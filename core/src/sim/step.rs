//! [`Simulation::step`]: the stages of one step in order, each timed by the pipeline's
//! [`StageClock`]; and [`Simulation::finish`], which re-meshes what the tools left open.

use glam::{Mat3, Vec3};
use thiserror::Error;

use crate::collision::{Aabb, Bvh, SweptHit};
use crate::cut::ObjectCutter;
use crate::cut::{CutHit, CutOutcome};
use crate::dynamics::{DynamicsError, Integrator};
use crate::mesh::DeformableObject;
use crate::pipeline::{FallbackEvent, Stage, StageClock};
use crate::sim::Simulation;
use crate::sim::simulation::ToolRuntime;
use crate::sim::types::ToolForce;
use crate::tool::{ContactParameters, SurfaceCutOutput, ToolForceModel, ToolPose, VolumeBvhs};

/// Why [`Simulation::step`] failed. The objects are as they were before the dynamics
/// stage (what the tools cut this step stays cut: a complete transaction), and the
/// scene's clock has not advanced.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum SimulationStepError {
    /// The dynamics step was rejected and the scene names no fallback
    /// ([`crate::dynamics::Fallback::None`]), or the fallback was rejected too.
    #[error("dynamics step rejected: {0}")]
    Dynamics(DynamicsError),
}

impl Simulation {
    /// One step: move the tools, push or cut with each against every object it can
    /// touch (one cutter per object takes every tool's hits), then dynamics, then the
    /// force models.
    pub fn step(&mut self) -> Result<(), SimulationStepError> {
        let mut clock = StageClock::start();
        self.move_tools();
        clock.lap(Stage::ToolMotion);
        for oi in 0..self.scene.objects().len() {
            self.step_object(oi, &mut clock);
        }
        let dynamics = self.step_dynamics();
        clock.lap(Stage::Dynamics);
        if dynamics.is_ok() {
            self.update_forces();
        }
        clock.lap(Stage::ForceModel);
        self.pipeline.record(&clock);
        self.totals.stage_seconds.add(&clock);
        dynamics?;
        self.totals.steps += 1;
        Ok(())
    }

    /// Moves every tool that has a pose to it (the tool motion stage).
    fn move_tools(&mut self) {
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
    }

    /// The dynamics stage, where dynamics is on.
    fn step_dynamics(&mut self) -> Result<(), SimulationStepError> {
        if !self.dynamics_enabled {
            return Ok(());
        }
        let r = self.pipeline.step_dynamics(&mut self.scene);
        self.totals.fallbacks = self.pipeline.counters().fallbacks;
        r.map(|_| ()).map_err(SimulationStepError::Dynamics)
    }

    /// The objects put on their fallback since the last call (a rejected step re-run on
    /// the scene's [`crate::dynamics::Fallback`]); empty, and no allocation, when none.
    pub fn take_fallback_events(&mut self) -> std::vec::Drain<'_, FallbackEvent> {
        self.pipeline.take_fallback_events()
    }

    /// Contact and cut of every tool against object `oi`.
    fn step_object(&mut self, oi: usize, clock: &mut StageClock) {
        match self.cutters[oi] {
            Some(ObjectCutter::Surface(_)) => self.step_surface(oi, clock),
            Some(ObjectCutter::Volume(_)) => self.step_volume(oi, clock),
            None => {}
        }
    }

    /// Contact and cut of every tool against surface `oi`.
    fn step_surface(&mut self, oi: usize, clock: &mut StageClock) {
        // Only ordered quasi-static reads the contact nodes.
        let ordered = matches!(self.scene.integrator(), Integrator::OrderedQuasiStatic);
        let (Some(ObjectCutter::Surface(cutter)), Some(bvh)) = (&mut self.cutters[oi], &mut self.bvhs[oi])
        else {
            return;
        };
        let obj = &mut self.scene.objects_mut()[oi];
        if self.dynamics_enabled {
            // Dynamics moved the nodes since the last query.
            bvh.refit(
                obj.nodes().positions(),
                obj.triangles(),
                Some(self.pipeline.pool()),
            );
        }
        clock.lap(Stage::Refit);
        self.cut_hits.clear();
        self.normals.clear();
        for tool in &mut self.tools {
            if tool.tool.pose().is_none() {
                continue;
            }
            let params = tool.contact_parameters(&self.contact_params[oi]);
            let s = tool.contacts[oi].step(
                &tool.tool,
                obj,
                bvh,
                &self.excluded,
                &params,
                SurfaceCutOutput {
                    hits: &mut self.cut_hits,
                    normals: &mut self.normals,
                },
            );
            tool.count_contact(s.cut_hits, s.displaced);
        }
        // The nodes of the primitives the tools hit, beside those they hold.
        let contact = ordered.then(|| triangle_contact_nodes(&self.tools, oi, obj, &self.cut_hits));
        clock.lap(Stage::Collision);
        let before = cutter.counters().clone();
        let out = cutter.step_multi(obj, &self.cut_hits, &self.normals);
        patch_bvh(bvh, obj, &out);
        self.totals.add_cut(&before, cutter.counters(), &out);
        clock.lap(Stage::Cut);
        if let Some(contact) = contact {
            self.scene.set_contact_nodes(oi, contact);
        }
    }

    /// Contact and cut of every tool against volume `oi`: tet hits for the cut, the
    /// boundary triangles for the push, the volume cutter, the BVH patches.
    fn step_volume(&mut self, oi: usize, clock: &mut StageClock) {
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
        if self.dynamics_enabled {
            // Dynamics moved the nodes since the last query.
            let pool = Some(self.pipeline.pool());
            tet_bvh.refit(obj.nodes().positions(), tets, pool);
            boundary.refit(obj.nodes().positions(), obj.triangles(), pool);
        }
        clock.lap(Stage::Refit);
        self.tet_hits.clear();
        self.tet_ends.clear();
        for tool in &mut self.tools {
            if tool.tool.pose().is_none() {
                continue;
            }
            let params = tool.contact_parameters(&self.contact_params[oi]);
            let s = tool.contacts[oi].step_volume(
                &tool.tool,
                obj,
                VolumeBvhs {
                    boundary,
                    tets: tet_bvh,
                },
                cutter.excluded(),
                &params,
                &mut self.tet_hits,
            );
            self.tet_ends
                .extend_from_slice(tool.contacts[oi].volume_end_pierces());
            tool.count_contact(s.cut_hits, s.displaced);
        }
        // The nodes of the tets the tools cut, beside those they hold.
        let contact = ordered.then(|| tet_contact_nodes(&self.tools, oi, obj, &self.tet_hits));
        clock.lap(Stage::Collision);
        let before = cutter.counters().clone();
        let out = cutter.step_with_ends(obj, &self.tet_hits, &self.tet_ends, Vec3::ZERO);
        patch_volume_bvhs(tet_bvh, boundary, obj, &out);
        self.totals.add_cut(&before, cutter.counters(), &out);
        clock.lap(Stage::Cut);
        if let Some(contact) = contact {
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
        let dt = self.scene.parameters().dt;
        for tool in &mut self.tools {
            let Some(pose) = tool.tool.pose() else { continue };
            let (f, k, n, cutting, unstable) = tool.contact_sum(|oi| self.pipeline.settling(oi, dt));
            let target = (n > 0).then(|| (f / n as f32, k * (1.0 / n as f32), cutting));
            let old = tool.model.f0;
            tool.model.update(target, pose.position, &self.force_params);
            tool.publish_force(unstable, breaking, old);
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

/// The nodes of the triangles in `hits` (those still alive) on surface `oi`, beside those
/// the tools hold on it.
fn triangle_contact_nodes(
    tools: &[ToolRuntime],
    oi: usize,
    obj: &DeformableObject,
    hits: &[CutHit],
) -> Vec<u32> {
    contact_nodes(tools, oi, |contact| {
        let tris = obj.triangles();
        for h in hits {
            let tri = h.triangle();
            if tris.is_alive(tri) {
                contact.extend_from_slice(&tris.get(tri));
            }
        }
    })
}

/// The nodes of the tets in `hits` (those still alive) on volume `oi`, beside those the
/// tools hold on it.
fn tet_contact_nodes(
    tools: &[ToolRuntime],
    oi: usize,
    obj: &DeformableObject,
    hits: &[SweptHit],
) -> Vec<u32> {
    contact_nodes(tools, oi, |contact| {
        if let Some(tets) = obj.tets() {
            for h in hits {
                let s = h.primitive() as usize;
                if tets.is_alive(s) {
                    contact.extend_from_slice(&tets.get(s));
                }
            }
        }
    })
}

/// Where the tools touch object `oi`: the nodes their edges hold, then those `hits`
/// adds (the nodes of the primitives they hit); sorted, unique. Ordered quasi-static
/// starts its sweeps there (an empty list means "no contact": it sweeps every node).
fn contact_nodes(tools: &[ToolRuntime], oi: usize, hits: impl FnOnce(&mut Vec<u32>)) -> Vec<u32> {
    let mut contact: Vec<u32> = Vec::new();
    for tool in tools {
        for e in 0..tool.tool.current_edges().len() {
            contact.extend_from_slice(tool.contacts[oi].held(e));
        }
    }
    hits(&mut contact);
    contact.sort_unstable();
    contact.dedup();
    contact
}

impl ToolRuntime {
    /// The contact parameters of object `object` with this tool's allowed angle.
    fn contact_parameters(&self, object: &ContactParameters) -> ContactParameters {
        ContactParameters {
            allowed_angle: self.allowed_angle,
            ..*object
        }
    }

    /// Counts one contact step's cut hits and displaced nodes in the tool's stats.
    fn count_contact(&mut self, cut_hits: usize, displaced: usize) {
        self.stats.cut_hits += cut_hits as u64;
        self.stats.displaced += displaced as u64;
    }

    /// The tool's contact sums over every object in order: force, stiffness, contact
    /// count, whether any edge cuts, and whether it touches an object still settling
    /// on its fallback (`settling(object)`).
    fn contact_sum(&self, settling: impl Fn(usize) -> bool) -> (Vec3, Mat3, usize, bool, bool) {
        let (mut f, mut k, mut n, mut cutting, mut unstable) = (Vec3::ZERO, Mat3::ZERO, 0, false, false);
        for (oi, c) in self.contacts.iter().enumerate() {
            let (cf, ck, cn, cc) = c.contact_sum();
            f += cf;
            k += ck;
            n += cn;
            cutting |= cc;
            unstable |= cn > 0 && settling(oi);
        }
        (f, k, n, cutting, unstable)
    }

    /// Publishes the updated force model as the tool's [`ToolForce`] (`breaking`: the
    /// scene's largest breaking force; `old`: the model's force before the update) and
    /// counts it in the stats.
    fn publish_force(&mut self, unstable: bool, breaking: f32, old: Vec3) {
        let m = &self.model;
        self.force = ToolForce {
            f0: m.f0.to_array(),
            k: m.k.transpose().to_cols_array(),
            x0: m.x0.to_array(),
            touching: m.touching,
            cutting: m.cutting,
            unstable,
            max_force: breaking.max(m.f0.length()),
        };
        let s = &mut self.stats;
        s.contact_steps += m.touching as u64;
        s.cut_steps += m.cutting as u64;
        s.push_steps += (m.touching && !m.cutting) as u64;
        s.max_force = s.max_force.max(m.f0.length());
        s.max_force_jump = s.max_force_jump.max((m.f0 - old).length());
    }
}

/// Replaces the BVH leaves of every triangle a re-mesh removed, inserted or changed in
/// place, then tightens the touched paths (rebuilding if the quality degraded).
fn patch_bvh(bvh: &mut Bvh<Aabb>, obj: &DeformableObject, out: &CutOutcome) {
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
    obj: &DeformableObject,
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
