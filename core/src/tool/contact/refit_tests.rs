//! The per-node refit of a push against the full refit it replaced: the same node
//! positions, bit for bit, the same contact results, over strokes that push and cut.

use glam::{Quat, Vec3};

use super::*;
use crate::cut::{CutParameters, SurfaceCutter};
use crate::mesh::{SpringMaterial, SurfaceBuilder, VolumeBuilder};
use crate::scene::procedural;
use crate::tool::{Scissors, Tool, ToolPose};

fn pose(position: Vec3, jaw: f32) -> ToolPose {
    ToolPose {
        position,
        orientation: Quat::IDENTITY,
        jaw,
    }
}

fn bits(obj: &DeformableObject) -> Vec<[u32; 3]> {
    obj.nodes()
        .positions()
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

fn material(breaking_force: f32) -> SpringMaterial {
    SpringMaterial {
        breaking_force,
        ..SpringMaterial::default()
    }
}

/// One surface run: the sheet, its BVH patched after each cut as the simulation does.
struct SurfaceRun {
    obj: DeformableObject,
    bvh: Bvh<Aabb>,
    cutter: SurfaceCutter,
    contact: ToolContact,
    tool: Tool,
}

impl SurfaceRun {
    fn new(tool: Tool, contact: ToolContact, breaking: f32) -> Self {
        let m = procedural::sheet(24, 24, 1.0, 1.0);
        let mut obj = SurfaceBuilder::new(m.positions, m.triangles)
            .material(material(breaking))
            .build()
            .unwrap();
        obj.fix_nodes_where(|x| x.y < 1e-3 || x.y > 1.0 - 1e-3);
        let bvh = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
        Self {
            obj,
            bvh,
            cutter: SurfaceCutter::new(CutParameters::default()),
            contact,
            tool,
        }
    }

    fn step(&mut self, p: ToolPose) -> (ContactStep, usize) {
        self.tool.set_pose(p, 1e-3);
        let params = ContactParameters::for_object(&self.obj);
        let (mut hits, mut normals) = (Vec::new(), Vec::new());
        let s = self.contact.step(
            &self.tool,
            &mut self.obj,
            &mut self.bvh,
            &ExcludedFeatures::new(),
            &params,
            SurfaceCutOutput {
                hits: &mut hits,
                normals: &mut normals,
            },
        );
        let out = self.cutter.step_multi(&mut self.obj, &hits, &normals);
        let mut slots: Vec<usize> = out
            .removed_triangles
            .iter()
            .chain(&out.inserted_triangles)
            .chain(&out.modified_triangles)
            .copied()
            .collect();
        slots.sort_unstable();
        slots.dedup();
        let (tris, x) = (self.obj.triangles(), self.obj.nodes().positions());
        self.bvh.replace_leaves(slots.iter().copied(), x, tris);
        (s, slots.len())
    }
}

fn compare_surface(tool: impl Fn() -> Tool, breaking: f32, poses: &[ToolPose]) -> (usize, usize) {
    let mut a = SurfaceRun::new(tool(), ToolContact::new(), breaking);
    let mut b = SurfaceRun::new(tool(), ToolContact::with_full_refit(), breaking);
    let (mut displaced, mut patched) = (0, 0);
    for (i, &p) in poses.iter().enumerate() {
        let (sa, pa) = a.step(p);
        let (sb, pb) = b.step(p);
        assert_eq!(sa, sb, "step {i}");
        assert_eq!(pa, pb, "step {i}");
        assert!(bits(&a.obj) == bits(&b.obj), "step {i}: positions differ");
        for e in 0..a.tool.current_edges().len() {
            assert_eq!(a.contact.held(e), b.contact.held(e), "step {i}");
            assert_eq!(
                a.contact.edge_force(e).to_array(),
                b.contact.edge_force(e).to_array()
            );
        }
        displaced += sa.displaced;
        patched += pa;
    }
    (displaced, patched)
}

#[test]
fn a_scalpel_push_gives_the_positions_of_a_full_refit_bit_for_bit() {
    // Sideways (pushes only, held nodes re-projected), then along +x (cuts).
    let mut poses: Vec<_> = (0..=30)
        .map(|i| pose(Vec3::new(0.5, 0.3 + 0.2 * i as f32 / 30.0, 0.0), 0.0))
        .collect();
    poses.extend((0..=30).map(|i| pose(Vec3::new(0.5 + 0.3 * i as f32 / 30.0, 0.5, 0.0), 0.0)));
    let (displaced, patched) = compare_surface(|| Tool::scalpel(0.4), 0.5, &poses);
    assert!(displaced > 100, "{displaced}");
    assert!(patched > 0, "the stroke cuts");
}

#[test]
fn scissors_closing_give_the_positions_of_a_full_refit_bit_for_bit() {
    let sweep = |from: f32, to: f32, n: usize| {
        (0..=n).map(move |i| {
            pose(
                Vec3::new(0.2, 0.53, -0.03),
                from + (to - from) * i as f32 / n as f32,
            )
        })
    };
    let poses: Vec<_> = sweep(-0.05, 0.8, 40).chain(sweep(0.8, -0.05, 60)).collect();
    let (displaced, patched) = compare_surface(|| Tool::scissors(Scissors::new(0.5)), 0.5, &poses);
    assert!(displaced > 20, "{displaced}");
    assert!(patched > 0, "the scissors cut");
}

#[test]
fn a_volume_push_gives_the_positions_of_a_full_refit_bit_for_bit() {
    let run = |contact: ToolContact| {
        let m = procedural::tet_block(5, 1.0);
        let mut obj = VolumeBuilder::new(m.positions, m.tets)
            .material(material(1e6))
            .build()
            .unwrap();
        let (lo, hi) = obj
            .nodes()
            .positions()
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), &p| {
                (l.min(p), h.max(p))
            });
        obj.fix_nodes_where(|x| x.y > hi.y - 1e-3);
        let mut boundary = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
        let mut tets = Bvh::build_tets(obj.nodes().positions(), obj.tets().unwrap());
        let params = ContactParameters::for_object(&obj);
        let (mut tool, mut contact) = (Tool::scalpel(0.4), contact);
        let c = (lo + hi) * 0.5;
        let mut out = Vec::new();
        for i in 0..=30 {
            let y = lo.y - 0.1 + 0.4 * (hi.y - lo.y) * i as f32 / 30.0;
            tool.set_pose(pose(Vec3::new(c.x, y, hi.z + 0.05), 0.0), 1e-3);
            let mut hits = Vec::new();
            let s = contact.step_volume(
                &tool,
                &mut obj,
                VolumeBvhs {
                    boundary: &mut boundary,
                    tets: &mut tets,
                },
                &ExcludedFeatures::new(),
                &params,
                &mut hits,
            );
            out.push((s, bits(&obj), hits.len()));
        }
        // The BVHs end as a full refit leaves them.
        let (mut b2, mut t2) = (boundary.clone(), tets.clone());
        b2.refit(obj.nodes().positions(), obj.triangles(), None);
        t2.refit(obj.nodes().positions(), obj.tets().unwrap(), None);
        assert!(b2 == boundary && t2 == tets);
        out
    };
    let (a, b) = (run(ToolContact::new()), run(ToolContact::with_full_refit()));
    let displaced: usize = a.iter().map(|s| s.0.displaced).sum();
    assert!(displaced > 20, "{displaced}");
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(x == y, "step {i}");
    }
}
