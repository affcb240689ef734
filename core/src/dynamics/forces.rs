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

use crate::dynamics::explicit::mobile;
use crate::dynamics::integrator::ForceAccumulation;
use crate::mesh::springs::{SpringLaw, SpringSet};
use crate::mesh::topology::Csr;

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
/// node of state `(x, v)` into `out`, in parallel on `pool`, and returns the first node
/// for which `accept(node, force, x, v)` is false (used to reject a step before any
/// state is written). `scratch` holds per-spring forces and the packed state for
/// [`ForceAccumulation::SpringScratch`] (resized only when the object grows).
pub fn accumulate_forces<C>(
    model: &ForceModel<'_>,
    method: ForceAccumulation,
    x: &[Vec3],
    v: &[Vec3],
    out: &mut [Vec3],
    scratch: &mut ForceScratch,
    pool: &rayon::ThreadPool,
    accept: C,
) -> Option<usize>
where
    C: Fn(usize, Vec3, Vec3, Vec3) -> bool + Sync,
{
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
        ForceAccumulation::SpringScratch => {
            let ForceScratch { springs, state } = scratch;
            let state = pack_state(model, x, v, state);
            if let (Some(signed), Some(window)) = (model.signed, model.window) {
                return windowed_pass(model, window, signed, x, v, state, out, springs, &accept);
            }
            let m = model.endpoints.len();
            if springs.len() < m {
                springs.resize(m, Vec3A::ZERO);
            }
            let sf = &mut springs[..m];
            spring_pass(model, x, v, state, sf);
            let sf = &*sf;
            match model.signed {
                Some(signed) => gather_pass(model, x, v, out, &accept, |i| {
                    let (first, second) = model.signed_row(signed, i);
                    let ext = Vec3A::from(model.external(i, v[i]));
                    Vec3::from(row_sum(ext, first, second, |s| sf[s as usize]))
                }),
                None => gather_pass(model, x, v, out, &accept, |i| {
                    // The order of the signed incidence: first-end springs, then
                    // second-end ones, each in CSR order.
                    let ext = Vec3A::from(model.external(i, v[i]));
                    let (iu, row, ends) = (i as u32, model.row(i), model.endpoints);
                    let part = |first: bool| {
                        row.iter()
                            .filter(move |&&s| (ends[s as usize][0] == iu) == first)
                            .map(|&s| sf[s as usize])
                    };
                    Vec3::from(ext + (pair_sum(part(true)) - pair_sum(part(false))))
                }),
            }
        }
    })
}

