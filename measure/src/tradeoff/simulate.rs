//! One problem run by one integrator, the bisection for an explicit method's stability
//! limit, and the error against the reference.

use std::time::Instant;

use glam::{DVec3, Vec3};
use incise_core::dynamics::{Integrator, IntegratorParameters};
use incise_core::pipeline::Pipeline;
use incise_core::scene::Scene;

use super::problems::Problem;
use super::reference::ReferenceSystem;

/// The outcome of one simulated run.
pub(super) struct Outcome {
    /// Node positions at the end.
    pub(super) x: Vec<DVec3>,
    /// Node velocities at the end.
    pub(super) v: Vec<DVec3>,
    /// Wall time of the stepping loop (s).
    pub(super) seconds: f64,
    /// Why the run diverged (a rejected step, or a node far from where it started).
    pub(super) failure: Option<String>,
    /// Steps done before the end or the rejected step.
    pub(super) steps_done: u64,
}

/// Runs `p` for `steps` steps of `dt` with `integrator` on `pipeline`, timing only the
/// stepping loop.
pub(super) fn simulate(
    p: &Problem,
    integrator: Integrator,
    dt: f32,
    steps: u64,
    pipeline: &mut Pipeline,
) -> Outcome {
    let mut scene = Scene::new(
        integrator,
        IntegratorParameters {
            dt,
            viscous_drag: p.drag,
            ..Default::default()
        },
    );
    scene.set_gravity(p.gravity);
    scene.add_object(p.object.clone());
    let x0 = as_f64(p.object.nodes().positions());
    let (seconds, mut failure, done) = pipeline.run(|pl| step_timed(pl, &mut scene, steps));
    let o = &scene.objects()[0];
    let x = as_f64(o.nodes().positions());
    if failure.is_none()
        && let Some(i) = (0..x.len()).find(|&i| (x[i] - x0[i]).length() > 10.0)
    {
        failure = Some(format!("node {i} left the problem's region (|dx| > 10)"));
    }
    Outcome {
        v: as_f64(o.nodes().velocities()),
        x,
        seconds,
        failure,
        steps_done: done,
    }
}

/// Up to `steps` steps of `scene`, stopping at the first rejected one: the loop's wall
/// time (s), the rejection, and the steps done.
fn step_timed(pl: &mut Pipeline, scene: &mut Scene, steps: u64) -> (f64, Option<String>, u64) {
    let start = Instant::now();
    let mut failure = None;
    let mut done = 0;
    for _ in 0..steps {
        if let Err(e) = pl.step(scene) {
            failure = Some(e.to_string());
            break;
        }
        done += 1;
    }
    (start.elapsed().as_secs_f64(), failure, done)
}

fn as_f64(v: &[Vec3]) -> Vec<DVec3> {
    v.iter().map(|x| x.as_dvec3()).collect()
}

/// Bisection (in log dt) for the largest dt an explicit method survives the problem's
/// duration at (at most `cap` steps, at least `cap / 10`). Returns the limit and
/// whether the method was already unstable at the smallest dt tried (`dt_scale / 16`:
/// the limit is then only an upper bound).
pub(super) fn stability_limit(
    p: &Problem,
    integrator: Integrator,
    cap: u64,
    pipeline: &mut Pipeline,
) -> (f64, bool) {
    let scale = p.dt_scale() as f64;
    let stable = |dt: f64, pl: &mut Pipeline| {
        let steps = ((p.duration / dt).ceil() as u64).clamp(cap / 10, cap);
        simulate(p, integrator, dt as f32, steps, pl).failure.is_none()
    };
    let (mut lo, mut hi) = (scale / 16.0, scale * 64.0);
    if !stable(lo, pipeline) {
        return (lo, true);
    }
    if stable(hi, pipeline) {
        return (hi, false);
    }
    for _ in 0..12 {
        let mid = (lo * hi).sqrt();
        if stable(mid, pipeline) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo, false)
}

/// The largest distance of a mobile node in `x` from the reference's position.
pub(super) fn max_error(p: &Problem, r: &ReferenceSystem, x: &[DVec3]) -> f64 {
    (0..x.len())
        .filter(|&i| p.object.nodes().inv_masses()[i] > 0.0)
        .map(|i| (x[i] - r.x[i]).length())
        .fold(0.0, f64::max)
}
