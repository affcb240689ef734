//! Quasi-static relaxation: nodes move towards static equilibrium with no inertia.
//!
//! Each node update is `x_i += ω f_i / D_i`, with `D_i` the sum of the tangent
//! stiffnesses of its springs (a Jacobi / Gauss–Seidel step on the static equilibrium
//! `f(x) = 0`). [`quasi_static`] sweeps every node in parallel (Jacobi);
//! [`ordered_quasi_static`] visits nodes breadth first from the contact nodes and stops
//! spreading where the displacement falls below a threshold, as the paper's ordered
//! method (its Table 7 counts the nodes updated). Velocities are set to zero: a
//! quasi-static state carries none.

use glam::Vec3;
use rayon::prelude::*;

use crate::dynamics::explicit::{Rejection, State, mobile};
use crate::dynamics::forces::{ForceModel, ForceRun, NODE_CHUNK, accumulate_forces};
use crate::dynamics::integrator::{ForceAccumulation, IntegratorParameters};
use crate::dynamics::workspace::DynamicsWorkspace;

/// Per-node stiffness sum `D_i` at the current state into `diag`.
fn stiffness_diagonal(model: &ForceModel<'_>, x: &[Vec3], diag: &mut Vec<f32>) {
    diag.resize(x.len(), 0.0);
    for (i, d) in diag.iter_mut().enumerate() {
        let mut sum = 0.0f32;
        for &s in model.row(i) {
            let s = s as usize;
            let [a, b] = model.endpoints()[s];
            let l = (x[b as usize] - x[a as usize]).length();
            let (l0, _, _) = model.material(s);
            sum += model.tension_tangent(s, l - l0).1.max(0.0);
        }
        *d = sum;
    }
}

/// `quasi_static_iterations` Jacobi sweeps over every mobile node; returns the number
/// of node updates made.
pub fn quasi_static(
    model: &ForceModel<'_>,
    method: ForceAccumulation,
    s: State<'_>,
    p: &IntegratorParameters,
    ws: &mut DynamicsWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<usize, Rejection> {
    let n = s.x.len();
    ws.ensure_nodes(n);
    ws.xt.copy_from_slice(s.x);
    ws.vt.iter_mut().for_each(|v| *v = Vec3::ZERO);
    stiffness_diagonal(model, s.x, &mut ws.diag);
    let omega = p.quasi_static_relaxation;
    let w = s.w;
    let mut updates = 0;
    for _ in 0..p.quasi_static_iterations {
        let bad = accumulate_forces(
            model,
            ForceRun { method, pool },
            &ws.xt,
            &ws.vt,
            &mut ws.f,
            &mut ws.spring_forces,
            |_, f, _, _| f.is_finite(),
        );
        if let Some(i) = bad {
            return Err(Rejection::at(i, "force"));
        }
        jacobi_sweep(ws, w, omega, pool);
        updates += (0..n).filter(|&i| w[i] > 0.0 && ws.diag[i] > 0.0).count();
    }
    commit_static(s, &ws.xt)?;
    Ok(updates)
}

/// One Jacobi update of the trial positions `ws.xt` from the forces `ws.f`:
/// `x_i += ω f_i / D_i` at mobile nodes with a positive stiffness sum.
fn jacobi_sweep(ws: &mut DynamicsWorkspace, w: &[f32], omega: f32, pool: &rayon::ThreadPool) {
    let (f, diag) = (&ws.f, &ws.diag);
    pool.install(|| {
        ws.xt.par_chunks_mut(NODE_CHUNK).enumerate().for_each(|(c, xc)| {
            for (k, x) in xc.iter_mut().enumerate() {
                let i = c * NODE_CHUNK + k;
                if diag[i] > 0.0 {
                    *x += f[i] * (omega * mobile(w[i]) / diag[i]);
                }
            }
        })
    });
}

/// Ordered quasi-static: Gauss–Seidel sweeps breadth first from `contacts` (every
/// mobile node in index order when there is none), spreading to a node's neighbours
/// only while its displacement is at least `quasi_static_threshold`. Returns the number
/// of distinct nodes updated. Contact indices out of range are ignored.
pub fn ordered_quasi_static(
    model: &ForceModel<'_>,
    s: State<'_>,
    contacts: &[u32],
    p: &IntegratorParameters,
    ws: &mut DynamicsWorkspace,
) -> Result<usize, Rejection> {
    let n = s.x.len();
    ws.ensure_nodes(n);
    ws.xt.copy_from_slice(s.x);
    if ws.mark.len() != n {
        ws.mark.clear();
        ws.mark.resize(n, 0);
        ws.mark_epoch = 0;
    }
    // `dv` doubles as the "updated this step" marker (x component 1.0).
    ws.dv.iter_mut().for_each(|v| *v = Vec3::ZERO);
    let sweep = OrderedSweep {
        model,
        w: s.w,
        omega: p.quasi_static_relaxation,
        threshold: p.quasi_static_threshold,
    };
    let mut distinct = 0usize;
    for _ in 0..p.quasi_static_iterations {
        let stamp = sweep.seed(ws, contacts);
        distinct += sweep.run(ws, stamp)?;
    }
    commit_static(s, &ws.xt)?;
    Ok(distinct)
}

/// What one breadth-first Gauss–Seidel sweep of [`ordered_quasi_static`] reads: the
/// model, the inverse masses, the relaxation factor and the spreading threshold.
struct OrderedSweep<'a> {
    model: &'a ForceModel<'a>,
    w: &'a [f32],
    omega: f32,
    threshold: f32,
}

