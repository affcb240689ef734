//! Tool tests: push versus cut for a scalpel (sideways, along +x, below threshold, the
//! switch), force continuity, scissors closing and opening, a loop detaching a polyp and
//! held open by a stiff stalk, two tools at once, tool mesh files. Every cut step is checked well-formed and
//! conforming.

use glam::{Quat, Vec3};

use crate::collision::{Aabb, Bvh, ExcludedFeatures};
use crate::cut::{CutOutcome, CutParameters, SurfaceCutter, check_conforming, components};
use crate::dynamics::{Integrator, IntegratorParameters};
use crate::mesh::{DeformableObject, SpringMaterial, SurfaceBuilder, SurfaceMesh};
use crate::pipeline::Pipeline;
use crate::scene::Scene;
use crate::scene::procedural::sheet;
use crate::tool::*;

/// One object, its BVH and cutter, and the tools acting on it.
struct Rig {
    obj: DeformableObject,
    bvh: Bvh<Aabb>,
    cutter: SurfaceCutter,
    params: ContactParameters,
    force: ForceParameters,
    cut_hits: Vec<crate::cut::CutHit>,
    normals: Vec<Vec3>,
    failures: usize,
}

impl Rig {
    fn new(obj: DeformableObject) -> Self {
        let bvh = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
        let params = ContactParameters::for_object(&obj);
        Self {
            obj,
            bvh,
            cutter: SurfaceCutter::new(CutParameters::default()),
            params,
            force: ForceParameters::default(),
            cut_hits: Vec::new(),
            normals: Vec::new(),
            failures: 0,
        }
    }

    /// Moves every tool to its pose and runs contact, cut and force for one step.
    fn step(
        &mut self,
        tools: &mut [(&mut Tool, &mut ToolContact, &mut ToolForceModel)],
        poses: &[ToolPose],
    ) -> (Vec<ContactStep>, CutOutcome) {
        self.cut_hits.clear();
        self.normals.clear();
        let mut steps = Vec::new();
        for ((tool, contact, _), pose) in tools.iter_mut().zip(poses) {
            tool.set_pose(*pose, 1e-3);
            steps.push(contact.step(
                tool,
                &mut self.obj,
                &mut self.bvh,
                &ExcludedFeatures::new(),
                &self.params,
                SurfaceCutOutput {
                    hits: &mut self.cut_hits,
                    normals: &mut self.normals,
                },
            ));
            // The tissue pushes back on a loop's wire at its next step.
            tool.feel_contacts([&**contact]);
        }
        let out = self
            .cutter
            .step_multi(&mut self.obj, &self.cut_hits, &self.normals);
        self.after_cut(&out);
        for ((tool, contact, force), _) in tools.iter_mut().zip(poses) {
            force.update(contact.averaged(), tool.pose().unwrap().position, &self.force);
        }
        (steps, out)
    }

    fn after_cut(&mut self, out: &CutOutcome) {
        // A rejected plan leaves the mesh as it was; count it.
        self.failures += out.failures.len();
        if out.primitives_cut > 0 || !out.inserted_triangles.is_empty() {
            self.obj.assert_well_formed();
            check_conforming(&self.obj).unwrap();
            self.bvh = Bvh::build_triangles(self.obj.nodes().positions(), self.obj.triangles());
        }
    }

    fn finish(&mut self) {
        let out = self.cutter.finish(&mut self.obj);
        self.after_cut(&out);
        self.obj.assert_well_formed();
        check_conforming(&self.obj).unwrap();
    }
}

fn sheet_object(n: usize, material: SpringMaterial) -> DeformableObject {
    let m = sheet(n, n, 1.0, 1.0);
    let mut obj = SurfaceBuilder::new(m.positions, m.triangles)
        .material(material)
        .build()
        .unwrap();
    // Held along its two y borders.
    obj.fix_nodes_where(|x| x.y < 1e-3 || x.y > 1.0 - 1e-3);
    obj
}

fn material(breaking_force: f32) -> SpringMaterial {
    SpringMaterial {
        breaking_force,
        ..SpringMaterial::default()
    }
}

