//! The fused semi-implicit step: the update written right after each node's force sum.

use super::*;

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
pub(crate) fn semi_implicit_fused(
    model: &ForceModel<'_>,
    run: ForceRun<'_>,
    s: State<'_>,
    dt: f32,
    scratch: &mut ForceScratch,
) -> Option<Result<(), usize>> {
    let (ForceRun { method, pool }, State { x, v, f, w }) = (run, s);
    let signed = fused_incidence(model, method, [x.len(), v.len(), f.len(), w.len()])?;
    Some(pool.install(|| {
        let ForceScratch { springs, state } = scratch;
        let state = pack_state(model, x, v, state);
        let step = FusedStep {
            model,
            signed,
            state,
            w,
            dt,
        };
        let bad = match model.window {
            Some(window) => step.windowed(window, f, x, v, springs),
            None => step.two_pass(f, x, v, springs),
        };
        step.finish(bad, x, v)
    }))
}

/// The signed incidence the fused step gathers through, or `None` where the fused
/// step does not apply (see [`semi_implicit_fused`]); `lens` are the lengths of the
/// `x`, `v`, `f` and `w` columns.
fn fused_incidence<'a>(
    model: &ForceModel<'a>,
    method: ForceAccumulation,
    lens: [usize; 4],
) -> Option<&'a SignedIncidence> {
    let n = model.node_count();
    if method != ForceAccumulation::SpringScratch || !model.linear || n == 0 || lens != [n; 4] {
        return None;
    }
    let signed = model.signed?;
    if signed.bound > model.endpoints.len() {
        // Built for other springs: the gather below indexes the force column unchecked.
        return None;
    }
    Some(signed)
}

/// What the fused step reads besides the columns it updates: the model, its signed
/// incidence, the packed state (which the spring kernel reads and a rejected step is
/// undone from), the inverse masses and the time step.
#[derive(Clone, Copy)]
struct FusedStep<'a> {
    model: &'a ForceModel<'a>,
    signed: &'a SignedIncidence,
    state: &'a [[Vec4; 2]],
    w: &'a [f32],
    dt: f32,
}

impl FusedStep<'_> {
    /// With a spring window: per task, each tile's springs into the task's ring just
    /// before its nodes are gathered and updated. Returns the first rejected node.
    fn windowed(
        &self,
        window: &SpringWindow,
        f: &mut [Vec3],
        x: &mut [Vec3],
        v: &mut [Vec3],
        springs: &mut Vec<Vec3A>,
    ) -> Option<usize> {
        let (task, tasks) = window.tasks(f.len());
        let rings = window.rings(springs, tasks);
        f.par_chunks_mut(task)
            .zip(x.par_chunks_mut(task).zip(v.par_chunks_mut(task)))
            .zip(rings.par_chunks_mut(window.ring))
            .enumerate()
            .filter_map(|(c, ((fc, (xc, vc)), ring))| self.window_task(window, c * task, [fc, xc, vc], ring))
            .min()
    }

    /// One task of [`Self::windowed`]: nodes `a..` with their `[f, x, v]` columns.
    fn window_task(
        &self,
        window: &SpringWindow,
        a: usize,
        [fc, xc, vc]: [&mut [Vec3]; 3],
        ring: &mut [Vec3A],
    ) -> Option<usize> {
        let Self {
            model,
            signed,
            state,
            w,
            dt,
        } = *self;
        // Linear springs only (checked on entry): the kernel reads the packed state.
        let input = SpringInput {
            x: &[],
            v: &[],
            state,
        };
        let mask = (window.ring - 1) as u32;
        let mut bad: Option<usize> = None;
        window.run_task(model, input, ring, a..a + fc.len(), |i, ring| {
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
        });
        bad
    }

    /// Without a window: every spring into the force column, then each chunk of nodes
    /// gathered and updated by [`Self::update_chunk`]. Returns the first rejected node.
    fn two_pass(
        &self,
        f: &mut [Vec3],
        x: &mut [Vec3],
        v: &mut [Vec3],
        springs: &mut Vec<Vec3A>,
    ) -> Option<usize> {
        let m = self.model.endpoints.len();
        let sf = grown(springs, m);
        let input = SpringInput {
            x,
            v,
            state: self.state,
        };
        spring_pass(self.model, input, sf);
        let sf = &*sf;
        f.par_chunks_mut(NODE_CHUNK)
            .zip(x.par_chunks_mut(NODE_CHUNK).zip(v.par_chunks_mut(NODE_CHUNK)))
            .enumerate()
            .filter_map(|(c, (fc, (xc, vc)))| self.update_chunk(c * NODE_CHUNK, sf, [fc, xc, vc]))
            .min()
    }

    /// Gathers and updates the chunk of nodes from `base` (its `[f, x, v]` columns)
    /// from the force column `sf`; returns its first node whose candidate state is not
    /// finite. The per-node loop stays whole on purpose: it is the hot loop of the
    /// step, `update_node` written out in 4-lane vectors with one finiteness probe per
    /// chunk, and splitting it would cost the inlining its speed depends on.
    fn update_chunk(&self, base: usize, sf: &[Vec3A], [fc, xc, vc]: [&mut [Vec3]; 3]) -> Option<usize> {
        let (model, signed, dt) = (self.model, self.signed, self.dt);
        let len = fc.len();
        let wc = &self.w[base..base + len];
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
    }

    /// `Ok`, or, for a rejected step, the state restored from the packed copy and the
    /// first rejected node.
    fn finish(&self, bad: Option<usize>, x: &mut [Vec3], v: &mut [Vec3]) -> Result<(), usize> {
        match bad {
            None => Ok(()),
            Some(i) => {
                for ((xo, vo), p) in x.iter_mut().zip(v.iter_mut()).zip(self.state) {
                    (*xo, *vo) = (p[0].truncate(), p[1].truncate());
                }
                Err(i)
            }
        }
    }
}

/// Node `i` of the fused semi-implicit step: its force (external plus the terms of its
/// signed row `(first, second)`, by [`row_sum`]) into `fo`, then, when the candidate
/// state is finite, `v += dt w f; x += dt v` in place. Returns whether it was finite.
#[inline(always)]
pub(super) fn update_node(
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
