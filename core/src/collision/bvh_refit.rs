//! Refitting a [`Bvh`] to moved nodes (parallel, bottom-up) and the deferred update that
//! ends a cut (tighten the touched paths, rebuild when the SAH cost degraded).

use glam::Vec3;
use rayon::prelude::*;

use super::bounds::BoundingVolume;
use super::bvh::{Bvh, Leaf, QUIET_REFITS, RefitPlan, Tree};
use super::bvh::{LEAF, LEAF_SIZE};
use super::primitives::Primitives;
use crate::ids::INVALID;

/// What [`Bvh::finish_update`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BvhUpdate {
    /// Whether the hierarchy was rebuilt from scratch.
    pub rebuilt: bool,
    /// SAH cost against the cost after the last build, measured before any rebuild
    /// (`None` when the quality was not measured this time).
    pub quality_ratio: Option<f64>,
}

/// Appends the points of leaf record `leaf` for `np` positions to `points`, first copying
/// the nodes of slots inserted since the last refit: each node once, sorted, for bounds
/// that are the bound of their points' union, else four per primitive. Returns whether
/// every slot was in `prims` (`complete`) and whether a primitive was left out for a node
/// out of range.
fn gather_leaf<B: BoundingVolume, P: Primitives>(
    leaf: &mut Leaf,
    prims: &P,
    np: usize,
    points: &mut Vec<u32>,
) -> (bool, bool) {
    let (mut complete, mut left_out) = (true, false);
    let from = points.len();
    for j in 0..LEAF_SIZE {
        let slot = leaf.slots[j];
        if slot == INVALID {
            break;
        }
        if leaf.nodes[j][0] == INVALID {
            // A slot the element set does not hold yet is left out; the plan is then
            // rebuilt at every refit until it is there.
            if slot as usize >= prims.slot_count() {
                complete = false;
                continue;
            }
            leaf.nodes[j] = prims.leaf_nodes(slot as usize);
        }
        // A primitive with a node out of range bounds nothing (as `Primitives::bounds`).
        if leaf.nodes[j].iter().all(|&k| (k as usize) < np) {
            points.extend_from_slice(&leaf.nodes[j]);
        } else {
            left_out = true;
        }
    }
    if B::UNION_OF_POINTS {
        // Each node once: the box of the union is the merge of the primitives' boxes.
        sort_dedup_from(points, from);
    }
    (complete, left_out)
}

/// Sorts `points[from..]` and drops its repeats (the part before `from` is kept as is).
fn sort_dedup_from(points: &mut Vec<u32>, from: usize) {
    points[from..].sort_unstable();
    let mut w = from;
    for i in from..points.len() {
        if w == from || points[i] != points[w - 1] {
            points[w] = points[i];
            w += 1;
        }
    }
    points.truncate(w);
}

/// Recomputes the bounds of node `n` and of each of its ancestors from their children
/// (nothing for `INVALID`).
#[inline]
fn merge_up<B: BoundingVolume>(bounds: &mut [B], children: &[[u32; 2]], parents: &[u32], mut n: u32) {
    while n != INVALID {
        let [l, r] = children[n as usize];
        bounds[n as usize] = bounds[l as usize].merge(&bounds[r as usize]);
        n = parents[n as usize];
    }
}

/// The checked form of [`wide_sweeps`], for the subtree holding the last position (its
/// last leaf reads it with a checked load) or a column shorter than the plan needs.
fn checked_sweeps<B: BoundingVolume>(plan: &RefitPlan, bounds: &mut [B], positions: &[Vec3]) {
    for (&n, s) in plan.leaf_node.iter().zip(plan.point_start.windows(2)) {
        if n == INVALID {
            continue;
        }
        bounds[n as usize] = B::from_leaf_points(&plan.points[s[0] as usize..s[1] as usize], positions);
    }
    for &[n, l, r] in &plan.inner {
        if n == INVALID {
            continue;
        }
        B::merge_children(bounds, n as usize, l as usize, r as usize);
    }
}