fn at(x: f32, y: f32, z: f32) -> ToolPose {
    ToolPose {
        position: Vec3::new(x, y, z),
        orientation: Quat::IDENTITY,
        jaw: 0.0,
    }
}

/// A vertical scalpel (blade z ∈ [−0.2, 0.2]) driven through `poses`; returns the mode
/// of its edge after each step.
fn drive_scalpel(rig: &mut Rig, poses: &[ToolPose]) -> Vec<EdgeMode> {
    let mut tool = Tool::scalpel(0.4);
    let (mut c, mut f) = (ToolContact::new(), ToolForceModel::default());
    let mut modes = Vec::new();
    for p in poses {
        rig.step(&mut [(&mut tool, &mut c, &mut f)], &[*p]);
        modes.push(c.mode(0));
    }
    modes
}

fn line(from: Vec3, to: Vec3, steps: usize) -> Vec<ToolPose> {
    (0..=steps)
        .map(|i| {
            let p = from.lerp(to, i as f32 / steps as f32);
            at(p.x, p.y, p.z)
        })
        .collect()
}

#[test]
fn scalpel_moved_sideways_pushes_and_does_not_cut() {
    let mut rig = Rig::new(sheet_object(30, material(1.0)));
    let poses = line(Vec3::new(0.5, 0.3, 0.2), Vec3::new(0.5, 0.5, 0.2), 40);
    let mut tool = Tool::scalpel(0.4);
    let (mut c, mut f) = (ToolContact::new(), ToolForceModel::default());
    let mut max_force = 0.0f32;
    for p in &poses {
        rig.step(&mut [(&mut tool, &mut c, &mut f)], &[*p]);
        max_force = max_force.max(c.edge_force(0).length());
    }
    assert_eq!(c.mode(0), EdgeMode::Push);
    assert!(!c.held(0).is_empty());
    assert_eq!(rig.cutter.counters().primitives_cut, 0);
    assert!(rig.cutter.records().is_empty());
    // The force reached the breaking threshold (where it is capped): only the direction
    // kept the blade from cutting.
    assert!((0.999..=1.0 + 1e-5).contains(&max_force), "max force {max_force}");
    // The pushed nodes lie ahead of the blade (+y), none behind it.
    let x = rig.obj.nodes().positions();
    for &n in c.held(0) {
        assert!(
            x[n as usize].y >= 0.5 - 1e-4,
            "held node {n} at {:?}",
            x[n as usize]
        );
    }
    rig.finish();
    assert_eq!(rig.cutter.counters().primitives_cut, 0);
}

#[test]
fn scalpel_along_x_above_threshold_cuts_after_pushing_first() {
    let mut rig = Rig::new(sheet_object(30, material(1.0)));
    let modes = drive_scalpel(
        &mut rig,
        &line(Vec3::new(-0.1, 0.53, 0.2), Vec3::new(1.1, 0.53, 0.2), 120),
    );
    let first_contact = modes.iter().position(|&m| m != EdgeMode::Free).unwrap();
    let first_cut = modes.iter().position(|&m| m == EdgeMode::Cut).unwrap();
    assert_eq!(
        modes[first_contact],
        EdgeMode::Push,
        "the tissue yields before it breaks"
    );
    assert!(first_cut > first_contact);
    rig.finish();
    assert!(
        rig.cutter.counters().primitives_cut >= 25,
        "{:?}",
        rig.cutter.counters()
    );
    assert_eq!(components(&rig.obj), 2);
}

#[test]
fn scalpel_below_threshold_only_pushes() {
    let mut rig = Rig::new(sheet_object(30, material(1.0e6)));
    let modes = drive_scalpel(
        &mut rig,
        &line(Vec3::new(-0.1, 0.53, 0.2), Vec3::new(0.4, 0.53, 0.2), 50),
    );
    assert!(modes.contains(&EdgeMode::Push));
    assert!(!modes.contains(&EdgeMode::Cut));
    rig.finish();
    assert_eq!(rig.cutter.counters().primitives_cut, 0);
}

