//! Queries of a [`Bvh`]: boxes, and the surface swept by a tool's active edge.
//!
//! [`swept_hits`] culls with the two triangles of the swept patch (not only its box), so
//! the nodes visited are those near the swept surface however far the tool jumped, then
//! runs the exact narrow phase on each candidate primitive. Per tool, the primitives hit
//! by the previous query are tested first; the traversal then skips them, so the result
//! set always equals a full traversal's (and a brute-force scan's) — warm primitives come
//! first in `out`.

use glam::Vec3;

use super::bounds::{BoundingVolume, PreparedBox, PreparedTriangle};
use super::bvh::{Bvh, LEAF};
use super::excluded::ExcludedFeatures;
use super::narrow::SweptEdge;
pub use super::narrow::SweptHit;
use super::narrow_batch::NarrowScratch;
use super::primitives::Primitives;
use super::sweep_test::SweepTest;
use crate::ids::INVALID;

/// Tree index of the top tree on a traversal stack.
const TOP: u32 = u32::MAX;

/// Counters of the last [`swept_hits`] call.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SweptQueryCounters {
    /// Warm primitives (hit last time) tested first.
    pub warm_tested: u32,
    /// Primitives reached by the traversal and tested exactly.
    pub candidates: u32,
    /// Tree nodes whose bounds were tested.
    pub nodes_visited: u32,
    /// Unique primitive edges among the primitives tested (each tested at most once).
    pub unique_edges: u32,
    /// Exact edge-vs-sweep tests run (unique edges the plane prefilter let through).
    pub edge_tests: u32,
}

/// Per-tool scratch of [`swept_hits`]: the primitives hit last (tested first) and the
/// traversal stack. Hold one per active edge; it never shrinks, so steady-state queries
/// do not allocate.
#[derive(Clone, Debug, Default)]
pub struct SweptQueryWorkspace {
    last_hit: Vec<u32>,
    /// The warm slots as an open-addressing set (`INVALID` marks a free place).
    warm_set: WarmSet,
    stack: Vec<[u32; 2]>,
    /// Primitives to test, warm ones first.
    candidates: Vec<u32>,
    narrow: NarrowScratch,
    /// Counters of the last query.
    pub counters: SweptQueryCounters,
}

impl SweptQueryWorkspace {
    /// An empty workspace (nothing hit yet).
    pub fn new() -> Self {
        Self::default()
    }
    /// The primitives the last query hit, in the order found.
    pub fn last_hit(&self) -> &[u32] {
        &self.last_hit
    }
    /// Forgets the last hits (e.g. after the object was rebuilt).
    pub fn clear(&mut self) {
        self.last_hit.clear();
    }
}

/// A small set of primitive slots (the warm ones of a query), open addressing at a load of
/// at most one half; rebuilt per query in time proportional to its size.
#[derive(Clone, Debug, Default)]
struct WarmSet {
    places: Vec<u32>,
    shift: u32,
}

impl WarmSet {
    /// Empties the set, sized for up to `n` slots.
    fn begin(&mut self, n: usize) {
        let len = (2 * n).max(16).next_power_of_two();
        self.places.clear();
        self.places.resize(len, INVALID);
        self.shift = 32 - len.trailing_zeros();
    }

    #[inline]
    fn home(&self, slot: u32) -> usize {
        (slot.wrapping_mul(0x9E37_79B9) >> self.shift) as usize
    }

    /// Adds `slot` (not `INVALID`; at most the `n` of [`Self::begin`] in all).
    fn insert(&mut self, slot: u32) {
        let mask = self.places.len() - 1;
        let mut i = self.home(slot);
        while self.places[i] != INVALID && self.places[i] != slot {
            i = (i + 1) & mask;
        }
        self.places[i] = slot;
    }

    /// Whether `slot` was added.
    #[inline]
    fn contains(&self, slot: u32) -> bool {
        let mask = self.places.len() - 1;
        let mut i = self.home(slot);
        loop {
            match self.places[i] {
                INVALID => return false,
                s if s == slot => return true,
                _ => i = (i + 1) & mask,
            }
        }
    }
}