/// Runs the leaf and inner sweeps of `plan` over `bounds`: unchecked where the plan allows
/// it, and then streamed out when `stream` asks for it and every node is an entry of the
/// plan. Returns whether they were streamed.
fn run_sweeps<B: BoundingVolume>(
    plan: &RefitPlan,
    bounds: &mut [B],
    positions: &[Vec3],
    stream: bool,
) -> bool {
    // The unchecked sweeps' precondition (see `wide_sweeps`).
    let wide = positions.len() >= plan.wide_len && plan.node_len <= bounds.len();
    let streamed = stream
        && B::STREAMS
        && wide
        && !plan.patched
        && plan.leaf_node.len() + plan.inner.len() == bounds.len();
    if streamed {
        // Every node of the column is an entry of the plan, so the sweeps write all of
        // a scratch column, which is streamed out whole (the column is not read first).
        B::with_column_scratch(bounds.len(), &mut |scratch| {
            // SAFETY: `wide` (`scratch.len() == bounds.len()`).
            #[allow(unsafe_code)]
            unsafe {
                wide_sweeps_dispatch(plan, scratch, positions)
            };
            B::stream_copy(scratch, bounds);
        });
    } else if wide {
        // SAFETY: `wide`.
        #[allow(unsafe_code)]
        unsafe {
            wide_sweeps_dispatch(plan, bounds, positions)
        };
    } else {
        checked_sweeps(plan, bounds, positions);
    }
    streamed
}

/// Column bytes past which [`Bvh::refit`] streams its subtrees' columns out (about the
/// last-level cache of the machines this was measured on, 8 MiB).
pub(crate) const STREAM_BYTES: usize = 8 << 20;

/// The leaf and inner sweeps of a plan without bounds checks.
///
/// # Safety
/// `positions.len() >= plan.wide_len` and `plan.node_len <= bounds.len()`, for a plan
/// whose entries `build_plan` wrote (they are only disabled after).
#[inline(always)]
#[allow(unsafe_code)]
pub(crate) unsafe fn wide_sweeps<B: BoundingVolume>(plan: &RefitPlan, bounds: &mut [B], positions: &[Vec3]) {
    for (&n, s) in plan.leaf_node.iter().zip(plan.point_start.windows(2)) {
        if n == INVALID {
            continue;
        }
        // SAFETY: `build_plan` alone writes `points`, `point_start`, `wide_len` and
        // `node_len`: `point_start` rises from 0 to `points.len()`, so the range is inside
        // `points`; every point is at most `wide_len − 2`, so below `positions.len() − 1`;
        // `n < node_len <= bounds.len()`.
        unsafe {
            let pts = plan.points.get_unchecked(s[0] as usize..s[1] as usize);
            *bounds.get_unchecked_mut(n as usize) = B::from_leaf_points_before_last(pts, positions);
        }
    }
    for &[n, l, r] in &plan.inner {
        if n == INVALID {
            continue;
        }
        // SAFETY: `n`, `l`, `r` < `node_len` <= `bounds.len()`.
        unsafe { B::merge_children_unchecked(bounds, n as usize, l as usize, r as usize) };
    }
}

/// [`wide_sweeps`] from the AVX build where the CPU has AVX.
///
/// # Safety
/// That of [`wide_sweeps`].
#[inline]
#[allow(unsafe_code)]
unsafe fn wide_sweeps_dispatch<B: BoundingVolume>(plan: &RefitPlan, bounds: &mut [B], positions: &[Vec3]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the caller's, and AVX was detected.
        unsafe { wide_sweeps_avx(plan, bounds, positions) };
        return;
    }
    // SAFETY: the caller's.
    unsafe { wide_sweeps(plan, bounds, positions) };
}

/// [`wide_sweeps`] compiled for AVX (three-operand instructions: no register copies), the
/// same operations and so the same bits.
///
/// # Safety
/// That of [`wide_sweeps`], and the CPU has AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[allow(unsafe_code)]
pub(crate) unsafe fn wide_sweeps_avx<B: BoundingVolume>(
    plan: &RefitPlan,
    bounds: &mut [B],
    positions: &[Vec3],
) {
    // SAFETY: the caller's.
    unsafe { wide_sweeps(plan, bounds, positions) }
}

impl RefitPlan {
    /// Empties the entries and points before a rebuild, for a tree of `node_count` nodes.
    fn clear_entries(&mut self, node_count: usize) {
        self.leaf_node.clear();
        self.point_start.clear();
        self.points.clear();
        self.inner.clear();
        self.entry_of.clear();
        self.entry_of.resize(node_count, INVALID);
        self.point_start.push(0);
    }

