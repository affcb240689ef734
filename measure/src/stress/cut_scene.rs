//! The cut run's scene: the object with its masses scaled and its base held, the
//! generated stroke, and the stroke split into interaction loops (the rules are in the
//! module docs of [`super`]).

use glam::{Quat, Vec3};
use incise_core::dynamics::{Integrator, IntegratorParameters};
use incise_core::mesh::{DeformableObject, SpringMaterial};
use incise_core::scene::Scene;
use incise_core::sim::Pose;

use super::cut_options::{CutRunError, StrokePoint};

/// The scene both runs step: `obj` alone, viscous drag 20/s, gravity −9.81 along z.
pub(super) fn stress_scene(integrator: Integrator, dt: f32, obj: DeformableObject) -> Scene {
    let mut params = IntegratorParameters::with_dt(dt);
    params.viscous_drag = 20.0;
    let mut scene = Scene::new(integrator, params);
    scene.set_gravity(Vec3::new(0.0, 0.0, -9.81));
    scene.add_object(obj);
    scene
}

/// The bounding box `(lo, hi)` of `p`.
pub(super) fn bbox(p: &[Vec3]) -> (Vec3, Vec3) {
    p.iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        })
}

/// The mean rest length of the object's edges.
pub(super) fn mean_edge(obj: &DeformableObject) -> f32 {
    let r = obj.nodes().rest_positions();
    let e = obj.topology().edges();
    let sum: f64 = e
        .iter()
        .map(|e| (r[e[0] as usize] - r[e[1] as usize]).length() as f64)
        .sum();
    (sum / e.len().max(1) as f64) as f32
}

/// Scales every mass by one factor (≥ 1) so that each node meets
/// `25·deg·k·dt² + 2·c·deg·dt ≤ m`.
pub(super) fn scale_masses(obj: &mut DeformableObject, material: SpringMaterial, dt: f32) {
    let n = obj.nodes().len();
    let mut deg = vec![0u32; n];
    for e in obj.springs().endpoints() {
        deg[e[0] as usize] += 1;
        deg[e[1] as usize] += 1;
    }
    let (k, c) = (material.stiffness as f64, material.damping as f64);
    let dt = dt as f64;
    let m = obj.nodes().masses();
    let factor = (0..n)
        .filter(|&i| m[i] > 0.0)
        .map(|i| (25.0 * deg[i] as f64 * k * dt * dt + 2.0 * c * deg[i] as f64 * dt) / m[i] as f64)
        .fold(1.0f64, f64::max);
    if factor > 1.0 {
        let scaled: Vec<f32> = m.iter().map(|&x| (x as f64 * factor) as f32).collect();
        obj.nodes_mut().set_masses(&scaled);
    }
}

/// Fixes the bottom 10 % of the box `(lo, hi)` by rest z, or the first tenth along x of a
/// flat mesh (height under 5 % of the diagonal).
pub(super) fn hold_base(obj: &mut DeformableObject, (lo, hi): (Vec3, Vec3)) {
    let diag = (hi - lo).length();
    if hi.z - lo.z > 0.05 * diag {
        let floor = lo.z + 0.1 * (hi.z - lo.z);
        obj.fix_nodes_where(|x| x.z <= floor);
    } else {
        let edge = lo.x + 0.1 * (hi.x - lo.x);
        obj.fix_nodes_where(|x| x.x <= edge);
    }
}

/// The default blade length: half the box's height (at least 10 % of its diagonal), plus
/// the 2 % of the diagonal the generated stroke starts above the box.
pub(super) fn default_blade_length((lo, hi): (Vec3, Vec3)) -> f32 {
    let diag = (hi - lo).length();
    let depth = (0.5 * (hi.z - lo.z)).max(0.1 * diag);
    depth + 0.02 * diag
}

/// The generated scalpel stroke across the box `(lo, hi)` at jaw `jaw`.
pub(super) fn generated_stroke((lo, hi): (Vec3, Vec3), jaw: f32) -> Vec<StrokePoint> {
    // Slightly oblique in y, so that the blade does not run along a grid line of a
    // structured mesh (vertex and edge hits re-mesh nothing).
    let diag = (hi - lo).length();
    let (w, z) = (hi.x - lo.x, hi.z + 0.02 * diag);
    let (y0, y1) = (lo.y + 0.4937 * (hi.y - lo.y), lo.y + 0.5263 * (hi.y - lo.y));
    let upright = |x: f32, y: f32| StrokePoint {
        pose: Pose {
            position: Vec3::new(x, y, z),
            orientation: Quat::IDENTITY,
        },
        jaw,
    };
    vec![upright(lo.x - 0.02 * w, y0), upright(hi.x + 0.02 * w, y1)]
}

/// Checks that a given stroke has two samples or more, each a finite pose with a unit
/// quaternion (within 1e-3) and a finite jaw.
pub(super) fn check_stroke(stroke: &[StrokePoint]) -> Result<(), CutRunError> {
    if stroke.len() < 2 {
        return Err(CutRunError::StrokeTooShort(stroke.len()));
    }
    let bad = |s: &StrokePoint| {
        let (p, q) = (s.pose.position, s.pose.orientation);
        !(p.is_finite() && q.is_finite() && (q.length() - 1.0).abs() <= 1e-3 && s.jaw.is_finite())
    };
    match stroke.iter().position(bad) {
        Some(i) => Err(CutRunError::StrokeSample(i)),
        None => Ok(()),
    }
}

/// Splits each segment so that the blade's ends move at most `step` per pose (position
/// and jaw linear, orientation slerped).
pub(super) fn subdivide(poses: &[StrokePoint], blade: f32, step: f32) -> Vec<StrokePoint> {
    let tip = |p: &Pose| p.position + p.orientation * (-Vec3::Z) * blade;
    let mut out = vec![poses[0]];
    for w in poses.windows(2) {
        let (StrokePoint { pose: a, jaw: ja }, StrokePoint { pose: b, jaw: jb }) = (w[0], w[1]);
        let travel = (b.position - a.position)
            .length()
            .max((tip(&b) - tip(&a)).length());
        let n = ((travel / step.max(1e-12)).ceil() as usize).clamp(1, 100_000);
        for k in 1..=n {
            let s = k as f32 / n as f32;
            out.push(StrokePoint {
                pose: Pose {
                    position: a.position.lerp(b.position, s),
                    orientation: a.orientation.slerp(b.orientation, s).normalize(),
                },
                jaw: ja + (jb - ja) * s,
            });
        }
    }
    out
}