/// One semi-implicit Euler step (`v += dt w f(x, v); x += dt v`) with the update fused
/// into the force gather: each node's new state is written right after its force sum,
/// so node data is read and written once per step. The spring pass has read every
/// position before the gather starts and the gather reads only its own node, so the
/// update is done in place; a rejected step (some node's candidate state not finite)
/// is undone from the packed copy of the state the spring kernel reads, so on `Err` the
/// state is exactly what it was (the force column holds the forces at the old state).
/// The same bits as [`accumulate_forces`] followed by the update pass, for any number
/// of threads. With a spring window ([`ForceModel::with_spring_window`]) the springs
/// are computed tile by tile into a small ring just before each tile of nodes is
/// gathered and updated (one parallel region after the packing, and no per-spring
/// column through memory); the same bits again. Returns `None` (nothing done) where
/// this path does not apply: another accumulation method, springs that are not all
/// linear, no signed incidence, an empty object, or columns of the wrong length; the
/// caller takes the two passes.
#[allow(clippy::too_many_arguments)]
pub(crate) fn semi_implicit_fused(
    model: &ForceModel<'_>,
    method: ForceAccumulation,
    x: &mut [Vec3],
    v: &mut [Vec3],
    f: &mut [Vec3],
    w: &[f32],
    dt: f32,
    scratch: &mut ForceScratch,
    pool: &rayon::ThreadPool,
) -> Option<Result<(), usize>> {
    let n = model.node_count();
    if method != ForceAccumulation::SpringScratch
        || !model.linear
        || n == 0
        || [x.len(), v.len(), f.len(), w.len()] != [n; 4]
    {
        return None;
    }
    let signed = model.signed?;
    if signed.bound > model.endpoints.len() {
        // Built for other springs: the gather below indexes the force column unchecked.
        return None;
    }
    Some(pool.install(|| {
        let ForceScratch { springs, state } = scratch;
        let state = pack_state(model, x, v, state);
        let bad = if let Some(window) = model.window {
            // Tasks of whole tiles, two per thread, as in `windowed_pass`.
            let threads = rayon::current_num_threads().max(1);
            let task = n.div_ceil(TILE).div_ceil(2 * threads).max(1) * TILE;
            let tasks = n.div_ceil(task);
            let r = window.ring;
            if springs.len() < tasks * r {
                springs.resize(tasks * r, Vec3A::ZERO);
            }
            let (prefix, mask) = (&window.prefix, (r - 1) as u32);
            f.par_chunks_mut(task)
                .zip(x.par_chunks_mut(task).zip(v.par_chunks_mut(task)))
                .zip(springs[..tasks * r].par_chunks_mut(r))
                .enumerate()
                .filter_map(|(c, ((fc, (xc, vc)), ring))| {
                    let a = c * task;
                    let b = a + fc.len();
                    // Linear springs only (checked above): the kernel reads the packed state.
                    let warm = prefix[a.saturating_sub(window.width)] as usize;
                    ring_springs(model, &[], &[], state, ring, warm, prefix[a] as usize);
                    let mut bad: Option<usize> = None;
                    for t in (a..b).step_by(TILE) {
                        let te = (t + TILE).min(b);
                        ring_springs(
                            model,
                            &[],
                            &[],
                            state,
                            ring,
                            prefix[t] as usize,
                            prefix[te] as usize,
                        );
                        let ring = &*ring;
                        for i in t..te {
                            let k = i - a;
                            let ok = update_node(
                                model,
                                i,
                                model.signed_row(signed, i),
                                |s| ring[(s & mask) as usize],
                                (&mut fc[k], &mut xc[k], &mut vc[k]),
                                w[i],
                                dt,
                            );
                            if !ok && bad.is_none() {
                                bad = Some(i);
                            }
                        }
                    }
                    bad
                })
                .min()
        } else {
            let m = model.endpoints.len();
            if springs.len() < m {
                springs.resize(m, Vec3A::ZERO);
            }
            spring_pass(model, x, v, state, &mut springs[..m]);
            let sf = &springs[..m];
            f.par_chunks_mut(NODE_CHUNK)
                .zip(x.par_chunks_mut(NODE_CHUNK).zip(v.par_chunks_mut(NODE_CHUNK)))
                .enumerate()
                .filter_map(|(c, (fc, (xc, vc)))| {
                    let base = c * NODE_CHUNK;
                    let len = fc.len();
                    let wc = &w[base..base + len];
                    let oc = &model.offsets[base..base + len + 1];
                    let sc = &signed.split[base..base + len];
                    let mc = &model.masses[base..base + len];
                    let (g, drag) = (Vec3A::from(model.gravity), model.drag);
                    // `x − x` is 0 for a finite `x` and NaN otherwise, so a non-finite
                    // candidate anywhere in the chunk leaves a NaN in `probe`: one check
                    // per chunk instead of a branch per node.
                    let mut probe = Vec3A::ZERO;
                    let nodes = fc.iter_mut().zip(xc.iter_mut()).zip(vc.iter_mut());
                    let rows = oc.windows(2).zip(sc);
                    for ((((fo, xo), vo), (&wi, &mi)), (o, &h)) in nodes.zip(wc.iter().zip(mc)).zip(rows) {
                        let first = &signed.springs[o[0] as usize..h as usize];
                        let second = &signed.springs[h as usize..o[1] as usize];
                        // `update_node`, written out, with the candidate state written
                        // unconditionally: a rejected step is undone from the packed copy
                        // below. The operations (and bits) of `external` + `row_sum` +
                        // the update, in 4-lane vectors.
                        let (x0, v0) = (Vec3A::from(*xo), Vec3A::from(*vo));
                        let ext = (g - v0 * drag) * mi;
                        // SAFETY: every entry of `signed.springs` is below `signed.bound`
                        // <= `m` = `sf.len()` (checked on entry), and `first` and `second`
                        // are (checked) sub-slices of it.
                        #[allow(unsafe_code)]
                        let term = |s: u32| unsafe { *sf.get_unchecked(s as usize) };
                        let fi = row_sum(ext, first, second, term);
                        let vn = v0 + fi * (dt * wi);
                        let xn = x0 + vn * (dt * mobile(wi));
                        (*fo, *vo, *xo) = (fi.into(), vn.into(), xn.into());
                        #[allow(clippy::eq_op)] // `x − x` on purpose: 0, or NaN where not finite.
                        let nan_if_bad = (vn - vn) + (xn - xn);
                        probe += nan_if_bad;
                    }
                    if probe.is_finite() {
                        return None;
                    }
                    (0..len)
                        .find(|&k| !(xc[k].is_finite() && vc[k].is_finite()))
                        .map(|k| base + k)
                })
                .min()
        };
        match bad {
            None => Ok(()),
            Some(i) => {
                for ((xo, vo), p) in x.iter_mut().zip(v.iter_mut()).zip(state) {
                    (*xo, *vo) = (p[0].truncate(), p[1].truncate());
                }
                Err(i)
            }
        }
    }))
}