    /// Ends a rebuild for `np` positions: the unchecked sweeps' lengths, and a fresh,
    /// untouched plan (`complete`: every slot was in the element set; `left_out`: a
    /// primitive was left out for a node out of range).
    fn finish(&mut self, np: usize, complete: bool, left_out: bool) {
        self.wide_len = self.points.iter().max().map_or(0, |&m| m as usize + 2);
        self.node_len = self
            .inner
            .iter()
            .flatten()
            .chain(&self.leaf_node)
            .max()
            .map_or(0, |&m| m as usize + 1);
        self.positions_len = np;
        self.left_out = left_out;
        self.valid = complete;
        self.by_node_valid = false;
        self.patched = false;
        self.quiet = 0;
        self.touched.clear();
    }

    /// The points of leaf `k`.
    #[inline]
    fn leaf_points(&self, k: usize) -> &[u32] {
        &self.points[self.point_start[k] as usize..self.point_start[k + 1] as usize]
    }

    /// Builds `by_node` when it is not valid.
    fn ensure_by_node(&mut self) {
        if self.by_node_valid {
            return;
        }
        self.by_node.clear();
        for k in 0..self.leaf_node.len() {
            let pts = &self.points[self.point_start[k] as usize..self.point_start[k + 1] as usize];
            self.by_node.extend(pts.iter().map(|&p| [p, k as u32]));
        }
        self.by_node.sort_unstable();
        self.by_node.dedup();
        self.by_node_valid = true;
    }

    /// Replaces `leaves` by the leaves holding any of `nodes`, sorted, each once (needs a
    /// valid `by_node`).
    fn leaves_holding(&self, nodes: &[u32], leaves: &mut Vec<u32>) {
        leaves.clear();
        let by_node = &self.by_node;
        let (Some(first), Some(last)) = (by_node.first(), by_node.last()) else {
            return;
        };
        for &n in nodes {
            if n < first[0] || n > last[0] {
                continue;
            }
            let from = by_node.partition_point(|e| e[0] < n);
            leaves.extend(by_node[from..].iter().take_while(|e| e[0] == n).map(|e| e[1]));
        }
        leaves.sort_unstable();
        leaves.dedup();
    }
}

impl<B: BoundingVolume> Tree<B> {
    /// Rebuilds the flat refit sweep ([`super::bvh::RefitPlan`]) for `positions`' length,
    /// first copying the nodes of slots inserted since the last refit into their leaves.
    fn build_plan<P: Primitives>(&mut self, positions: &[Vec3], prims: &P) {
        self.ensure_order();
        let Tree {
            bounds,
            children,
            leaves,
            post_order,
            plan,
            ..
        } = self;
        plan.clear_entries(bounds.len());
        let np = positions.len();
        let mut complete = true;
        let mut left_out = false;
        for &n in post_order.iter() {
            let [l, r] = children[n as usize];
            if l & LEAF == 0 {
                plan.entry_of[n as usize] = plan.inner.len() as u32;
                plan.inner.push([n, l, r]);
                continue;
            }
            let (c, o) = gather_leaf::<B, P>(&mut leaves[(l & !LEAF) as usize], prims, np, &mut plan.points);
            complete &= c;
            left_out |= o;
            plan.entry_of[n as usize] = LEAF | plan.leaf_node.len() as u32;
            plan.leaf_node.push(n);
            plan.point_start.push(plan.points.len() as u32);
        }
        plan.finish(np, complete, left_out);
    }

    /// Whether the plan matches the tree for `np` positions and no path awaits tightening:
    /// then the bounds of the leaves whose points did not move are those a full refit gives.
    fn plan_current(&self, np: usize) -> bool {
        self.plan.valid && !self.plan.patched && !self.plan_stale_len(np) && self.dirty.is_empty()
    }

    /// Whether `np` positions need a new plan: fewer than it was built for, or more when
    /// it left a primitive out for a node then out of range (appended nodes keep it: every
    /// point it holds is still in range, so a new plan would be the same).
    fn plan_stale_len(&self, np: usize) -> bool {
        np < self.plan.positions_len || (np > self.plan.positions_len && self.plan.left_out)
    }

