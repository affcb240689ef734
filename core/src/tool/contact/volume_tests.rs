//! Tests of the volume side of the contact state machine (`volume.rs`).

use glam::{Quat, Vec3};

use super::*;
use crate::cut::volume::{VolumeCutter, check_conforming_volume, volume_components};
use crate::cut::{CutOutcome, CutParameters};
use crate::mesh::{SpringMaterial, VolumeBuilder};
use crate::scene::procedural::tet_block;
use crate::tool::{ToolContact, ToolPose};

fn block(breaking_force: f32) -> DeformableObject {
    let m = tet_block(5, 1.0);
    VolumeBuilder::new(m.positions, m.tets)
        .material(SpringMaterial {
            breaking_force,
            ..SpringMaterial::default()
        })
        .build()
        .unwrap()
}

fn patch(bvh: &mut Bvh<Aabb>, boundary: &mut Bvh<Aabb>, obj: &DeformableObject, out: &CutOutcome) {
    if out.removed_tets.is_empty() && out.inserted_tets.is_empty() {
        return;
    }
    *bvh = Bvh::build_tets(obj.nodes().positions(), obj.tets().unwrap());
    *boundary = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
}

/// Plays a scalpel (blade from z = 1.3 down to z = −0.3) from `from` to `to` in
/// `steps` steps; returns (steps that pushed, steps that cut, displaced, cutter).
fn play(
    obj: &mut DeformableObject,
    from: Vec3,
    to: Vec3,
    steps: usize,
) -> (usize, usize, usize, VolumeCutter) {
    let mut tool = Tool::scalpel(1.6);
    let mut contact = ToolContact::new();
    let mut cutter = VolumeCutter::new(CutParameters::default());
    let mut bvh = Bvh::build_tets(obj.nodes().positions(), obj.tets().unwrap());
    let mut boundary = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
    let params = ContactParameters::for_object(obj);
    let (mut pushed, mut cut, mut displaced) = (0, 0, 0);
    let mut hits = Vec::new();
    for i in 0..=steps {
        let pose = ToolPose {
            position: from.lerp(to, i as f32 / steps as f32),
            orientation: Quat::IDENTITY,
            jaw: 0.0,
        };
        tool.set_pose(pose, 1e-3);
        hits.clear();
        let s = contact.step_volume(
            &tool,
            obj,
            VolumeBvhs {
                boundary: &mut boundary,
                tets: &mut bvh,
            },
            cutter.excluded(),
            &params,
            &mut hits,
        );
        pushed += (s.pushing_edges > 0) as usize;
        cut += (s.cutting_edges > 0) as usize;
        displaced += s.displaced;
        assert_eq!(s.cut_hits, hits.len());
        let out = cutter.step(obj, &hits, Vec3::ZERO);
        patch(&mut bvh, &mut boundary, obj, &out);
    }
    let out = cutter.finish(obj);
    patch(&mut bvh, &mut boundary, obj, &out);
    (pushed, cut, displaced, cutter)
}

#[test]
fn a_scalpel_along_its_cutting_direction_cuts_a_block_in_two() {
    let mut obj = block(0.0);
    let (m0, v0) = (obj.total_mass(), obj.rest_measure());
    let (_, cut, _, cutter) = play(
        &mut obj,
        Vec3::new(-0.1, 0.53, 1.3),
        Vec3::new(1.1, 0.53, 1.3),
        60,
    );
    assert!(cut > 10, "cut steps {cut}");
    assert!(cutter.counters().primitives_cut > 0);
    obj.assert_well_formed();
    check_conforming_volume(&obj).unwrap();
    assert_eq!(volume_components(&obj), 2);
    assert!(((obj.total_mass() - m0) / m0).abs() < 1e-5);
    assert!(((obj.rest_measure() - v0) / v0).abs() < 1e-5);
}