impl<B: BoundingVolume> Bvh<B> {
    /// Visits every primitive whose leaf bounds pass `overlaps`; returns the nodes tested.
    ///
    /// Depth first, left child first (the order of the visits is the order of the leaves).
    /// A node's children are both tested when it is reached and only those that pass are
    /// pushed, so each node tested is one whose parent passed (the count is that of a
    /// walk testing each node as it is popped); a subtree is walked in its own loop.
    fn traverse(
        &self,
        stack: &mut Vec<[u32; 2]>,
        overlaps: impl Fn(&B) -> bool,
        mut visit: impl FnMut(u32),
    ) -> u32 {
        stack.clear();
        let top = &self.top;
        let Some(root_bounds) = top.bounds.get(top.root as usize) else {
            return 0;
        };
        let mut visited = 1;
        if !overlaps(root_bounds) {
            return visited;
        }
        stack.push([TOP, top.root]);
        while let Some([_, n]) = stack.pop() {
            let [l, r] = top.children[n as usize];
            if l & LEAF != 0 {
                visited += self.enter_subtree(l & !LEAF, stack, &overlaps, &mut visit);
                continue;
            }
            visited += 2;
            let (ol, or) = (
                overlaps(&top.bounds[l as usize]),
                overlaps(&top.bounds[r as usize]),
            );
            if or {
                stack.push([TOP, r]);
            }
            if ol {
                stack.push([TOP, l]);
            }
        }
        visited
    }

    /// The part of [`Self::traverse`] at top leaf of subtree `s`: its root tested, then
    /// walked when it passes; returns the nodes tested.
    #[inline]
    fn enter_subtree(
        &self,
        s: u32,
        stack: &mut Vec<[u32; 2]>,
        overlaps: &impl Fn(&B) -> bool,
        visit: &mut impl FnMut(u32),
    ) -> u32 {
        let Some(st) = self.subtrees.get(s as usize) else {
            return 0;
        };
        if st.root == INVALID {
            return 0;
        }
        if !overlaps(&st.bounds[st.root as usize]) {
            return 1;
        }
        1 + Self::walk_subtree(st, stack, overlaps, visit)
    }

    /// The part of [`Self::traverse`] below a subtree's root (whose bounds passed): the
    /// nodes tested, on top of the entries already on `stack` (left as found).
    #[inline]
    fn walk_subtree(
        tree: &super::bvh::Tree<B>,
        stack: &mut Vec<[u32; 2]>,
        overlaps: &impl Fn(&B) -> bool,
        visit: &mut impl FnMut(u32),
    ) -> u32 {
        let base = stack.len();
        let mut visited = 0;
        let mut n = tree.root;
        loop {
            let [l, r] = tree.children[n as usize];
            if l & LEAF != 0 {
                for &slot in tree.leaves[(l & !LEAF) as usize].held() {
                    visit(slot);
                }
            } else {
                visited += 2;
                if let Some(next) = Self::descend(tree, [l, r], stack, overlaps) {
                    n = next;
                    continue;
                }
            }
            if stack.len() == base {
                return visited;
            }
            match stack.pop() {
                Some([_, m]) => n = m,
                None => return visited,
            }
        }
    }

    /// Tests both children `[l, r]` of an inner node of `tree`: returns the one to walk
    /// next (the left one when both pass, the right one then pushed on `stack`), or `None`
    /// when neither passes.
    #[inline(always)]
    fn descend(
        tree: &super::bvh::Tree<B>,
        [l, r]: [u32; 2],
        stack: &mut Vec<[u32; 2]>,
        overlaps: &impl Fn(&B) -> bool,
    ) -> Option<u32> {
        let (ol, or) = (
            overlaps(&tree.bounds[l as usize]),
            overlaps(&tree.bounds[r as usize]),
        );
        if ol {
            if or {
                stack.push([0, r]);
            }
            return Some(l);
        }
        or.then_some(r)
    }

    /// Replaces `out` by the primitives whose leaf bounds overlap the box `[min, max]`.
    pub fn query_aabb(&self, min: Vec3, max: Vec3, out: &mut Vec<u32>) {
        let mut stack = Vec::with_capacity(64);
        self.query_aabb_with(min, max, &mut stack, out);
    }

    /// [`Self::query_aabb`] with a caller-held traversal stack (no allocation once warm).
    pub fn query_aabb_with(&self, min: Vec3, max: Vec3, stack: &mut Vec<[u32; 2]>, out: &mut Vec<u32>) {
        out.clear();
        self.traverse(stack, |b| b.intersects_aabb(min, max), |s| out.push(s));
    }
}

