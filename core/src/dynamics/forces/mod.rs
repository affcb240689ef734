//! Spring force accumulation: a parallel gather per node over the node→spring CSR, so
//! every node's sum is formed in one fixed order and 1 or N threads give the same bits.
//!
//! Two strategies ([`ForceAccumulation`]): recompute each spring from both of its ends
//! ([`ForceAccumulation::NodeGather`]), or compute each spring once into a scratch
//! column and gather it ([`ForceAccumulation::SpringScratch`]): a node sums the scratch
//! forces of the springs it is the first end of, then subtracts the sum of those it is
//! the second end of (see `row_sum`). When every spring is
//! linear the spring pass is a specialised block kernel, runtime-dispatched (through
//! `pulp`) to the widest SIMD level the CPU has; it gives the same bits as the scalar
//! build (no FMA, only correctly rounded operations). With a signed incidence
//! ([`signed_incidence`], cached per topology epoch by [`crate::dynamics::step_object`])
//! the gather streams one column, already split by end, instead of re-reading each
//! spring's endpoints.

use glam::{Mat4, Vec3, Vec3A, Vec4};
use rayon::prelude::*;

use crate::dynamics::integrator::ForceAccumulation;
use crate::mesh::springs::{SpringLaw, SpringSet};
use crate::mesh::topology::Csr;

mod fused;
mod incidence;
mod kernels;
mod window;

pub(crate) use fused::semi_implicit_fused;
pub use incidence::{SignedIncidence, signed_incidence};
use kernels::*;
pub use window::SpringWindow;
use window::*;

/// Nodes per parallel task of the node passes.
pub(crate) const NODE_CHUNK: usize = 2048;
/// Springs per parallel task of the spring pass.
pub(crate) const SPRING_CHUNK: usize = 4096;

/// Scratch memory of the force pass, reused across calls (grown, never shrunk).
#[derive(Clone, Debug, Default)]
pub struct ForceScratch {
    /// Per-spring forces on each spring's first endpoint (or the windowed pass's rings).
    springs: Vec<Vec3A>,
    /// The state packed for the linear spring kernel: per node `[x, 0]` and `[v, 0]` as
    /// two 16-byte lanes (one 32-byte load pair per endpoint instead of four unaligned
    /// 12-byte ones). The fused semi-implicit step also restores a rejected step from it.
    state: Vec<[Vec4; 2]>,
}

impl ForceScratch {
    /// Empty scratch (grows on first use).
    pub fn new() -> Self {
        Self::default()
    }
}

/// A read-only view of everything the force pass needs besides the state.
#[derive(Clone, Copy, Debug)]
pub struct ForceModel<'a> {
    endpoints: &'a [[u32; 2]],
    rest: &'a [f32],
    stiffness: &'a [f32],
    damping: &'a [f32],
    laws: &'a [SpringLaw],
    linear: bool,
    offsets: &'a [u32],
    items: &'a [u32],
    masses: &'a [f32],
    gravity: Vec3,
    drag: f32,
    signed: Option<&'a SignedIncidence>,
    window: Option<&'a SpringWindow>,
    simd: bool,
}

impl<'a> ForceModel<'a> {
    /// A view over `springs`, their incidence `node_springs`, per-node `masses`, the
    /// gravity acceleration and the viscous drag per unit mass.
    pub fn new(
        springs: &'a SpringSet,
        node_springs: &'a Csr,
        masses: &'a [f32],
        gravity: Vec3,
        drag: f32,
    ) -> Self {
        Self {
            endpoints: springs.endpoints(),
            rest: springs.rest_lengths(),
            stiffness: springs.stiffnesses(),
            damping: springs.dampings(),
            laws: springs.laws(),
            linear: springs.all_linear(),
            offsets: node_springs.offsets(),
            items: node_springs.items(),
            masses,
            gravity,
            drag,
            signed: None,
            window: None,
            simd: true,
        }
    }