#[test]
fn a_sideways_scalpel_pushes_the_boundary_and_cuts_nothing() {
    let mut obj = block(0.0);
    // Cutting direction +x, moved along +y into the y = 0 face.
    let (pushed, cut, displaced, cutter) = play(
        &mut obj,
        Vec3::new(0.47, -0.2, 1.3),
        Vec3::new(0.47, 0.15, 1.3),
        30,
    );
    assert_eq!(cut, 0);
    assert_eq!(cutter.counters().primitives_cut, 0);
    assert!(
        pushed > 5 && displaced > 0,
        "pushed {pushed}, displaced {displaced}"
    );
    obj.assert_well_formed();
    // Pushed along the motion only: moved nodes went +y, x and z stayed (to rounding).
    let p = obj.nodes().positions();
    let r = obj.nodes().rest_positions();
    let moved: Vec<usize> = (0..p.len()).filter(|&i| p[i] != r[i]).collect();
    assert!(!moved.is_empty());
    for &i in &moved {
        assert!(
            p[i].y > r[i].y && (p[i].x - r[i].x).abs() < 1e-5 && (p[i].z - r[i].z).abs() < 1e-5,
            "node {i}: {} from {}",
            p[i],
            r[i]
        );
    }
}

#[test]
fn below_the_breaking_force_the_blade_pushes_first_then_cuts() {
    let mut obj = block(0.5);
    let (pushed, cut, displaced, _) = play(
        &mut obj,
        Vec3::new(-0.1, 0.53, 1.3),
        Vec3::new(1.1, 0.53, 1.3),
        60,
    );
    assert!(pushed > 0 && displaced > 0, "pushed {pushed}");
    assert!(cut > 0, "cut {cut}");
    obj.assert_well_formed();
    check_conforming_volume(&obj).unwrap();
}

/// A scalpel against a block, stepped pose by pose, as the simulation does without
/// dynamics (the BVHs rebuilt after every re-mesh).
struct Run {
    obj: DeformableObject,
    tool: Tool,
    contact: ToolContact,
    cutter: VolumeCutter,
    tets: Bvh<Aabb>,
    boundary: Bvh<Aabb>,
    params: ContactParameters,
}

impl Run {
    fn new(obj: DeformableObject) -> Self {
        let tets = Bvh::build_tets(obj.nodes().positions(), obj.tets().unwrap());
        let boundary = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
        Self {
            params: ContactParameters::for_object(&obj),
            obj,
            tool: Tool::scalpel(1.6),
            contact: ToolContact::new(),
            cutter: VolumeCutter::new(CutParameters::default()),
            tets,
            boundary,
        }
    }

    fn step(&mut self, position: Vec3, orientation: Quat) -> ContactStep {
        let pose = ToolPose {
            position,
            orientation,
            jaw: 0.0,
        };
        self.tool.set_pose(pose, 1e-3);
        let mut hits = Vec::new();
        let s = self.contact.step_volume(
            &self.tool,
            &mut self.obj,
            VolumeBvhs {
                boundary: &mut self.boundary,
                tets: &mut self.tets,
            },
            self.cutter.excluded(),
            &self.params,
            &mut hits,
        );
        assert_eq!(s.cut_hits, hits.len());
        let out = self.cutter.step(&mut self.obj, &hits, Vec3::ZERO);
        patch(&mut self.tets, &mut self.boundary, &self.obj, &out);
        s
    }

    /// Moves the blade (tip at z = −0.3, through the whole block) from `from` to `to`.
    fn stroke(&mut self, from: Vec3, to: Vec3, steps: usize, orientation: Quat) -> Vec<ContactStep> {
        (1..=steps)
            .map(|i| self.step(from.lerp(to, i as f32 / steps as f32), orientation))
            .collect()
    }

    fn finish(&mut self) {
        let out = self.cutter.finish(&mut self.obj);
        patch(&mut self.tets, &mut self.boundary, &self.obj, &out);
    }
}

const BREAKING: f32 = 0.5;
const ENTRY: Vec3 = Vec3::new(-0.1, 0.53, 1.3);
const INSIDE: Vec3 = Vec3::new(0.47, 0.53, 1.3);

/// A block cut along +x from outside to its middle: the blade is embedded.
fn embedded() -> Run {
    let mut run = Run::new(block(BREAKING));
    let steps = run.stroke(ENTRY, INSIDE, 30, Quat::IDENTITY);
    assert!(steps.iter().any(|s| s.cutting_edges > 0), "the blade cuts in");
    assert_eq!(run.contact.mode(0), EdgeMode::Cut);
    run
}

