//! The windowed force pass: springs computed tile by tile into a ring kept in cache.

use std::ops::Range;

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

    /// How a pass over `n` nodes is split: `(task, tasks)`, `task` nodes (whole tiles)
    /// per task, two tasks per thread, so the warm-up stays a small share.
    pub(super) fn tasks(&self, n: usize) -> (usize, usize) {
        let threads = rayon::current_num_threads().max(1);
        let tiles = n.div_ceil(TILE);
        let task = tiles.div_ceil(2 * threads).max(1) * TILE;
        (task, n.div_ceil(task))
    }

    /// The rings of `tasks` tasks, out of `scratch` (grown to fit, never shrunk).
    pub(super) fn rings<'s>(&self, scratch: &'s mut Vec<Vec3A>, tasks: usize) -> &'s mut [Vec3A] {
        let len = tasks * self.ring;
        if scratch.len() < len {
            scratch.resize(len, Vec3A::ZERO);
        }
        &mut scratch[..len]
    }

    /// One task of the windowed pass over nodes `nodes`: warms `ring` with the springs
    /// of the `width` nodes before the task, then, tile by tile, computes the tile's
    /// springs into `ring` and calls `node(i, ring)` for each of its nodes in order.
    #[inline(always)]
    pub(super) fn run_task(
        &self,
        model: &ForceModel<'_>,
        input: SpringInput<'_>,
        ring: &mut [Vec3A],
        nodes: Range<usize>,
        mut node: impl FnMut(usize, &[Vec3A]),
    ) {
        let (prefix, Range { start: a, end: b }) = (&self.prefix, nodes);
        let warm = prefix[a.saturating_sub(self.width)] as usize;
        ring_springs(model, input, ring, warm..prefix[a] as usize);
        for t in (a..b).step_by(TILE) {
            let te = (t + TILE).min(b);
            ring_springs(model, input, ring, prefix[t] as usize..prefix[te] as usize);
            for i in t..te {
                node(i, ring);
            }
        }
    }
}

/// Computes springs `springs` (global ids) into `ring` at `s & (len − 1)`, as
/// [`spring_pass`] would (same kernels, so the same bits).
pub(super) fn ring_springs(
    model: &ForceModel<'_>,
    input: SpringInput<'_>,
    ring: &mut [Vec3A],
    springs: Range<usize>,
) {
    let (mask, s1) = (ring.len() - 1, springs.end);
    let mut s = springs.start;
    while s < s1 {
        let at = s & mask;
        let e = (s1 - s).min(ring.len() - at);
        spring_range(model, input, s..s + e, &mut ring[at..at + e]);
        s += e;
    }
}

/// The windowed force pass: per task (a range of nodes), the springs of each tile of
/// nodes are computed into the task's ring just before the tile is gathered (after a
/// warm-up of the `width` nodes before the task). Every spring is computed by the same
/// kernel and every node sums its row in the same order as the two-pass path, so the
/// bits are those of [`spring_pass`] + gather, for any number of threads.
#[derive(Clone, Copy, Debug)]
pub(super) struct WindowedPass<'a> {
    /// The force model.
    pub(super) model: &'a ForceModel<'a>,
    /// Its spring window.
    pub(super) window: &'a SpringWindow,
    /// Its signed incidence.
    pub(super) signed: &'a SignedIncidence,
    /// The state the springs read.
    pub(super) input: SpringInput<'a>,
}

impl WindowedPass<'_> {
    /// The forces into `out` (rings in `scratch`); returns the first node for which
    /// `accept(node, force, x, v)` is false.
    pub(super) fn run<C>(&self, out: &mut [Vec3], scratch: &mut Vec<Vec3A>, accept: &C) -> Option<usize>
    where
        C: Fn(usize, Vec3, Vec3, Vec3) -> bool + Sync,
    {
        let n = out.len();
        if n == 0 {
            return None;
        }
        let (task, tasks) = self.window.tasks(n);
        let rings = self.window.rings(scratch, tasks);
        out.par_chunks_mut(task)
            .zip(rings.par_chunks_mut(self.window.ring))
            .enumerate()
            .filter_map(|(c, (chunk, ring))| self.task(c * task, chunk, ring, accept))
            .min()
    }

    /// One task of [`Self::run`]: the forces of nodes `a..a + chunk.len()` into `chunk`.
    fn task<C>(&self, a: usize, chunk: &mut [Vec3], ring: &mut [Vec3A], accept: &C) -> Option<usize>
    where
        C: Fn(usize, Vec3, Vec3, Vec3) -> bool + Sync,
    {
        let Self {
            model, signed, input, ..
        } = *self;
        let (x, v) = (input.x, input.v);
        let mask = (self.window.ring - 1) as u32;
        let mut bad: Option<usize> = None;
        self.window
            .run_task(model, input, ring, a..a + chunk.len(), |i, ring| {
                let (first, second) = model.signed_row(signed, i);
                let ext = Vec3A::from(model.external(i, v[i]));
                let f = Vec3::from(row_sum(ext, first, second, |s| ring[(s & mask) as usize]));
                chunk[i - a] = f;
                if bad.is_none() && !accept(i, f, x[i], v[i]) {
                    bad = Some(i);
                }
            });
        bad
    }
}