/// Node `i` of the fused semi-implicit step: its force (external plus the terms of its
/// signed row `(first, second)`, by [`row_sum`]) into `fo`, then, when the candidate
/// state is finite, `v += dt w f; x += dt v` in place. Returns whether it was finite.
#[inline(always)]
fn update_node(
    model: &ForceModel<'_>,
    i: usize,
    (first, second): (&[u32], &[u32]),
    term: impl Fn(u32) -> Vec3A,
    (fo, xo, vo): (&mut Vec3, &mut Vec3, &mut Vec3),
    wi: f32,
    dt: f32,
) -> bool {
    let ext = Vec3A::from(model.external(i, *vo));
    let fi = Vec3::from(row_sum(ext, first, second, term));
    *fo = fi;
    let vn = *vo + fi * (dt * wi);
    let xn = *xo + vn * (dt * mobile(wi));
    let ok = vn.is_finite() && xn.is_finite();
    if ok {
        (*vo, *xo) = (vn, xn);
    }
    ok
}

/// Nodes per tile of the windowed force pass.
const TILE: usize = 256;

/// The plan of the windowed force pass, for springs sorted by their lower endpoint
/// (what the builders make): node `i`'s springs all have their lower endpoint in
/// `[i − width, i]`, so a pass that computes the springs of each tile of nodes just
/// before gathering the tile needs only the last `ring` spring forces, a buffer that
/// stays in cache. Build it once per topology epoch. It gives the same bits as the
/// two-pass path but measured no faster on the development VM (compute-bound there, see
/// `docs/bench/history/dynamics.md`, "The windowed force pass"), so
/// [`crate::dynamics::step_object`] does not use it; it is opt-in through
/// [`ForceModel::with_spring_window`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SpringWindow {
    /// `prefix[i]`: springs whose lower endpoint is below node `i` (`nodes + 1` entries).
    prefix: Vec<u32>,
    /// Largest `hi − lo` over the springs.
    width: usize,
    /// Ring entries (a power of two).
    ring: usize,
}

impl SpringWindow {
    /// The plan for `endpoints` over `nodes` nodes, or `None` when the springs are not
    /// sorted by lower endpoint, an endpoint is out of range, or the springs reach so
    /// far (more than half the nodes) that a window would not pay.
    pub fn new(endpoints: &[[u32; 2]], nodes: usize) -> Option<Self> {
        if nodes == 0 || endpoints.len() >= u32::MAX as usize {
            return None;
        }
        let mut prefix = vec![0u32; nodes + 1];
        let (mut last, mut width) = (0usize, 0usize);
        for &[a, b] in endpoints {
            let (lo, hi) = (a.min(b) as usize, a.max(b) as usize);
            if hi >= nodes || lo < last {
                return None;
            }
            last = lo;
            width = width.max(hi - lo);
            prefix[lo + 1] += 1;
        }
        if 2 * width > nodes {
            return None;
        }
        for i in 0..nodes {
            prefix[i + 1] += prefix[i];
        }
        let mut ring = 1usize;
        for t in (0..nodes).step_by(TILE) {
            let need = prefix[(t + TILE).min(nodes)] - prefix[t.saturating_sub(width)];
            ring = ring.max(need as usize);
        }
        Some(Self {
            prefix,
            width,
            ring: ring.next_power_of_two(),
        })
    }

    /// Ring entries each task needs.
    pub fn ring_len(&self) -> usize {
        self.ring
    }
}