#[test]
fn scalpel_switches_between_push_and_cut_with_its_motion() {
    let mut rig = Rig::new(sheet_object(30, material(1.0)));
    let mut poses = line(Vec3::new(-0.1, 0.53, 0.2), Vec3::new(0.4, 0.53, 0.2), 50);
    poses.extend(
        line(Vec3::new(0.4, 0.53, 0.2), Vec3::new(0.4, 0.63, 0.2), 20)
            .into_iter()
            .skip(1),
    );
    poses.extend(
        line(Vec3::new(0.4, 0.63, 0.2), Vec3::new(0.8, 0.63, 0.2), 40)
            .into_iter()
            .skip(1),
    );
    let mut tool = Tool::scalpel(0.4);
    let (mut c, mut f) = (ToolContact::new(), ToolForceModel::default());
    let mut modes = Vec::new();
    let mut cut_after = Vec::new();
    for p in &poses {
        rig.step(&mut [(&mut tool, &mut c, &mut f)], &[*p]);
        modes.push(c.mode(0));
        cut_after.push(rig.cutter.counters().primitives_cut);
    }
    // Along +x: cuts. Sideways (+y): pushes, and no primitive is cut while it does.
    assert!(modes[..51].contains(&EdgeMode::Cut));
    let side = &modes[52..70];
    assert!(side.iter().all(|&m| m != EdgeMode::Cut), "{side:?}");
    assert!(side.contains(&EdgeMode::Push));
    // Along +x again: pushes, then cuts again.
    assert!(modes[71..].contains(&EdgeMode::Cut));
    assert!(cut_after[110] > cut_after[72]);
    rig.finish();
}

#[test]
fn force_is_bounded_and_continuous_over_a_stroke_across_a_fresh_cut() {
    let breaking = 1.0;
    let mut rig = Rig::new(sheet_object(30, material(breaking)));
    // A first cut along x at y = 0.53 ...
    drive_scalpel(
        &mut rig,
        &line(Vec3::new(-0.1, 0.53, 0.2), Vec3::new(0.7, 0.53, 0.2), 80),
    );
    rig.finish();
    // ... then a scalpel turned to cut along +y, from inside the sheet across that cut.
    let rot = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2); // cuts along +y
    let mut tool = Tool::scalpel(0.4);
    let (mut c, mut f) = (ToolContact::new(), ToolForceModel::default());
    let (mut prev, mut max_jump, mut max_f, mut max_raw) = (Vec3::ZERO, 0.0f32, 0.0f32, 0.0f32);
    let (mut remesh_jump, mut remeshes) = (0.0f32, 0);
    for p in line(Vec3::new(0.3, 0.2, 0.2), Vec3::new(0.3, 0.9, 0.2), 100) {
        let pose = ToolPose {
            orientation: rot,
            ..p
        };
        let (_, out) = rig.step(&mut [(&mut tool, &mut c, &mut f)], &[pose]);
        let jump = (f.f0 - prev).length();
        max_jump = max_jump.max(jump);
        if out.primitives_cut > 0 {
            remeshes += 1;
            remesh_jump = remesh_jump.max(jump);
        }
        max_f = max_f.max(f.f0.length());
        max_raw = max_raw.max(c.edge_force(0).length());
        prev = f.f0;
    }
    rig.finish();
    println!(
        "force: largest jump {max_jump}, on a re-mesh {remesh_jump}, largest |F0| {max_f}, raw {max_raw}"
    );
    assert_eq!(rig.failures, 0);
    assert!(remeshes > 10);
    // Bounded: never above the largest raw contact force; continuous: per step at most
    // 2·smoothing of it, and at most 0.25·breaking_force on any step that re-meshed
    // (measured: largest jump 0.28 with a largest raw force of 1.41; 0.14 on a re-mesh).
    assert!(max_f > 0.5 * breaking, "the tool felt the tissue: {max_f}");
    assert!(max_f <= max_raw + 1e-4, "{max_f} vs raw {max_raw}");
    assert!(
        max_jump <= 2.0 * 0.2 * max_raw + 1e-4,
        "jump {max_jump}, raw {max_raw}"
    );
    assert!(remesh_jump <= 0.25 * breaking, "jump {remesh_jump} on a re-mesh");
}

