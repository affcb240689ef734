//! The spring kernels and the fixed-order sums of the gather.

use std::ops::Range;

use super::*;

/// A sum of terms in one fixed order that depends only on their sequence: even and odd
/// positions in two accumulators (two independent chains of additions instead of one,
/// which halves the latency the sum waits on), then `even + odd`.
#[inline(always)]
pub(super) fn pair_sum(mut terms: impl Iterator<Item = Vec3A>) -> Vec3A {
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
pub(super) fn slice_sum<T: Copy>(row: &[T], term: &impl Fn(T) -> Vec3A) -> Vec3A {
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
pub(super) fn row_sum<T: Copy>(ext: Vec3A, first: &[T], second: &[T], term: impl Fn(T) -> Vec3A) -> Vec3A {
    ext + (slice_sum(first, &term) - slice_sum(second, &term))
}

/// Springs per range-checked piece of the linear kernel (a multiple of [`LANES`]).
pub(super) const SPRING_SUB: usize = 512;

/// Springs per block of the linear kernel: one 4×4 transpose of the end-to-end
/// differences turns four springs into four SIMD lanes.
pub(super) const LANES: usize = 4;

/// Packs `(x, v)` into `state` for the linear spring kernel (in parallel; call inside
/// the pool) when the springs are all linear, and returns the packed state (empty
/// otherwise: the law-dispatch path reads `x` and `v`).
pub(super) fn pack_state<'s>(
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

/// The state a spring pass reads: positions, velocities and their packed copy (from
/// [`pack_state`]; the linear kernel reads only the packed copy, the law dispatch
/// only `x` and `v`).
#[derive(Clone, Copy, Debug)]
pub(super) struct SpringInput<'a> {
    /// Positions.
    pub(super) x: &'a [Vec3],
    /// Velocities.
    pub(super) v: &'a [Vec3],
    /// The packed state.
    pub(super) state: &'a [[Vec4; 2]],
}

/// Per-spring forces (on each spring's first endpoint) into `sf`, in parallel over
/// spring chunks: a specialised loop for all-linear springs (runtime-dispatched to the
/// widest SIMD level `pulp` detects, unless switched off), the law dispatch otherwise.
pub(super) fn spring_pass(model: &ForceModel<'_>, input: SpringInput<'_>, sf: &mut [Vec3A]) {
    sf.par_chunks_mut(SPRING_CHUNK)
        .enumerate()
        .for_each(|(c, chunk)| {
            let base = c * SPRING_CHUNK;
            spring_range(model, input, base..base + chunk.len(), chunk);
        });
}

/// The first `m` entries of `springs`, grown to fit (never shrunk).
#[inline]
pub(super) fn grown(springs: &mut Vec<Vec3A>, m: usize) -> &mut [Vec3A] {
    if springs.len() < m {
        springs.resize(m, Vec3A::ZERO);
    }
    &mut springs[..m]
}

/// Springs `r` into `out` (of the same length): the linear kernel (wide SIMD unless
/// switched off) or the law dispatch.
#[inline(always)]
pub(super) fn spring_range(
    model: &ForceModel<'_>,
    input: SpringInput<'_>,
    r: Range<usize>,
    out: &mut [Vec3A],
) {
    if model.linear {
        let k = LinearSprings {
            ends: &model.endpoints[r.clone()],
            rest: &model.rest[r.clone()],
            stiffness: &model.stiffness[r.clone()],
            damping: &model.damping[r],
            state: input.state,
            out,
        };
        if model.simd {
            pulp::Arch::new().dispatch(k)
        } else {
            k.run()
        }
    } else {
        let SpringInput { x, v, .. } = input;
        for (k, o) in out.iter_mut().enumerate() {
            let sp = r.start + k;
            let [a, b] = model.endpoints[sp];
            let (a, b) = (a as usize, b as usize);
            *o = model.spring_on(sp, x[a], v[a], x[b], v[b], false).into();
        }
    }
}

/// One chunk of linear springs: the columns of the chunk and the packed state.
pub(super) struct LinearSprings<'a, 'b> {
    pub(super) ends: &'a [[u32; 2]],
    pub(super) rest: &'a [f32],
    pub(super) stiffness: &'a [f32],
    pub(super) damping: &'a [f32],
    pub(super) state: &'a [[Vec4; 2]],
    pub(super) out: &'b mut [Vec3A],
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
    pub(super) fn run(self) {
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
    pub(super) fn guarded(self) {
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
    /// through `at`. Kept whole on purpose: the block loop is the innermost SIMD loop of
    /// the spring pass, and the scalar tail beside it must do the same operations.
    #[inline(always)]
    pub(super) fn blocks<'s>(self, m: usize, at: impl Fn(u32) -> &'s [Vec4; 2]) {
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
pub(super) fn linear_force(d: [f32; 3], dv: [f32; 3], rest: f32, k: f32, c: f32) -> (f32, f32, f32) {
    let l2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let l = l2.sqrt();
    let inv_l = if l2 > 0.0 { 1.0 / l } else { 0.0 };
    let n = [d[0] * inv_l, d[1] * inv_l, d[2] * inv_l];
    let t = k * (l - rest);
    let s = t + c * (dv[0] * n[0] + dv[1] * n[1] + dv[2] * n[2]);
    (n[0] * s, n[1] * s, n[2] * s)
}