    /// The same view, with the windowed force pass planned by `window` (from
    /// [`SpringWindow::new`] on this model's springs): used with a signed incidence,
    /// it computes the springs tile by tile into a small ring that stays in cache,
    /// instead of a full per-spring column written and read back. The same bits.
    /// Ignored when the plan's node count does not match.
    pub fn with_spring_window(mut self, window: &'a SpringWindow) -> Self {
        if window.prefix.len() == self.masses.len() + 1
            && window
                .prefix
                .last()
                .is_some_and(|&m| m as usize == self.endpoints.len())
        {
            self.window = Some(window);
        }
        self
    }

    /// The same view, gathering through `signed`, the signed incidence of the CSR this
    /// model was built with (from [`signed_incidence`]): each node's springs split by
    /// which end the node is, so the gather streams one column instead of looking up
    /// each spring's endpoints. Ignored when its sizes do not match the CSR's.
    pub fn with_signed_incidence(mut self, signed: &'a SignedIncidence) -> Self {
        if signed.springs.len() == self.items.len() && signed.split.len() + 1 == self.offsets.len() {
            self.signed = Some(signed);
        }
        self
    }

    /// Node `i`'s springs through `signed`: those it is the first end of, then those
    /// it is the second end of.
    #[inline(always)]
    fn signed_row(&self, signed: &'a SignedIncidence, i: usize) -> (&'a [u32], &'a [u32]) {
        let (a, m, b) = (
            self.offsets[i] as usize,
            signed.split[i] as usize,
            self.offsets[i + 1] as usize,
        );
        (&signed.springs[a..m], &signed.springs[m..b])
    }

    /// The same view with the runtime-dispatched wide-SIMD spring kernel switched on
    /// (the default) or off. Off, the spring pass is compiled for the build target
    /// only (SSE2 on x86-64). Both give the same bits: the kernel uses no fused
    /// multiply-add and only correctly rounded operations.
    pub fn with_simd(mut self, on: bool) -> Self {
        self.simd = on;
        self
    }

    /// Number of nodes.
    #[inline]
    pub fn node_count(&self) -> usize {
        self.masses.len()
    }

    /// Springs incident to node `i`.
    #[inline]
    pub(crate) fn row(&self, i: usize) -> &'a [u32] {
        &self.items[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// Endpoints of every spring.
    #[inline]
    pub(crate) fn endpoints(&self) -> &'a [[u32; 2]] {
        self.endpoints
    }

    /// Tension and its derivative for spring `s` at extension `d`.
    #[inline]
    pub(crate) fn tension_tangent(&self, s: usize, d: f32) -> (f32, f32) {
        let (k, l0) = (self.stiffness[s], self.rest[s]);
        if self.linear {
            (k * d, k)
        } else {
            let law = self.laws[s];
            (law.tension(k, l0, d), law.tangent(k, l0, d))
        }
    }

    /// Rest length, stiffness and damping of spring `s`.
    #[inline]
    pub(crate) fn material(&self, s: usize) -> (f32, f32, f32) {
        (self.rest[s], self.stiffness[s], self.damping[s])
    }

    /// Gravity acceleration.
    #[inline]
    pub(crate) fn gravity(&self) -> Vec3 {
        self.gravity
    }

    /// Masses.
    #[inline]
    pub(crate) fn masses(&self) -> &'a [f32] {
        self.masses
    }

    /// Viscous drag per unit mass.
    #[inline]
    pub(crate) fn drag(&self) -> f32 {
        self.drag
    }

    /// Force of spring `s` on the end at `xi` (velocity `vi`) from the other end.
    #[inline(always)]
    fn spring_on(&self, s: usize, xi: Vec3, vi: Vec3, xj: Vec3, vj: Vec3, linear: bool) -> Vec3 {
        let d = xj - xi;
        let l2 = d.length_squared();
        let l = l2.sqrt();
        // Zero-length spring: no direction, no force (and no NaN).
        let inv_l = if l2 > 0.0 { 1.0 / l } else { 0.0 };
        let n = d * inv_l;
        let ext = l - self.rest[s];
        let t = if linear {
            self.stiffness[s] * ext
        } else {
            self.laws[s].tension(self.stiffness[s], self.rest[s], ext)
        };
        n * (t + self.damping[s] * (vj - vi).dot(n))
    }

    /// External force (gravity and drag) on node `i`.
    #[inline(always)]
    fn external(&self, i: usize, vi: Vec3) -> Vec3 {
        (self.gravity - vi * self.drag) * self.masses[i]
    }

    /// Total force on node `i`, recomputing each incident spring.
    #[inline(always)]
    fn node_gather(&self, i: usize, x: &[Vec3], v: &[Vec3], linear: bool) -> Vec3 {
        let (xi, vi) = (x[i], v[i]);
        let mut f = self.external(i, vi);
        let iu = i as u32;
        for &s in self.row(i) {
            let s = s as usize;
            let [a, b] = self.endpoints[s];
            let j = (a ^ b ^ iu) as usize;
            f += self.spring_on(s, xi, vi, x[j], v[j], linear);
        }
        f
    }
}