#[test]
fn two_scalpels_cutting_one_object_in_one_step_leave_it_well_formed() {
    let mut rig = Rig::new(sheet_object(30, material(1.0)));
    let (mut t1, mut t2) = (Tool::scalpel(0.4), Tool::scalpel(0.4));
    let (mut c1, mut c2) = (ToolContact::new(), ToolContact::new());
    let (mut f1, mut f2) = (ToolForceModel::default(), ToolForceModel::default());
    let mut both = 0;
    for i in 0..=120 {
        let x = -0.1 + 1.2 * i as f32 / 120.0;
        // The second scalpel is turned about z to cut along −x.
        let back = ToolPose {
            orientation: Quat::from_rotation_z(std::f32::consts::PI),
            ..at(1.0 - x, 0.71, 0.2)
        };
        let (s, _) = rig.step(
            &mut [(&mut t1, &mut c1, &mut f1), (&mut t2, &mut c2, &mut f2)],
            &[at(x, 0.31, 0.2), back],
        );
        if s[0].cutting_edges > 0 && s[1].cutting_edges > 0 {
            both += 1;
        }
    }
    rig.finish();
    assert!(both > 20, "both tools cut in the same steps");
    assert_eq!(components(&rig.obj), 3);
    // Each tool's force is its own: they move in opposite directions.
    assert!(f1.f0.x <= 0.0 && f2.f0.x >= 0.0, "{:?} {:?}", f1.f0, f2.f0);
}

fn scissors_at(jaw: f32) -> ToolPose {
    ToolPose {
        position: Vec3::new(0.2, 0.53, -0.03),
        orientation: Quat::IDENTITY,
        jaw,
    }
}

fn jaw_sweep(from: f32, to: f32, steps: usize) -> Vec<ToolPose> {
    (0..=steps)
        .map(|i| scissors_at(from + (to - from) * i as f32 / steps as f32))
        .collect()
}

#[test]
fn scissors_cut_only_while_closing_and_the_surface_relaxes_when_they_open() {
    let mut rig = Rig::new(sheet_object(30, material(0.5)));
    let mut tool = Tool::scissors(Scissors::new(0.5));
    let (mut c, mut f) = (ToolContact::new(), ToolForceModel::default());
    // Opening from closed: the upper blade rises through the sheet — it pushes.
    let mut pushed = false;
    for p in jaw_sweep(-0.05, 0.8, 80) {
        rig.step(&mut [(&mut tool, &mut c, &mut f)], &[p]);
        assert_ne!(c.mode(0), EdgeMode::Cut);
        pushed |= c.mode(0) == EdgeMode::Push;
    }
    assert!(pushed);
    assert_eq!(rig.cutter.counters().primitives_cut, 0);
    // Translating open scissors sideways: pushes, never cuts.
    for i in 0..=20 {
        let mut p = scissors_at(0.8);
        p.position.y += 0.1 * i as f32 / 20.0;
        rig.step(&mut [(&mut tool, &mut c, &mut f)], &[p]);
        assert_ne!(c.mode(0), EdgeMode::Cut);
    }
    assert_eq!(rig.cutter.counters().primitives_cut, 0);
    // A fresh sheet, closing from open: cuts along the blades.
    let mut rig = Rig::new(sheet_object(30, material(0.5)));
    tool.reacquire();
    let mut c = ToolContact::new();
    let mut cut_modes = 0;
    for p in jaw_sweep(0.8, -0.05, 120) {
        rig.step(&mut [(&mut tool, &mut c, &mut f)], &[p]);
        cut_modes += (c.mode(0) == EdgeMode::Cut) as usize;
    }
    assert!(cut_modes > 5);
    let cut = rig.cutter.counters().primitives_cut;
    assert!(cut >= 10, "{:?}", rig.cutter.counters());
    // Opening again: no further cut; the blade lets go and the surface relaxes.
    let mut scene = Scene::new(Integrator::QuasiStatic, IntegratorParameters::with_dt(1e-3));
    let disp = |o: &DeformableObject| {
        let (x, r) = (o.nodes().positions(), o.nodes().rest_positions());
        x.iter()
            .zip(r)
            .map(|(a, b)| (a - b).length())
            .fold(0.0f32, f32::max)
    };
    for p in jaw_sweep(-0.05, 0.8, 80) {
        rig.step(&mut [(&mut tool, &mut c, &mut f)], &[p]);
    }
    assert_eq!(rig.cutter.counters().primitives_cut, cut, "opening never cuts");
    assert!(c.mode(0) != EdgeMode::Cut);
    rig.finish();
    let before = disp(&rig.obj);
    let obj = std::mem::replace(&mut rig.obj, sheet_object(2, material(0.5)));
    scene.add_object(obj);
    let mut pipe = Pipeline::new(1).unwrap();
    for _ in 0..50 {
        pipe.step(&mut scene).unwrap();
    }
    let after = disp(&scene.objects()[0]);
    assert!(
        before > 0.0 && after < 0.5 * before,
        "displacement {before} -> {after}"
    );
}