impl OrderedSweep<'_> {
    /// Starts a sweep: a fresh mark stamp (the marks cleared when it wraps) and the
    /// queue seeded with the in-range `contacts` (every node when there is none),
    /// marked. Returns the stamp.
    fn seed(&self, ws: &mut DynamicsWorkspace, contacts: &[u32]) -> u32 {
        let n = ws.mark.len();
        ws.mark_epoch = ws.mark_epoch.wrapping_add(1);
        if ws.mark_epoch == 0 {
            ws.mark.iter_mut().for_each(|m| *m = 0);
            ws.mark_epoch = 1;
        }
        let stamp = ws.mark_epoch;
        ws.queue.clear();
        if contacts.is_empty() {
            ws.queue.extend(0..n as u32);
        } else {
            ws.queue
                .extend(contacts.iter().copied().filter(|&c| (c as usize) < n));
        }
        for &c in &ws.queue {
            ws.mark[c as usize] = stamp;
        }
        stamp
    }

    /// Relaxes the queued nodes in order, queueing the unmarked neighbours of each node
    /// that moved at least the threshold; returns how many nodes it updated for the
    /// first time this step.
    fn run(&self, ws: &mut DynamicsWorkspace, stamp: u32) -> Result<usize, Rejection> {
        let mut distinct = 0usize;
        let mut head = 0;
        while head < ws.queue.len() {
            let i = ws.queue[head] as usize;
            head += 1;
            let Some(step) = self.relax(ws, i)? else {
                continue;
            };
            if ws.dv[i].x == 0.0 {
                ws.dv[i].x = 1.0;
                distinct += 1;
            }
            if step.length() >= self.threshold {
                self.spread(ws, i, stamp);
            }
        }
        Ok(distinct)
    }

    /// Moves mobile node `i` of `ws.xt` by `ω f_i / D_i`; returns the step, or `None`
    /// where the node is fixed or has no stiffness.
    fn relax(&self, ws: &mut DynamicsWorkspace, i: usize) -> Result<Option<Vec3>, Rejection> {
        if self.w[i] <= 0.0 {
            return Ok(None);
        }
        let (f, d) = node_static_force(self.model, &ws.xt, i);
        if d <= 0.0 {
            return Ok(None);
        }
        let step = f * (self.omega / d);
        if !step.is_finite() {
            return Err(Rejection::at(i, "position"));
        }
        ws.xt[i] += step;
        Ok(Some(step))
    }

    /// Queues (and marks) node `i`'s neighbours not yet marked with `stamp`.
    fn spread(&self, ws: &mut DynamicsWorkspace, i: usize, stamp: u32) {
        let model = self.model;
        for &sp in model.row(i) {
            let [a, b] = model.endpoints()[sp as usize];
            let j = (a ^ b ^ i as u32) as usize;
            if ws.mark[j] != stamp {
                ws.mark[j] = stamp;
                ws.queue.push(j as u32);
            }
        }
    }
}

/// Static force (springs and gravity, no damping) on node `i`, and its stiffness sum.
fn node_static_force(model: &ForceModel<'_>, x: &[Vec3], i: usize) -> (Vec3, f32) {
    let xi = x[i];
    let mut f = model.gravity() * model.masses()[i];
    let mut d = 0.0f32;
    for &s in model.row(i) {
        let s = s as usize;
        let [a, b] = model.endpoints()[s];
        let j = (a ^ b ^ i as u32) as usize;
        let dx = x[j] - xi;
        let l2 = dx.length_squared();
        let l = l2.sqrt();
        let inv = if l2 > 0.0 { 1.0 / l } else { 0.0 };
        let (l0, _, _) = model.material(s);
        let (t, k) = model.tension_tangent(s, l - l0);
        f += dx * (inv * t);
        d += k.max(0.0);
    }
    (f, d)
}

/// Writes relaxed positions (checked finite) and zero velocities.
fn commit_static(s: State<'_>, xt: &[Vec3]) -> Result<(), Rejection> {
    if let Some(i) = xt.iter().position(|x| !x.is_finite()) {
        return Err(Rejection::at(i, "position"));
    }
    s.x.copy_from_slice(xt);
    s.v.iter_mut().for_each(|v| *v = Vec3::ZERO);
    Ok(())
}
