//! Explicit integrators: explicit Euler, semi-implicit (symplectic) Euler, RK2, RK4.
//!
//! Each computes the new state and checks it is finite before writing it, so a
//! rejected step leaves the state untouched. Nodes with inverse mass 0 never move.

use glam::Vec3;
use rayon::prelude::*;

use crate::dynamics::forces::{
    ForceModel, ForceRun, ForceScratch, NODE_CHUNK, accumulate_forces, semi_implicit_fused,
};
use crate::dynamics::integrator::ForceAccumulation;
use crate::dynamics::workspace::DynamicsWorkspace;

pub use crate::dynamics::forces::State;
pub(crate) use crate::dynamics::forces::mobile;

/// Why an explicit kernel rejected its step: the first non-finite node and which field.
pub use crate::dynamics::error::Rejection;

/// One explicit Euler step: `x += dt v; v += dt w f(x, v)`.
pub fn explicit_euler(
    model: &ForceModel<'_>,
    method: ForceAccumulation,
    s: State<'_>,
    dt: f32,
    ws: &mut DynamicsWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<(), Rejection> {
    let w = s.w;
    let bad = accumulate_forces(
        model,
        ForceRun { method, pool },
        s.x,
        s.v,
        s.f,
        &mut ws.spring_forces,
        |i, f, x, v| (v + f * (dt * w[i])).is_finite() && (x + v * (dt * mobile(w[i]))).is_finite(),
    );
    if let Some(i) = bad {
        return Err(Rejection::at(i, "velocity"));
    }
    explicit_update(s, dt, pool);
    Ok(())
}

/// The update pass of [`explicit_euler`]: `x += dt v; v += dt w f`, in parallel over
/// node chunks.
fn explicit_update(s: State<'_>, dt: f32, pool: &rayon::ThreadPool) {
    let (f, w) = (&*s.f, s.w);
    pool.install(|| {
        s.x.par_chunks_mut(NODE_CHUNK)
            .zip(s.v.par_chunks_mut(NODE_CHUNK))
            .enumerate()
            .for_each(|(c, (xc, vc))| {
                let base = c * NODE_CHUNK;
                for k in 0..xc.len() {
                    let i = base + k;
                    let wi = w[i];
                    xc[k] += vc[k] * (dt * mobile(wi));
                    vc[k] += f[i] * (dt * wi);
                }
            })
    });
}

/// One semi-implicit (symplectic) Euler step: `v += dt w f(x, v); x += dt v`.
///
/// This is the hot path the benches measure. With linear springs, the spring-scratch
/// method and a signed incidence, the update is fused into the force gather
/// (`semi_implicit_fused`: each node's state is read and written once); otherwise one
/// force pass (which also checks the candidate state) and one streaming update pass.
/// Both give the same bits.
pub fn semi_implicit_euler(
    model: &ForceModel<'_>,
    method: ForceAccumulation,
    s: State<'_>,
    dt: f32,
    spring_scratch: &mut ForceScratch,
    pool: &rayon::ThreadPool,
) -> Result<(), Rejection> {
    let w = s.w;
    let fused = State {
        x: &mut *s.x,
        v: &mut *s.v,
        f: &mut *s.f,
        w,
    };
    if let Some(r) = semi_implicit_fused(model, ForceRun { method, pool }, fused, dt, spring_scratch) {
        return r.map_err(|i| Rejection::at(i, "velocity"));
    }
    let bad = accumulate_forces(
        model,
        ForceRun { method, pool },
        s.x,
        s.v,
        s.f,
        spring_scratch,
        |i, f, x, v| {
            let vn = v + f * (dt * w[i]);
            vn.is_finite() && (x + vn * (dt * mobile(w[i]))).is_finite()
        },
    );
    if let Some(i) = bad {
        return Err(Rejection::at(i, "velocity"));
    }
    semi_implicit_update(s, dt, pool);
    Ok(())
}

/// The streaming update pass of [`semi_implicit_euler`] where it is not fused:
/// `v += dt w f; x += dt v`, in parallel over node chunks.
fn semi_implicit_update(s: State<'_>, dt: f32, pool: &rayon::ThreadPool) {
    let (f, w) = (&*s.f, s.w);
    pool.install(|| {
        s.x.par_chunks_mut(NODE_CHUNK)
            .zip(s.v.par_chunks_mut(NODE_CHUNK))
            .enumerate()
            .for_each(|(c, (xc, vc))| {
                let base = c * NODE_CHUNK;
                let (fc, wc) = (&f[base..base + xc.len()], &w[base..base + xc.len()]);
                for k in 0..xc.len() {
                    let vn = vc[k] + fc[k] * (dt * wc[k]);
                    vc[k] = vn;
                    xc[k] += vn * (dt * mobile(wc[k]));
                }
            })
    });
}

/// Forces at `(x, v)` into `f`; rejects a non-finite force.
fn stage(
    model: &ForceModel<'_>,
    method: ForceAccumulation,
    x: &[Vec3],
    v: &[Vec3],
    f: &mut [Vec3],
    scratch: &mut ForceScratch,
    pool: &rayon::ThreadPool,
) -> Result<(), Rejection> {
    match accumulate_forces(
        model,
        ForceRun { method, pool },
        x,
        v,
        f,
        scratch,
        |_, f, _, _| f.is_finite(),
    ) {
        Some(i) => Err(Rejection::at(i, "force")),
        None => Ok(()),
    }
}

/// Writes `(xt, vt)` into the state after checking every entry is finite.
fn commit(s: State<'_>, xt: &[Vec3], vt: &[Vec3], pool: &rayon::ThreadPool) -> Result<(), Rejection> {
    let bad = pool.install(|| {
        xt.par_chunks(NODE_CHUNK)
            .zip(vt.par_chunks(NODE_CHUNK))
            .enumerate()
            .filter_map(|(c, (xc, vc))| {
                (0..xc.len())
                    .find(|&k| !xc[k].is_finite() || !vc[k].is_finite())
                    .map(|k| {
                        (
                            c * NODE_CHUNK + k,
                            if xc[k].is_finite() { "velocity" } else { "position" },
                        )
                    })
            })
            .min()
    });
    if let Some(b) = bad {
        return Err(Rejection::at(b.0, b.1));
    }
    s.x.copy_from_slice(xt);
    s.v.copy_from_slice(vt);
    Ok(())
}

/// Forces at the trial state `(ws.xt, ws.vt)` into `ws.f`; rejects a non-finite force.
fn trial_stage(
    model: &ForceModel<'_>,
    method: ForceAccumulation,
    ws: &mut DynamicsWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<(), Rejection> {
    stage(
        model,
        method,
        &ws.xt,
        &ws.vt,
        &mut ws.f,
        &mut ws.spring_forces,
        pool,
    )
}

/// One explicit midpoint (RK2) step.
pub fn rk2(
    model: &ForceModel<'_>,
    method: ForceAccumulation,
    s: State<'_>,
    dt: f32,
    ws: &mut DynamicsWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<(), Rejection> {
    let n = s.x.len();
    ws.ensure_nodes(n);
    let w = s.w;
    stage(model, method, s.x, s.v, s.f, &mut ws.spring_forces, pool)?;
    let h = 0.5 * dt;
    for i in 0..n {
        let m = mobile(w[i]);
        ws.xt[i] = s.x[i] + s.v[i] * (h * m);
        ws.vt[i] = s.v[i] + s.f[i] * (h * w[i]);
    }
    trial_stage(model, method, ws, pool)?;
    for i in 0..n {
        let m = mobile(w[i]);
        ws.dx[i] = s.x[i] + ws.vt[i] * (dt * m);
        ws.dv[i] = s.v[i] + ws.f[i] * (dt * w[i]);
    }
    commit(s, &ws.dx, &ws.dv, pool)
}

/// One classical fourth-order Runge–Kutta step: the first slope at the state, two
/// midpoint slopes, the end slope, then the weighted sum committed.
pub fn rk4(
    model: &ForceModel<'_>,
    method: ForceAccumulation,
    s: State<'_>,
    dt: f32,
    ws: &mut DynamicsWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<(), Rejection> {
    ws.ensure_nodes(s.x.len());
    let h = 0.5 * dt;
    stage(model, method, s.x, s.v, s.f, &mut ws.spring_forces, pool)?;
    rk4_first(&s, ws, h);
    for (weight, next) in [(2.0f32, h), (2.0, dt)] {
        trial_stage(model, method, ws, pool)?;
        rk4_middle(&s, ws, weight, next);
    }
    trial_stage(model, method, ws, pool)?;
    rk4_last(&s, ws, dt / 6.0);
    commit(s, &ws.xt, &ws.vt, pool)
}

/// RK4's first slope (forces in `s.f`): the sums `(dx, dv)` start at it and the trial
/// state is the state `h` along it.
fn rk4_first(s: &State<'_>, ws: &mut DynamicsWorkspace, h: f32) {
    let w = s.w;
    for i in 0..s.x.len() {
        let (m, a) = (mobile(w[i]), s.f[i] * w[i]);
        ws.dx[i] = s.v[i] * m;
        ws.dv[i] = a;
        ws.xt[i] = s.x[i] + s.v[i] * (h * m);
        ws.vt[i] = s.v[i] + a * h;
    }
}

/// A midpoint slope of RK4 (forces in `ws.f`): added to the sums with `weight`, and
/// the next trial state is the state `next` along it.
fn rk4_middle(s: &State<'_>, ws: &mut DynamicsWorkspace, weight: f32, next: f32) {
    let w = s.w;
    for i in 0..s.x.len() {
        let (m, a) = (mobile(w[i]), ws.f[i] * w[i]);
        let vt = ws.vt[i] * m;
        ws.dx[i] += vt * weight;
        ws.dv[i] += a * weight;
        ws.xt[i] = s.x[i] + vt * next;
        ws.vt[i] = s.v[i] + a * next;
    }
}

/// RK4's end slope (forces in `ws.f`) added to the sums, and the new state, `sixth`
/// (`dt / 6`) along them, into `(ws.xt, ws.vt)`.
fn rk4_last(s: &State<'_>, ws: &mut DynamicsWorkspace, sixth: f32) {
    let w = s.w;
    for i in 0..s.x.len() {
        let (m, a) = (mobile(w[i]), ws.f[i] * w[i]);
        let dx = ws.dx[i] + ws.vt[i] * m;
        let dv = ws.dv[i] + a;
        ws.xt[i] = s.x[i] + dx * sixth;
        ws.vt[i] = s.v[i] + dv * sixth;
    }
}