    /// Refits the leaves holding any of `nodes` and their ancestors (see
    /// [`Bvh::refit_nodes`]); the whole subtree when its plan is not current.
    fn refit_nodes_subtree<P: Primitives>(
        &mut self,
        nodes: &[u32],
        positions: &[Vec3],
        prims: &P,
        leaves: &mut Vec<u32>,
    ) {
        if !self.plan_current(positions.len()) {
            // A push moves a few nodes between queries: a fresh plan pays at once.
            if self.plan.patched {
                self.plan.valid = false;
            }
            self.refit_subtree(positions, prims, false);
            return;
        }
        self.plan.ensure_by_node();
        self.plan.leaves_holding(nodes, leaves);
        if !leaves.is_empty() {
            self.refit_moved_leaves(leaves, positions);
        }
    }

    /// Recomputes the plan's leaves `leaves` (sorted, each once) from their points, then
    /// their paths to the root.
    fn refit_moved_leaves(&mut self, leaves: &[u32], positions: &[Vec3]) {
        let Tree {
            bounds,
            children,
            parents,
            plan,
            ..
        } = self;
        // Every moved leaf first, from the same points as the full sweep (same bits) ...
        for &k in leaves.iter() {
            bounds[plan.leaf_node[k as usize] as usize] =
                B::from_leaf_points(plan.leaf_points(k as usize), positions);
        }
        // ... then each one's path to the root. A node is last recomputed by the last path
        // through it; a later change of either child would come from a path through it
        // too, so both children are final then: the merges are the full sweep's.
        for &k in leaves.iter() {
            merge_up(
                bounds,
                children,
                parents,
                parents[plan.leaf_node[k as usize] as usize],
            );
        }
    }

    /// Recomputes every bound bottom-up: all leaves from their points in one flat pass,
    /// then the inner nodes in post-order; then, when insertions or removals patched the
    /// plan, every touched leaf from its record and every touched node's path.
    ///
    /// The same bits as a fresh plan: a node on no touched path has the children it had
    /// when the plan was built and none of its leaves changed, so the sweeps compute it
    /// from the same values in the same way; every other node is recomputed by the paths
    /// after all leaves are final, and the last path through a node recomputes it after
    /// both its children are final (a later change of a child would come from a path
    /// through the node too). Disabled entries are skipped.
    /// Returns whether the sweeps were streamed out (`stream` asked for it and the plan
    /// allowed it).
    fn refit_subtree<P: Primitives>(&mut self, positions: &[Vec3], prims: &P, stream: bool) -> bool {
        self.prepare_plan(positions, prims);
        let streamed = run_sweeps(&self.plan, &mut self.bounds, positions, stream);
        self.dirty.clear();
        if self.plan.patched {
            self.repair_touched(positions, prims);
        }
        streamed
    }

    /// Makes the plan fit for a refit at `positions`: sorts the touched nodes, and rebuilds
    /// the plan when it is not valid, does not fit the positions' length, or was patched
    /// and then left alone long enough or patched too much.
    fn prepare_plan<P: Primitives>(&mut self, positions: &[Vec3], prims: &P) {
        if self.plan.patched {
            let t = &mut self.plan.touched;
            t.sort_unstable();
            t.dedup();
        }
        let limit = (self.plan.leaf_node.len() / 8).max(16);
        // A cut appends nodes every step it re-meshes: a longer positions array keeps the
        // plan unless it left a primitive out for a node then out of range (every point
        // it holds is still in range, so a new plan would be the same).
        if !self.plan.valid
            || self.plan_stale_len(positions.len())
            || (self.plan.patched && (self.plan.quiet >= QUIET_REFITS || self.plan.touched.len() > limit))
        {
            self.build_plan(positions, prims);
        }
    }

    /// After the sweeps of a patched plan: recomputes every touched leaf from its record,
    /// then every touched node's path to the root (see [`Self::refit_subtree`]).
    fn repair_touched<P: Primitives>(&mut self, positions: &[Vec3], prims: &P) {
        self.plan.quiet += 1;
        // Freed since touched (the removal that freed it touched a live node above).
        let children = &self.children;
        self.plan
            .touched
            .retain(|&n| (n as usize) < children.len() && children[n as usize][0] != INVALID);
        let complete = self.refit_touched_leaves(positions, prims);
        let Tree {
            bounds,
            children,
            parents,
            plan,
            ..
        } = self;
        for &n in &plan.touched {
            let a = if children[n as usize][0] & LEAF != 0 {
                parents[n as usize]
            } else {
                n
            };
            merge_up(bounds, children, parents, a);
        }
        if !complete {
            // A slot not in the element set yet: look again next time with a fresh plan.
            plan.valid = false;
        }
    }