/// Replaces `out` by every hit of `sweep` against the primitives of `bvh` (built over
/// `prims`), skipping excluded features: each primitive edge crossing the swept surface
/// ([`SweptHit::Edge`], once per primitive holding the edge) and each face the active edge
/// at t pierces ([`SweptHit::Face`]). A non-finite sweep hits nothing.
///
/// # Examples
/// ```
/// use incise_core::collision::{Bvh, ExcludedFeatures, SweptEdge, SweptQueryWorkspace, swept_hits};
/// use incise_core::glam::Vec3;
/// use incise_core::mesh::TriangleSet;
/// use incise_core::scene::procedural;
/// let m = procedural::sheet(4, 4, 1.0, 1.0);
/// let tris = TriangleSet::from_elements(m.triangles.clone());
/// let bvh: Bvh = Bvh::build_triangles(&m.positions, &tris);
/// // A scalpel stabbing down through the sheet while moving along x.
/// let sweep = SweptEdge::new(
///     Vec3::new(0.1, 0.4, 0.5), Vec3::new(0.1, 0.4, -0.5),
///     Vec3::new(0.6, 0.4, 0.5), Vec3::new(0.6, 0.4, -0.5),
/// );
/// let (mut ws, mut hits) = (SweptQueryWorkspace::new(), Vec::new());
/// swept_hits(&bvh, &m.positions, &tris, &ExcludedFeatures::new(), &sweep, &mut ws, &mut hits);
/// assert!(!hits.is_empty());
/// ```
pub fn swept_hits<B: BoundingVolume, P: Primitives>(
    bvh: &Bvh<B>,
    positions: &[Vec3],
    prims: &P,
    excluded: &ExcludedFeatures,
    sweep: &SweptEdge,
    ws: &mut SweptQueryWorkspace,
    out: &mut Vec<SweptHit>,
) {
    out.clear();
    ws.counters = SweptQueryCounters::default();
    if !sweep.is_finite() {
        ws.last_hit.clear();
        return;
    }
    // Warm start: the primitives hit last time come first.
    ws.begin_warm(bvh, prims);
    let cull = SweepCull::new(bvh, sweep);
    ws.gather_candidates(bvh, prims, |b: &B| cull.overlaps(b));
    // All candidates together: shared edges are tested once.
    if !ws.candidates.is_empty() {
        let prepared = SweepTest::new(sweep);
        prims.swept_hits_many(
            &ws.candidates,
            positions,
            excluded,
            &prepared,
            &mut ws.narrow,
            out,
        );
        ws.counters.unique_edges = ws.narrow.unique_edges;
        ws.counters.edge_tests = ws.narrow.edge_tests;
    }
    ws.remember_hits(out);
}

/// The culling of [`swept_hits`]: the sweep's box, and the separating-axis data of its
/// two triangles, only for a sweep that reaches the hierarchy's bounds (a query far from
/// the object stops at the root).
struct SweepCull {
    sweep_box: PreparedBox,
    prepared: Option<[PreparedTriangle; 2]>,
}

impl SweepCull {
    /// Prepares `sweep` against `bvh`.
    fn new<B: BoundingVolume>(bvh: &Bvh<B>, sweep: &SweptEdge) -> Self {
        let (min, max) = sweep.aabb();
        let prepared = bvh
            .root_bounds()
            .intersects_aabb(min, max)
            .then(|| sweep.triangles().map(PreparedTriangle::new));
        Self {
            sweep_box: PreparedBox::new(min, max),
            prepared,
        }
    }

    /// Whether bounds `b` may hold part of the swept surface.
    #[inline]
    fn overlaps<B: BoundingVolume>(&self, b: &B) -> bool {
        b.intersects_box(&self.sweep_box)
            && self
                .prepared
                .as_ref()
                .is_some_and(|[t0, t1]| b.intersects_prepared(t0) || b.intersects_prepared(t1))
    }
}

impl SweptQueryWorkspace {
    /// Starts the candidates with the primitives hit last time that `bvh` holds and `prims`
    /// keeps alive (the warm ones, also put in the warm set).
    fn begin_warm<B: BoundingVolume, P: Primitives>(&mut self, bvh: &Bvh<B>, prims: &P) {
        self.candidates.clear();
        self.warm_set.begin(self.last_hit.len());
        for &slot in &self.last_hit {
            if bvh.contains(slot) && prims.is_alive(slot as usize) {
                self.warm_set.insert(slot);
                self.candidates.push(slot);
            }
        }
        self.counters.warm_tested = self.candidates.len() as u32;
    }

    /// Appends the live primitives the traversal of `bvh` under `overlaps` reaches, the
    /// warm ones left out, to the candidates, and counts them and the nodes visited.
    fn gather_candidates<B: BoundingVolume, P: Primitives>(
        &mut self,
        bvh: &Bvh<B>,
        prims: &P,
        overlaps: impl Fn(&B) -> bool,
    ) {
        let Self {
            warm_set,
            stack,
            candidates,
            counters,
            ..
        } = self;
        let visited = bvh.traverse(stack, overlaps, |slot| {
            if !warm_set.contains(slot) && prims.is_alive(slot as usize) {
                candidates.push(slot);
            }
        });
        counters.candidates = candidates.len() as u32 - counters.warm_tested;
        counters.nodes_visited = visited;
    }