fn polyp_object() -> DeformableObject {
    polyp_with(SpringMaterial {
        breaking_force: 0.02,
        ..SpringMaterial::default()
    })
}

fn polyp_with(material: SpringMaterial) -> DeformableObject {
    let m: SurfaceMesh = polyp(1.0, 0.15, 0.5, 40);
    assert!((4000..6000).contains(&m.triangles.len()));
    let mut obj = SurfaceBuilder::new(m.positions, m.triangles)
        .material(material)
        .build()
        .unwrap();
    obj.fix_nodes_where(|x| x.truncate().length() > 0.95);
    obj
}

#[test]
fn a_loop_closing_around_a_polyp_detaches_it() {
    let mut rig = Rig::new(polyp_object());
    assert_eq!(components(&rig.obj), 1);
    let mut tool = Tool::loop_cautery(LoopCautery::new(0.3));
    let (mut c, mut f) = (ToolContact::new(), ToolForceModel::default());
    let mut cut_edges = 0;
    for i in 0..=300 {
        let pose = ToolPose {
            position: Vec3::new(0.0, 0.0, 0.261),
            orientation: Quat::IDENTITY,
            jaw: 1.0 - i as f32 / 300.0,
        };
        let (s, _) = rig.step(&mut [(&mut tool, &mut c, &mut f)], &[pose]);
        cut_edges = cut_edges.max(s[0].cutting_edges);
    }
    rig.finish();
    assert!(
        cut_edges >= 10,
        "most of the 20 wire edges cut at once: {cut_edges}"
    );
    assert_eq!(components(&rig.obj), 2, "{:?}", rig.cutter.counters());
    assert_eq!(tool.current_edges().len(), 20);
}

/// Closes a 0.3-radius loop round the polyp's stalk (radius 0.15) at z = 0.261 over
/// 300 steps, then holds it shut for 100; returns the wire's mean distance from the
/// axis at the end, the most edges cutting at once, and the primitives cut.
fn close_loop_on(obj: DeformableObject) -> (f32, usize, usize, Rig) {
    let mut rig = Rig::new(obj);
    let mut tool = Tool::loop_cautery(LoopCautery::new(0.3));
    let (mut c, mut f) = (ToolContact::new(), ToolForceModel::default());
    let mut cut_edges = 0;
    for i in 0..=400 {
        let pose = ToolPose {
            position: Vec3::new(0.0, 0.0, 0.261),
            orientation: Quat::IDENTITY,
            jaw: (1.0 - i as f32 / 300.0).max(0.0),
        };
        let (s, _) = rig.step(&mut [(&mut tool, &mut c, &mut f)], &[pose]);
        cut_edges = cut_edges.max(s[0].cutting_edges);
        let w = tool.wire().unwrap();
        assert!(w.positions.iter().chain(&w.velocities).all(|p| p.is_finite()));
    }
    let w = &tool.wire().unwrap().positions;
    let r = w.iter().map(|p| p.truncate().length()).sum::<f32>() / w.len() as f32;
    let cut = rig.cutter.counters().primitives_cut;
    (r, cut_edges, cut, rig)
}