/// Computes springs `s0..s1` (global ids) into `ring` at `s & (len − 1)`, as
/// [`spring_pass`] would (same kernels, so the same bits).
fn ring_springs(
    model: &ForceModel<'_>,
    x: &[Vec3],
    v: &[Vec3],
    state: &[[Vec4; 2]],
    ring: &mut [Vec3A],
    s0: usize,
    s1: usize,
) {
    let mask = ring.len() - 1;
    let mut s = s0;
    while s < s1 {
        let at = s & mask;
        let e = (s1 - s).min(ring.len() - at);
        let out = &mut ring[at..at + e];
        let r = s..s + e;
        if model.linear {
            let k = LinearSprings {
                ends: &model.endpoints[r.clone()],
                rest: &model.rest[r.clone()],
                stiffness: &model.stiffness[r.clone()],
                damping: &model.damping[r],
                state,
                out,
            };
            if model.simd {
                pulp::Arch::new().dispatch(k)
            } else {
                k.run()
            }
        } else {
            for (k, o) in out.iter_mut().enumerate() {
                let sp = s + k;
                let [a, b] = model.endpoints[sp];
                let (a, b) = (a as usize, b as usize);
                *o = model.spring_on(sp, x[a], v[a], x[b], v[b], false).into();
            }
        }
        s += e;
    }
}

/// The windowed force pass: per task (a range of nodes), the springs of each tile of
/// nodes are computed into the task's ring just before the tile is gathered (after a
/// warm-up of the `width` nodes before the task). Every spring is computed by the same
/// kernel and every node sums its row in the same order as the two-pass path, so the
/// bits are those of [`spring_pass`] + gather, for any number of threads.
#[allow(clippy::too_many_arguments)]
fn windowed_pass<C>(
    model: &ForceModel<'_>,
    window: &SpringWindow,
    signed: &SignedIncidence,
    x: &[Vec3],
    v: &[Vec3],
    state: &[[Vec4; 2]],
    out: &mut [Vec3],
    scratch: &mut Vec<Vec3A>,
    accept: &C,
) -> Option<usize>
where
    C: Fn(usize, Vec3, Vec3, Vec3) -> bool + Sync,
{
    let n = out.len();
    if n == 0 {
        return None;
    }
    let threads = rayon::current_num_threads().max(1);
    // Tasks of whole tiles: two per thread, so the warm-up stays a small share.
    let tiles = n.div_ceil(TILE);
    let task = tiles.div_ceil(2 * threads).max(1) * TILE;
    let tasks = n.div_ceil(task);
    let r = window.ring;
    if scratch.len() < tasks * r {
        scratch.resize(tasks * r, Vec3A::ZERO);
    }
    let prefix = &window.prefix;
    let mask = (r - 1) as u32;
    out.par_chunks_mut(task)
        .zip(scratch[..tasks * r].par_chunks_mut(r))
        .enumerate()
        .filter_map(|(c, (chunk, ring))| {
            let a = c * task;
            let b = a + chunk.len();
            let warm = prefix[a.saturating_sub(window.width)] as usize;
            ring_springs(model, x, v, state, ring, warm, prefix[a] as usize);
            let mut bad: Option<usize> = None;
            for t in (a..b).step_by(TILE) {
                let te = (t + TILE).min(b);
                ring_springs(model, x, v, state, ring, prefix[t] as usize, prefix[te] as usize);
                for i in t..te {
                    let (first, second) = model.signed_row(signed, i);
                    let ext = Vec3A::from(model.external(i, v[i]));
                    let f = Vec3::from(row_sum(ext, first, second, |s| ring[(s & mask) as usize]));
                    chunk[i - a] = f;
                    if bad.is_none() && !accept(i, f, x[i], v[i]) {
                        bad = Some(i);
                    }
                }
            }
            bad
        })
        .min()
}

/// The node→spring incidence split by end, for the scratch gather: for every node
/// row of the CSR, first the springs the node is the first endpoint of, then those it
/// is the second endpoint of, each part in CSR order. Built by [`signed_incidence`];
/// [`crate::dynamics::step_object`] caches one per topology epoch.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SignedIncidence {
    /// Spring ids, row by row (the CSR's offsets), split as above.
    springs: Vec<u32>,
    /// Per row, the index in `springs` where its second-endpoint part starts.
    split: Vec<u32>,
    /// One more than the largest entry of `springs` (0 when empty): the fused step
    /// indexes the force column with the entries unchecked where this is at most the
    /// column's length.
    bound: usize,
}