    /// Remembers the primitives `out` hits, in the order found (each run once).
    fn remember_hits(&mut self, out: &[SweptHit]) {
        self.last_hit.clear();
        for h in out.iter() {
            let p = h.primitive();
            if self.last_hit.last() != Some(&p) {
                self.last_hit.push(p);
            }
        }
    }
}

/// The reference for [`swept_hits`]: every live primitive tested exactly, in slot order.
pub fn swept_hits_brute_force<P: Primitives>(
    positions: &[Vec3],
    prims: &P,
    excluded: &ExcludedFeatures,
    sweep: &SweptEdge,
    out: &mut Vec<SweptHit>,
) {
    out.clear();
    if !sweep.is_finite() {
        return;
    }
    let prepared = SweepTest::new(sweep);
    for i in 0..prims.slot_count() {
        if prims.is_alive(i) {
            prims.swept_hits(i, positions, prims.excluded_mask(i, excluded), &prepared, out);
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::TOP;
    use crate::collision::bvh::LEAF;
    use crate::collision::{Aabb, BoundingVolume, Bvh, BvhParameters, Primitives};
    use crate::ids::INVALID;
    use crate::mesh::{ElementFlags, TetSet};
    use crate::scene::procedural;

    /// The walk `Bvh::traverse` replaced: one stack of `[tree, node]`, each node tested
    /// when popped. Returns the slots visited in order and the nodes tested.
    fn reference_walk(bvh: &Bvh, min: Vec3, max: Vec3) -> (Vec<u32>, u32) {
        let (mut out, mut visited, mut stack) = (Vec::new(), 0, Vec::new());
        if bvh.top.root != INVALID {
            stack.push([TOP, bvh.top.root]);
        }
        while let Some([t, n]) = stack.pop() {
            let tree = if t == TOP {
                &bvh.top
            } else {
                &bvh.subtrees[t as usize]
            };
            visited += 1;
            if !tree.bounds[n as usize].intersects_aabb(min, max) {
                continue;
            }
            let [l, r] = tree.children[n as usize];
            if l & LEAF != 0 {
                let payload = l & !LEAF;
                if t != TOP {
                    out.extend_from_slice(tree.leaves[payload as usize].held());
                } else if let Some(st) = bvh.subtrees.get(payload as usize)
                    && st.root != INVALID
                {
                    stack.push([payload, st.root]);
                }
            } else {
                stack.push([t, r]);
                stack.push([t, l]);
            }
        }
        (out, visited)
    }

    #[test]
    fn the_traversal_visits_the_slots_and_tests_the_nodes_of_the_reference_walk_in_its_order() {
        // Many small subtrees, made uneven by removals and insertions; boxes from tiny to
        // the whole block, and some missing it.
        let m = procedural::tet_block(6, 1.0);
        let mut tets = TetSet::from_elements(m.tets.clone());
        let params = BvhParameters {
            subtree_size: 64,
            rebuild_ratio: 1e9,
        };
        let mut bvh: Bvh = Bvh::build(&m.positions, &tets, params);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut stack, mut got) = (Vec::new(), Vec::new());
        let (mut slots, mut nodes) = (0, 0);
        for round in 0..6 {
            for _ in 0..40 {
                let c = Vec3::new(rng.random(), rng.random(), rng.random()) * 1.4 - 0.2;
                let h = Vec3::splat(rng.random_range(0.0f32..0.6));
                let (min, max) = (c - h, c + h);
                let (want, want_visited) = reference_walk(&bvh, min, max);
                let visited = bvh.traverse(
                    &mut stack,
                    |b: &Aabb| b.intersects_aabb(min, max),
                    |s| got.push(s),
                );
                assert_eq!(got, want, "round {round}: box {min} {max}");
                assert_eq!(visited, want_visited, "round {round}: box {min} {max}");
                slots += got.len();
                nodes += visited;
                got.clear();
            }
            for _ in 0..30 {
                let slot = rng.random_range(0..tets.slot_count());
                if tets.remove(slot) {
                    assert!(bvh.remove(slot as u32));
                }
            }
            for _ in 0..30 {
                let n = m.tets[rng.random_range(0..m.tets.len())];
                let slot = tets.insert(n, ElementFlags::CUT_CREATED);
                assert!(bvh.insert(slot as u32, tets.bounds(slot, &m.positions)));
            }
            bvh.finish_update(&m.positions, &tets);
            bvh.assert_well_formed(&m.positions, &tets);
        }
        assert!(slots > 5_000 && nodes > 5_000, "{slots} slots, {nodes} nodes");
        // An empty hierarchy tests nothing.
        let empty: Bvh = Bvh::build(&m.positions, &TetSet::from_elements(Vec::new()), params);
        assert_eq!(empty.traverse(&mut stack, |_: &Aabb| true, |s| got.push(s)), 0);
        assert!(got.is_empty());
    }
}