#[test]
fn a_stiff_stalk_holds_the_loop_open_and_a_soft_one_lets_it_close() {
    let unbreakable = |stiffness| SpringMaterial {
        stiffness,
        breaking_force: 1e6,
        ..SpringMaterial::default()
    };
    let (r_stiff, cut_edges, cut, mut rig) = close_loop_on(polyp_with(unbreakable(1e4)));
    assert_eq!((cut_edges, cut), (0, 0), "an unbreakable stalk is never cut");
    rig.finish();
    assert_eq!(components(&rig.obj), 1);
    let (r_soft, soft_cut_edges, _, _) = close_loop_on(polyp_with(unbreakable(0.01)));
    assert_eq!(soft_cut_edges, 0);
    // The jaw drives the wire to 2 % of 0.3 = 0.006. The stiff stalk (radius 0.15)
    // holds it near its surface; the soft one lets it in much further.
    eprintln!("wire radius: stiff stalk {r_stiff}, soft stalk {r_soft}");
    assert!(r_stiff > 0.12, "stiff stalk: wire at r = {r_stiff}");
    assert!(r_stiff > 1.5 * r_soft, "stiff {r_stiff} against soft {r_soft}");
}

#[test]
fn a_loop_wire_under_absurd_loads_stays_finite() {
    let l = LoopCautery::new(1.0);
    let pose = ToolPose {
        jaw: 0.5,
        ..ToolPose::default()
    };
    let mut wire = l.initial_state(&pose);
    let n = wire.positions.len();
    for (f, k) in [
        (1e30, 0.0),
        (1.0, -1e30),
        (f32::MAX, f32::MAX),
        (f32::NAN, 0.0),
        (1.0, f32::INFINITY),
    ] {
        let load = WireLoad {
            forces: vec![Vec3::splat(f); n],
            stiffnesses: vec![glam::Mat3::from_diagonal(Vec3::splat(k)); n],
            at: wire.positions.clone(),
        };
        l.step_wire_loaded(&mut wire, &pose, 1e-3, &load);
        assert!(
            wire.positions
                .iter()
                .chain(&wire.velocities)
                .all(|p| p.is_finite()),
            "load {f} / {k}"
        );
    }
}

#[test]
fn a_released_edge_pushes_again_before_it_cuts() {
    // Sideways push up to the (capped) breaking force, then release: the uncapped
    // reaction it had reached must not let the next stroke cut at first touch.
    let mut rig = Rig::new(sheet_object(30, material(1.0)));
    let mut tool = Tool::scalpel(0.4);
    let (mut c, mut f) = (ToolContact::new(), ToolForceModel::default());
    for p in &line(Vec3::new(0.5, 0.3, 0.2), Vec3::new(0.5, 0.5, 0.2), 40) {
        rig.step(&mut [(&mut tool, &mut c, &mut f)], &[*p]);
    }
    assert_eq!(c.mode(0), EdgeMode::Push);
    c.release();
    tool.reacquire();
    let mut modes = Vec::new();
    for p in &line(Vec3::new(0.1, 0.23, 0.2), Vec3::new(0.4, 0.23, 0.2), 30) {
        rig.step(&mut [(&mut tool, &mut c, &mut f)], &[*p]);
        modes.push(c.mode(0));
    }
    let first = modes.iter().position(|&m| m != EdgeMode::Free).unwrap();
    assert_eq!(modes[first], EdgeMode::Push, "{modes:?}");
}

#[test]
fn a_loop_wire_follows_its_jaw_with_its_own_dynamics() {
    let l = LoopCautery::new(1.0);
    let mut tool = Tool::loop_cautery(l);
    let mut pose = ToolPose {
        jaw: 1.0,
        ..ToolPose::default()
    };
    tool.set_pose(pose, 1e-3);
    pose.jaw = 0.5;
    tool.set_pose(pose, 1e-3);
    // One millisecond after the jaw halves, the wire lags behind its target ...
    let r = |t: &Tool| t.wire().unwrap().positions[0].length();
    assert!(r(&tool) > 0.55, "{}", r(&tool));
    for _ in 0..100 {
        tool.set_pose(pose, 1e-3);
    }
    // ... and settles on it.
    assert!((r(&tool) - 0.5).abs() < 1e-3, "{}", r(&tool));
}