/// Computes the total force (springs, damping along springs, gravity, drag) on every
/// node of state `(x, v)` into `out`, with `run`'s method on its pool, and returns the first node
/// for which `accept(node, force, x, v)` is false (used to reject a step before any
/// state is written). `scratch` holds per-spring forces and the packed state for
/// [`ForceAccumulation::SpringScratch`] (resized only when the object grows).
pub fn accumulate_forces<C>(
    model: &ForceModel<'_>,
    run: ForceRun<'_>,
    x: &[Vec3],
    v: &[Vec3],
    out: &mut [Vec3],
    scratch: &mut ForceScratch,
    accept: C,
) -> Option<usize>
where
    C: Fn(usize, Vec3, Vec3, Vec3) -> bool + Sync,
{
    let ForceRun { method, pool } = run;
    debug_assert_eq!(x.len(), model.node_count());
    debug_assert_eq!(v.len(), model.node_count());
    debug_assert_eq!(out.len(), model.node_count());
    pool.install(|| match method {
        ForceAccumulation::NodeGather => {
            if model.linear {
                gather_pass(model, x, v, out, &accept, |i| model.node_gather(i, x, v, true))
            } else {
                gather_pass(model, x, v, out, &accept, |i| model.node_gather(i, x, v, false))
            }
        }
        ForceAccumulation::SpringScratch => scratch_pass(model, x, v, out, scratch, &accept),
    })
}

/// The [`ForceAccumulation::SpringScratch`] pass of [`accumulate_forces`] (call inside
/// the pool): the windowed pass where the model has a window and a signed incidence,
/// else every spring into the scratch column, then the gather through the signed
/// incidence or, without one, through the CSR.
fn scratch_pass<C>(
    model: &ForceModel<'_>,
    x: &[Vec3],
    v: &[Vec3],
    out: &mut [Vec3],
    scratch: &mut ForceScratch,
    accept: &C,
) -> Option<usize>
where
    C: Fn(usize, Vec3, Vec3, Vec3) -> bool + Sync,
{
    let ForceScratch { springs, state } = scratch;
    let state = pack_state(model, x, v, state);
    let input = SpringInput { x, v, state };
    if let (Some(signed), Some(window)) = (model.signed, model.window) {
        let pass = WindowedPass {
            model,
            window,
            signed,
            input,
        };
        return pass.run(out, springs, accept);
    }
    let sf = grown(springs, model.endpoints.len());
    spring_pass(model, input, sf);
    let sf = &*sf;
    match model.signed {
        Some(signed) => gather_pass(model, x, v, out, accept, |i| {
            let (first, second) = model.signed_row(signed, i);
            let ext = Vec3A::from(model.external(i, v[i]));
            Vec3::from(row_sum(ext, first, second, |s| sf[s as usize]))
        }),
        None => gather_pass(model, x, v, out, accept, |i| model.csr_row_force(i, v[i], sf)),
    }
}