impl SignedIncidence {
    /// Empty (fill it with [`signed_incidence`]).
    pub fn new() -> Self {
        Self::default()
    }

    /// Spring ids, row by row: the springs of row `i` (at the CSR's offsets) that node
    /// `i` is the first endpoint of, then those it is the second endpoint of.
    pub fn springs(&self) -> &[u32] {
        &self.springs
    }

    /// Per row, the index in [`Self::springs`] where its second-endpoint part starts.
    pub fn split(&self) -> &[u32] {
        &self.split
    }
}

/// Fills `out` with the signed incidence of `node_springs` (see [`SignedIncidence`]).
/// Returns false (and leaves `out` empty) when the CSR does not fit in 32-bit indices
/// or an entry of the CSR is not a spring incident to its row's node.
pub fn signed_incidence(node_springs: &Csr, endpoints: &[[u32; 2]], out: &mut SignedIncidence) -> bool {
    let SignedIncidence {
        springs,
        split,
        bound,
    } = out;
    springs.clear();
    split.clear();
    *bound = 0;
    if node_springs.items().len() > u32::MAX as usize {
        return false;
    }
    springs.reserve(node_springs.items().len());
    split.reserve(node_springs.rows());
    let mut second = Vec::new();
    for i in 0..node_springs.rows() {
        let iu = i as u32;
        second.clear();
        for &s in node_springs.row(i) {
            match endpoints.get(s as usize) {
                Some(&[a, _]) if a == iu => springs.push(s),
                Some(&[_, b]) if b == iu => second.push(s),
                _ => {
                    springs.clear();
                    split.clear();
                    return false;
                }
            }
        }
        split.push(springs.len() as u32);
        springs.extend_from_slice(&second);
    }
    *bound = springs.iter().max().map_or(0, |&s| s as usize + 1);
    true
}

/// A sum of terms in one fixed order that depends only on their sequence: even and odd
/// positions in two accumulators (two independent chains of additions instead of one,
/// which halves the latency the sum waits on), then `even + odd`.
#[inline(always)]
fn pair_sum(mut terms: impl Iterator<Item = Vec3A>) -> Vec3A {
    let (mut even, mut odd) = (Vec3A::ZERO, Vec3A::ZERO);
    while let Some(a) = terms.next() {
        even += a;
        match terms.next() {
            Some(b) => odd += b,
            None => break,
        }
    }
    even + odd
}

/// The [`pair_sum`] of the terms of a slice (the same bits, in pairs).
#[inline(always)]
fn slice_sum<T: Copy>(row: &[T], term: &impl Fn(T) -> Vec3A) -> Vec3A {
    let (mut even, mut odd) = (Vec3A::ZERO, Vec3A::ZERO);
    let mut pairs = row.chunks_exact(2);
    for p in &mut pairs {
        even += term(p[0]);
        odd += term(p[1]);
    }
    if let [last] = pairs.remainder() {
        even += term(*last);
    }
    even + odd
}

/// A node's total force: `ext` plus the scratch forces of the springs it is the first
/// end of (`first`), minus those of the springs it is the second end of (`second`),
/// each part summed by [`pair_sum`]: `ext + (Σ first − Σ second)`. No sign per term
/// (each part is one run of additions), and an order that depends only on the row:
/// every force path that gathers a scratch column uses it, so they all give the same
/// bits, for any number of threads.
#[inline(always)]
fn row_sum<T: Copy>(ext: Vec3A, first: &[T], second: &[T], term: impl Fn(T) -> Vec3A) -> Vec3A {
    ext + (slice_sum(first, &term) - slice_sum(second, &term))
}

/// Springs per range-checked piece of the linear kernel (a multiple of [`LANES`]).
const SPRING_SUB: usize = 512;

/// Springs per block of the linear kernel: one 4×4 transpose of the end-to-end
/// differences turns four springs into four SIMD lanes.
const LANES: usize = 4;