#[test]
fn tool_mesh_files_mark_active_edges_and_bad_ones_are_errors() {
    let text = "v 0 0 0\nv 0 0 -1\nv 1 0 -0.5\nv 0 1 0\nf 1 2 3\ng cut_edge\nl 1 2\ng push\nl 1 4 2\n";
    let (mesh, edges) = parse_tool_obj(text).unwrap();
    assert_eq!(mesh.triangles.len(), 1);
    assert_eq!(edges.len(), 3);
    assert_eq!(edges[0].behaviour, Behaviour::Cut);
    assert_eq!(edges[0].cut_direction, Vec3::X);
    assert!(edges[1..].iter().all(|e| e.behaviour == Behaviour::Push));
    let mut tool = Tool::from_mesh(mesh, edges);
    tool.set_pose(at(1.0, 2.0, 3.0), 1e-3);
    assert_eq!(tool.current_edges()[0].b, Vec3::new(1.0, 2.0, 2.0));
    assert!(matches!(
        parse_tool_obj("v 0 0 0\n"),
        Err(ToolMeshError::NoActiveEdge)
    ));
    assert!(matches!(
        parse_tool_obj("v 0 0 0\nl 1 7\n"),
        Err(ToolMeshError::Parse { line: 2, .. })
    ));
    assert!(matches!(
        parse_tool_obj("v 0 0 0\nv 1 0 0\nl 1 2 2\n"),
        Err(ToolMeshError::Parse { line: 3, .. })
    ));
}

#[test]
fn force_model_moves_a_fifth_of_the_way_and_evaluates_the_linear_model() {
    let mut m = ToolForceModel::default();
    let k = glam::Mat3::from_diagonal(Vec3::splat(-10.0));
    m.update(
        Some((Vec3::new(0.0, 0.0, 5.0), k, false)),
        Vec3::X,
        &ForceParameters::default(),
    );
    assert!((m.f0 - Vec3::new(0.0, 0.0, 1.0)).length() < 1e-6);
    assert!(m.touching && !m.cutting);
    // F(x) = F0 + K (x − x0)
    assert!((m.evaluate(Vec3::new(1.0, 0.0, 0.1)) - Vec3::new(0.0, 0.0, 0.8)).length() < 1e-5);
    m.update(None, Vec3::X, &ForceParameters::default());
    assert!(
        (m.f0.z - 0.8).abs() < 1e-6 && !m.touching,
        "fades, never jumps to zero"
    );
    m.update(
        Some((Vec3::splat(f32::NAN), k, true)),
        Vec3::X,
        &ForceParameters::default(),
    );
    assert!(m.f0.is_finite(), "a non-finite target is ignored");
}

#[test]
fn scissors_blades_open_symmetrically_and_close_towards_each_other() {
    let s = Scissors::new(2.0);
    let [(up, up_close), (lo, lo_close)] = s.local_blades(0.6);
    assert!((up.z - 0.3f32.sin()).abs() < 1e-6 && (lo.z + 0.3f32.sin()).abs() < 1e-6);
    assert!(up_close.dot(lo - up) > 0.0 && lo_close.dot(up - lo) > 0.0);
    assert!(up_close.dot(up).abs() < 1e-6);
    assert_eq!(s.clamp_jaw(3.0), s.jaw_max);
    assert_eq!(s.clamp_jaw(f32::NAN), s.jaw_max);
    assert!(s.local_between(Vec3::new(1.0, 0.0, 0.1), 0.6));
    assert!(!s.local_between(Vec3::new(1.0, 0.0, 0.5), 0.6));
    // Closing gives a cutting upper blade; opening does not.
    let mut tool = Tool::scissors(s);
    let pose = |jaw| ToolPose {
        jaw,
        ..ToolPose::default()
    };
    tool.set_pose(pose(0.6), 1e-3);
    tool.set_pose(pose(0.5), 1e-3);
    assert!(tool.current_edges()[0].may_cut && tool.jaw_rate() < 0.0);
    assert_eq!(tool.current_edges()[1].behaviour, Behaviour::Push);
    tool.set_pose(pose(0.7), 1e-3);
    assert!(!tool.current_edges()[0].may_cut);
}