    /// Recomputes every touched leaf from its record (copying the nodes of new slots);
    /// returns whether every slot was in `prims`.
    fn refit_touched_leaves<P: Primitives>(&mut self, positions: &[Vec3], prims: &P) -> bool {
        let Tree {
            bounds,
            children,
            leaves,
            plan,
            ..
        } = self;
        let mut complete = true;
        let scratch = &mut plan.points_scratch;
        for &n in &plan.touched {
            let [l, _] = children[n as usize];
            if l & LEAF != 0 {
                scratch.clear();
                let leaf = &mut leaves[(l & !LEAF) as usize];
                complete &= gather_leaf::<B, P>(leaf, prims, positions.len(), scratch).0;
                bounds[n as usize] = B::from_leaf_points(scratch, positions);
            }
        }
        complete
    }

    /// Recomputes the bounds of the ancestors of every dirty node.
    fn tighten_dirty(&mut self) {
        let dirty = std::mem::take(&mut self.dirty);
        for &d in &dirty {
            let mut n = d;
            while n != INVALID && (n as usize) < self.children.len() {
                if !self.is_leaf(n) {
                    let [l, r] = self.children[n as usize];
                    if l == INVALID || r == INVALID {
                        break; // freed since it was marked
                    }
                    self.bounds[n as usize] = self.bounds[l as usize].merge(&self.bounds[r as usize]);
                }
                n = self.parents[n as usize];
            }
        }
        self.dirty = dirty;
        self.dirty.clear();
    }
}

impl<B: BoundingVolume> Bvh<B> {
    /// Refits every bound to `positions` (the primitives' nodes moved, the topology did
    /// not): subtrees in parallel on `pool`, or on the calling thread when `pool` is `None`;
    /// the bits are the same either way.
    pub fn refit<P: Primitives>(&mut self, positions: &[Vec3], prims: &P, pool: Option<&rayon::ThreadPool>) {
        // A column larger than the caches, refitted by several threads (which together
        // saturate the memory bus), is streamed out: written, not read first. On one
        // thread the copy costs more than the reads it saves (measured:
        // docs/bench/history/collision.md, "the refit's sweeps unchecked, in AVX, streamed
        // out"); a smaller column is written in place and stays in
        // cache for the queries that follow.
        let threads = pool.map_or(1, |p| p.current_num_threads());
        let stream = threads > 1
            && self.subtrees.len() > 1
            && self.subtrees.iter().map(|t| t.bounds.len()).sum::<usize>() * size_of::<B>() > STREAM_BYTES;
        self.refit_streaming(positions, prims, pool, stream);
    }

    /// [`Self::refit`] with the choice of streaming the columns out made by the caller
    /// (the same bits either way); returns how many subtrees were streamed.
    pub(crate) fn refit_streaming<P: Primitives>(
        &mut self,
        positions: &[Vec3],
        prims: &P,
        pool: Option<&rayon::ThreadPool>,
        stream: bool,
    ) -> usize {
        let streamed = match pool {
            Some(pool) if self.subtrees.len() > 1 => pool.install(|| {
                self.subtrees
                    .par_iter_mut()
                    .map(|t| t.refit_subtree(positions, prims, stream))
                    .filter(|&s| s)
                    .count()
            }),
            _ => self
                .subtrees
                .iter_mut()
                .map(|t| t.refit_subtree(positions, prims, stream))
                .filter(|&s| s)
                .count(),
        };
        self.refit_top();
        streamed
    }

    /// Refits the bounds to `positions` after only `nodes` moved (in any order, repeats
    /// allowed): the leaves holding one of them and their ancestors, so the cost follows
    /// the nodes, not the mesh. A subtree changed by insertions or removals since its last
    /// refit (or with paths awaiting [`Self::finish_update`]) is refitted whole.
    ///
    /// The bounds are then bit for bit those of [`Self::refit`], provided every other node
    /// of `prims` is where it was at the last refit (a [`Self::refit`] or `refit_nodes`
    /// for the same positions' length): this is the refit of a push, which moves a few
    /// nodes between queries.
    pub fn refit_nodes<P: Primitives>(&mut self, nodes: &[u32], positions: &[Vec3], prims: &P) {
        if nodes.is_empty() && self.subtrees.iter().all(|t| t.plan_current(positions.len())) {
            return;
        }
        let mut leaves = std::mem::take(&mut self.refit_leaves.0);
        for t in &mut self.subtrees {
            t.refit_nodes_subtree(nodes, positions, prims, &mut leaves);
        }
        self.refit_leaves.0 = leaves;
        self.refit_top();
    }

