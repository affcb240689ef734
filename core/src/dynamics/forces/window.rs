//! The windowed force pass: springs computed tile by tile into a ring kept in cache.

use super::*;

/// Nodes per tile of the windowed force pass.
pub(super) const TILE: usize = 256;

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
    pub(super) prefix: Vec<u32>,
    /// Largest `hi − lo` over the springs.
    pub(super) width: usize,
    /// Ring entries (a power of two).
    pub(super) ring: usize,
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
pub(super) fn ring_springs(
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
pub(super) fn windowed_pass<C>(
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