#[test]
fn an_embedded_scalpel_moved_sideways_pushes_the_tets_ahead_and_cuts_nothing() {
    // The reference: withdrawn right after cutting in.
    let mut reference = embedded();
    reference.finish();
    let cut_in = reference.cutter.counters().primitives_cut;

    let mut run = embedded();
    let (m0, v0) = (run.obj.total_mass(), run.obj.rest_measure());
    let before = run.obj.nodes().positions().to_vec();
    // Sideways (+y) by one and a half tet edges; the cutting direction stays +x.
    let to = INSIDE + Vec3::new(0.0, 0.3, 0.0);
    let steps = run.stroke(INSIDE, to, 30, Quat::IDENTITY);
    for (i, s) in steps.iter().enumerate() {
        assert_eq!((s.cutting_edges, s.cut_hits), (0, 0), "step {i} cuts");
    }
    let pushing = steps.iter().filter(|s| s.pushing_edges > 0).count();
    assert!(pushing >= 25, "pushing steps {pushing}");
    // The force opposes the motion, never above the breaking force.
    let f = run.contact.edge_force(0);
    assert!(f.y < 0.0 && f.length() <= BREAKING * (1.0 + 1e-5), "force {f}");
    assert!(f.y.abs() > 0.5 * f.length(), "force {f}");
    // The tissue ahead went along: every node the blade now touches or passed was
    // moved +y (and x, z stayed).
    let p = run.obj.nodes().positions();
    let ahead = (0..before.len())
        .filter(|&n| p[n] != before[n])
        .inspect(|&n| {
            let d = p[n] - before[n];
            assert!(
                d.y > 0.0 && d.x.abs() < 1e-5 && d.z.abs() < 1e-5,
                "node {n} moved {d}"
            );
        })
        .count();
    assert!(ahead > 10, "moved nodes {ahead}");
    // Nothing was passed: every node that lay in the blade's path (rest y between
    // the start and the end, within a grid spacing of its plane) is now ahead of it.
    let r = run.obj.nodes().rest_positions();
    let in_path: Vec<usize> = (0..before.len())
        .filter(|&n| (r[n].x - INSIDE.x).abs() < 0.15 && r[n].y > INSIDE.y && r[n].y < to.y)
        .collect();
    assert!(in_path.len() >= 10, "{}", in_path.len());
    for &n in &in_path {
        assert!(p[n].y > to.y, "node {n} at {} passed (rest {})", p[n], r[n]);
    }
    let inverted = run
        .obj
        .tets()
        .unwrap()
        .iter()
        .filter(|(_, t)| {
            let [a, b, c, d] = t.map(|n| p[n as usize]);
            (b - a).dot((c - a).cross(d - a)) <= 0.0
        })
        .count();
    // Without dynamics between the steps the tets the blade compresses ahead of it
    // flatten: 50 of 995 end inverted here (none before the sideways stroke).
    assert!(
        inverted * 10 < run.obj.tets().unwrap().len(),
        "{inverted} inverted"
    );
    // Withdrawn: only what the blade had cut into is re-meshed.
    run.finish();
    assert_eq!(run.cutter.counters().primitives_cut, cut_in);
    run.obj.assert_well_formed();
    check_conforming_volume(&run.obj).unwrap();
    assert!(((run.obj.total_mass() - m0) / m0).abs() < 1e-5);
    assert!(((run.obj.rest_measure() - v0) / v0).abs() < 1e-5);
}

#[test]
fn an_embedded_scalpel_moved_along_its_cutting_direction_still_cuts() {
    let mut reference = embedded();
    reference.finish();
    let cut_in = reference.cutter.counters().primitives_cut;
    let mut run = embedded();
    let m0 = run.obj.total_mass();
    // The same sideways stroke with the blade turned about its own axis (the edge
    // does not move) so that it cuts along +y.
    let turned = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
    let to = INSIDE + Vec3::new(0.0, 0.3, 0.0);
    let steps = run.stroke(INSIDE, to, 30, turned);
    let cutting = steps.iter().filter(|s| s.cutting_edges > 0).count();
    assert!(cutting >= 25, "cutting steps {cutting}");
    assert!(steps.iter().all(|s| s.displaced == 0));
    run.finish();
    assert!(run.cutter.counters().primitives_cut > cut_in);
    run.obj.assert_well_formed();
    check_conforming_volume(&run.obj).unwrap();
    assert!(((run.obj.total_mass() - m0) / m0).abs() < 1e-5);
}