/// Packs `(x, v)` into `state` for the linear spring kernel (in parallel; call inside
/// the pool) when the springs are all linear, and returns the packed state (empty
/// otherwise: the law-dispatch path reads `x` and `v`).
fn pack_state<'s>(
    model: &ForceModel<'_>,
    x: &[Vec3],
    v: &[Vec3],
    state: &'s mut Vec<[Vec4; 2]>,
) -> &'s [[Vec4; 2]] {
    if !model.linear {
        return &[];
    }
    let n = x.len().min(v.len());
    if state.len() != n {
        state.resize(n, [Vec4::ZERO; 2]);
    }
    state
        .par_chunks_mut(NODE_CHUNK)
        .zip(x[..n].par_chunks(NODE_CHUNK).zip(v[..n].par_chunks(NODE_CHUNK)))
        .for_each(|(s, (xc, vc))| {
            for ((s, xi), vi) in s.iter_mut().zip(xc).zip(vc) {
                *s = [xi.extend(0.0), vi.extend(0.0)];
            }
        });
    state
}

/// Per-spring forces (on each spring's first endpoint) into `sf`, in parallel over
/// spring chunks: a specialised loop for all-linear springs (runtime-dispatched to the
/// widest SIMD level `pulp` detects, unless switched off), the law dispatch otherwise.
fn spring_pass(model: &ForceModel<'_>, x: &[Vec3], v: &[Vec3], state: &[[Vec4; 2]], sf: &mut [Vec3A]) {
    let arch = pulp::Arch::new();
    let simd = model.simd;
    sf.par_chunks_mut(SPRING_CHUNK)
        .enumerate()
        .for_each(|(c, chunk)| {
            let base = c * SPRING_CHUNK;
            let r = base..base + chunk.len();
            if model.linear {
                let k = LinearSprings {
                    ends: &model.endpoints[r.clone()],
                    rest: &model.rest[r.clone()],
                    stiffness: &model.stiffness[r.clone()],
                    damping: &model.damping[r],
                    state,
                    out: chunk,
                };
                if simd { arch.dispatch(k) } else { k.run() }
            } else {
                for (k, o) in chunk.iter_mut().enumerate() {
                    let s = base + k;
                    let [a, b] = model.endpoints[s];
                    let (a, b) = (a as usize, b as usize);
                    *o = model.spring_on(s, x[a], v[a], x[b], v[b], false).into();
                }
            }
        });
}

/// One chunk of linear springs: the columns of the chunk and the packed state.
struct LinearSprings<'a, 'b> {
    ends: &'a [[u32; 2]],
    rest: &'a [f32],
    stiffness: &'a [f32],
    damping: &'a [f32],
    state: &'a [[Vec4; 2]],
    out: &'b mut [Vec3A],
}

impl pulp::WithSimd for LinearSprings<'_, '_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.run();
    }
}

impl LinearSprings<'_, '_> {
    /// Blocks of [`LANES`] springs: one 16-byte load per endpoint position and
    /// velocity from the packed state, a 4×4 transpose of the differences into
    /// x/y/z lanes, the arithmetic four springs at a time, a transpose back and one
    /// 16-byte store per spring. The same operations in the same order as
    /// [`ForceModel::spring_on`] for a linear law (no FMA: the same bits).
    #[inline(always)]
    fn run(self) {
        let m = self.out.len().min(self.ends.len());
        if m > 0 && m < 2 * SPRING_SUB {
            return self.guarded();
        }
        // In pieces of `SPRING_SUB` springs (a multiple of LANES: the same blocks, the
        // same bits), so each piece's range check reads a few KiB just before the kernel
        // does, instead of a whole chunk's endpoints from memory in one burst.
        let Self {
            ends,
            rest,
            stiffness,
            damping,
            state,
            out,
        } = self;
        for (o, lo) in out[..m].chunks_mut(SPRING_SUB).zip((0..m).step_by(SPRING_SUB)) {
            let r = lo..lo + o.len();
            Self {
                ends: &ends[r.clone()],
                rest: &rest[r.clone()],
                stiffness: &stiffness[r.clone()],
                damping: &damping[r],
                state,
                out: o,
            }
            .guarded();
        }
    }