    /// Recomputes the top tree's bounds from the subtrees' roots.
    pub(crate) fn refit_top(&mut self) {
        let Self { top, subtrees, .. } = self;
        top.ensure_order();
        for &n in top.post_order.iter() {
            let [l, r] = top.children[n as usize];
            top.bounds[n as usize] = if l & super::bvh::LEAF != 0 {
                let t = &subtrees[(l & !super::bvh::LEAF) as usize];
                if t.root == INVALID {
                    B::empty()
                } else {
                    t.bounds[t.root as usize]
                }
            } else {
                top.bounds[l as usize].merge(&top.bounds[r as usize])
            };
        }
        top.dirty.clear();
    }

    /// Replaces the leaves of re-meshed primitives and ends the update (what a cut step
    /// does to its BVH): every slot in `slots` (any order, repeats allowed) loses its leaf,
    /// each one `prims` holds alive gets a new leaf bounded at `positions` (removals first,
    /// so the insertions start where they left the tree), then [`Self::finish_update`].
    /// Nothing is done when `slots` is empty (`rebuilt: false`, no quality measured).
    ///
    /// # Examples
    /// ```
    /// use incise_core::collision::Bvh;
    /// use incise_core::mesh::{ElementFlags, TetSet};
    /// use incise_core::scene::procedural;
    /// let m = procedural::tet_block(2, 1.0);
    /// let mut tets = TetSet::from_elements(m.tets.clone());
    /// let mut bvh: Bvh = Bvh::build_tets(&m.positions, &tets);
    /// tets.remove(3);
    /// let new = tets.insert(m.tets[3], ElementFlags::CUT_CREATED);
    /// bvh.replace_leaves([3, new], &m.positions, &tets);
    /// bvh.assert_well_formed(&m.positions, &tets);
    /// ```
    pub fn replace_leaves<P: Primitives>(
        &mut self,
        slots: impl IntoIterator<Item = usize>,
        positions: &[Vec3],
        prims: &P,
    ) -> BvhUpdate {
        // Slots past u32 cannot have a leaf (`insert` refuses them too).
        let mut slots: Vec<u32> = slots.into_iter().filter_map(|s| u32::try_from(s).ok()).collect();
        if slots.is_empty() {
            return BvhUpdate {
                rebuilt: false,
                quality_ratio: None,
            };
        }
        slots.sort_unstable();
        slots.dedup();
        for &s in &slots {
            self.remove(s);
        }
        for &s in &slots {
            if prims.is_alive(s as usize) {
                self.insert(s, prims.bounds::<B>(s as usize, positions));
            }
        }
        self.finish_update(positions, prims)
    }

    /// Ends a batch of [`Self::remove`] / [`Self::insert`] calls (the end of a cut): tightens
    /// the bounds along the touched paths, and, when enough mutations accumulated since the
    /// last check (`max(32, leaves / 64)`), measures the SAH cost and rebuilds if it exceeds
    /// `rebuild_ratio` × the cost after the last build.
    pub fn finish_update<P: Primitives>(&mut self, positions: &[Vec3], prims: &P) -> BvhUpdate {
        for t in &mut self.subtrees {
            t.tighten_dirty();
        }
        self.refit_top();
        let interval = (self.leaf_count() / 64).max(32);
        if self.mutations < interval {
            return BvhUpdate {
                rebuilt: false,
                quality_ratio: None,
            };
        }
        let ratio = self.quality_ratio();
        let rebuilt = ratio > self.params.rebuild_ratio as f64 || !ratio.is_finite();
        if rebuilt {
            self.rebuild(positions, prims);
        } else {
            // Measure again only after another interval of mutations.
            self.mutations = 0;
        }
        BvhUpdate {
            rebuilt,
            quality_ratio: Some(ratio),
        }
    }
}
