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