    /// [`Self::run`] on one piece.
    #[inline(always)]
    fn guarded(self) {
        let m = self.out.len().min(self.ends.len());
        let n = self.state.len();
        if m == 0 || n == 0 {
            return;
        }
        let st = self.state;
        // One vectorised pass over the piece's endpoints (then read again from L1)
        // proves every index in range; the kernel then loads without a check per
        // endpoint. Otherwise (a model whose springs reach past
        // the state: a caller's error) each index is clamped, as before: wrong forces,
        // but no panic and no out-of-bounds read.
        let top = self.ends[..m].iter().flatten().fold(0u32, |a, &b| a.max(b));
        if (top as usize) < n {
            // SAFETY: every endpoint of `self.ends[..m]` is at most `top` < `n` =
            // `st.len()` (checked just above), and the kernel only indexes `st` with
            // those endpoints.
            #[allow(unsafe_code)]
            self.blocks(m, |i| unsafe { st.get_unchecked(i as usize) })
        } else {
            let hi = n - 1;
            self.blocks(m, |i| &st[(i as usize).min(hi)])
        }
    }

    /// The kernel over the first `m` springs, loading each endpoint's packed state
    /// through `at`.
    #[inline(always)]
    fn blocks<'s>(self, m: usize, at: impl Fn(u32) -> &'s [Vec4; 2]) {
        let full = m - m % LANES;
        let (ends, rest, k, c) = (
            &self.ends[..m],
            &self.rest[..m],
            &self.stiffness[..m],
            &self.damping[..m],
        );
        let blocks = ends[..full]
            .chunks_exact(LANES)
            .zip(rest[..full].chunks_exact(LANES))
            .zip(k[..full].chunks_exact(LANES).zip(c[..full].chunks_exact(LANES)));
        for (o, ((e, r), (kk, cc))) in self.out[..full].chunks_exact_mut(LANES).zip(blocks) {
            let end = |l: usize| {
                let (pa, pb) = (at(e[l][0]), at(e[l][1]));
                (pb[0] - pa[0], pb[1] - pa[1])
            };
            let ((d0, u0), (d1, u1), (d2, u2), (d3, u3)) = (end(0), end(1), end(2), end(3));
            let d = Mat4::from_cols(d0, d1, d2, d3).transpose();
            let u = Mat4::from_cols(u0, u1, u2, u3).transpose();
            let (dx, dy, dz) = (d.x_axis, d.y_axis, d.z_axis);
            let l2 = dx * dx + dy * dy + dz * dz;
            let len = l2.sqrt();
            // Zero-length spring: no direction, no force (and no NaN).
            let inv_l = Vec4::select(l2.cmpgt(Vec4::ZERO), Vec4::ONE / len, Vec4::ZERO);
            let (nx, ny, nz) = (dx * inv_l, dy * inv_l, dz * inv_l);
            let t = Vec4::from_slice(kk) * (len - Vec4::from_slice(r));
            let s = t + Vec4::from_slice(cc) * (u.x_axis * nx + u.y_axis * ny + u.z_axis * nz);
            let f = Mat4::from_cols(nx * s, ny * s, nz * s, Vec4::ZERO).transpose();
            o[0] = Vec3A::from_vec4(f.x_axis);
            o[1] = Vec3A::from_vec4(f.y_axis);
            o[2] = Vec3A::from_vec4(f.z_axis);
            o[3] = Vec3A::from_vec4(f.w_axis);
        }
        for s in full..m {
            let (pa, pb) = (at(ends[s][0]), at(ends[s][1]));
            let (d, dv) = (pb[0] - pa[0], pb[1] - pa[1]);
            let (fx, fy, fz) = linear_force(
                d.truncate().to_array(),
                dv.truncate().to_array(),
                rest[s],
                k[s],
                c[s],
            );
            self.out[s] = Vec3A::new(fx, fy, fz);
        }
    }
}

/// Force of a linear spring on its first end, from the end-to-end difference `d` of
/// positions and `dv` of velocities: the operations of [`ForceModel::spring_on`].
#[inline(always)]
fn linear_force(d: [f32; 3], dv: [f32; 3], rest: f32, k: f32, c: f32) -> (f32, f32, f32) {
    let l2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let l = l2.sqrt();
    let inv_l = if l2 > 0.0 { 1.0 / l } else { 0.0 };
    let n = [d[0] * inv_l, d[1] * inv_l, d[2] * inv_l];
    let t = k * (l - rest);
    let s = t + c * (dv[0] * n[0] + dv[1] * n[1] + dv[2] * n[2]);
    (n[0] * s, n[1] * s, n[2] * s)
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