impl ForceModel<'_> {
    /// Node `i`'s force (velocity `vi`) gathered from the scratch column `sf` through
    /// the CSR, in the order of the signed incidence: first-end springs, then
    /// second-end ones, each in CSR order.
    #[inline(always)]
    fn csr_row_force(&self, i: usize, vi: Vec3, sf: &[Vec3A]) -> Vec3 {
        let ext = Vec3A::from(self.external(i, vi));
        let (iu, row, ends) = (i as u32, self.row(i), self.endpoints);
        let part = |first: bool| {
            row.iter()
                .filter(move |&&s| (ends[s as usize][0] == iu) == first)
                .map(|&s| sf[s as usize])
        };
        Vec3::from(ext + (pair_sum(part(true)) - pair_sum(part(false))))
    }
}

/// 1 for a node that moves, 0 for a fixed or massless one.
#[inline(always)]
pub(crate) fn mobile(w: f32) -> f32 {
    if w > 0.0 { 1.0 } else { 0.0 }
}

/// The state columns of one object a kernel integrates.
#[derive(Debug)]
pub struct State<'a> {
    /// Positions, updated in place.
    pub x: &'a mut [Vec3],
    /// Velocities, updated in place.
    pub v: &'a mut [Vec3],
    /// Force column (holds the forces of the last evaluation at the old state).
    pub f: &'a mut [Vec3],
    /// Inverse masses.
    pub w: &'a [f32],
}

/// How a force pass runs: the accumulation method and the pool it runs on (they travel
/// together through every kernel).
#[derive(Clone, Copy, Debug)]
pub struct ForceRun<'p> {
    /// How per-spring forces are summed per node.
    pub method: ForceAccumulation,
    /// The threads it runs on.
    pub pool: &'p rayon::ThreadPool,
}

fn gather_pass<C, G>(
    model: &ForceModel<'_>,
    x: &[Vec3],
    v: &[Vec3],
    out: &mut [Vec3],
    accept: &C,
    node_force: G,
) -> Option<usize>
where
    C: Fn(usize, Vec3, Vec3, Vec3) -> bool + Sync,
    G: Fn(usize) -> Vec3 + Sync,
{
    let _ = model;
    out.par_chunks_mut(NODE_CHUNK)
        .enumerate()
        .filter_map(|(c, chunk)| {
            let base = c * NODE_CHUNK;
            let mut bad: Option<usize> = None;
            for (k, o) in chunk.iter_mut().enumerate() {
                let i = base + k;
                let f = node_force(i);
                *o = f;
                if bad.is_none() && !accept(i, f, x[i], v[i]) {
                    bad = Some(i);
                }
            }
            bad
        })
        .min()
}

/// Total mechanical energy of state `(x, v)` in f64: kinetic + spring potential −
/// work of gravity (`−m g·x`).
pub fn total_energy(model: &ForceModel<'_>, x: &[Vec3], v: &[Vec3]) -> f64 {
    let m = model.masses;
    let g = model.gravity.as_dvec3();
    let mut e = 0.0f64;
    for i in 0..x.len() {
        let mi = m[i] as f64;
        e += 0.5 * mi * v[i].as_dvec3().length_squared() - mi * g.dot(x[i].as_dvec3());
    }
    for (s, &[a, b]) in model.endpoints.iter().enumerate() {
        let l = (x[b as usize].as_dvec3() - x[a as usize].as_dvec3()).length();
        let (l0, k, _) = model.material(s);
        e += spring_energy(model.laws[s], k as f64, l0 as f64, l - l0 as f64);
    }
    e
}

/// Potential energy of one spring of law `law` at extension `d` (the integral of its
/// tension).
pub fn spring_energy(law: SpringLaw, k: f64, l0: f64, d: f64) -> f64 {
    match law {
        SpringLaw::Linear => 0.5 * k * d * d,
        SpringLaw::PiecewiseLinear { knee, ratio } => {
            let lim = knee as f64 * l0;
            let a = d.abs();
            if a <= lim {
                0.5 * k * d * d
            } else {
                0.5 * k * lim * lim + k * lim * (a - lim) + 0.5 * ratio as f64 * k * (a - lim) * (a - lim)
            }
        }
        SpringLaw::Nonlinear { c } => {
            let c = c as f64;
            let q = if l0 > 0.0 { c / (l0 * l0) } else { 0.0 };
            k * (0.5 * d * d + 0.25 * q * d * d * d * d)
        }
    }
}
