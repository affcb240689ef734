//! Finishing a plan: the candidate nodes the cut faces separate duplicated (slivers kept
//! attached first), the planned tets validated, and the springs and masses the change
//! needs worked out, into a [`ReadyPlan`].

use std::collections::{BTreeSet, HashMap};

use super::{ReadyPlan, Source, TetRef, VolumeCutError, VolumePlan, is_flat, sorted2, sorted3};
use crate::cut::mass::redistribute;
use crate::cut::springs::spring_between;
use crate::mesh::geometry::{TET_EDGES, TET_FACES, tet_volume_f64};
use crate::mesh::union_find::UnionFind;

impl VolumePlan<'_> {
    /// Keeps every tet round a candidate node joined to one side: a tet all four of whose
    /// faces are cut faces would float free as a component of its own. That happens to a
    /// sliver whose four nodes all lie on the cut (snapped crossings on a face of the
    /// grid, the fourth node on the swept surface just off it): its own original marks
    /// the faces whose nodes are all cut nodes and the neighbouring original marks the one
    /// on their shared face (the seeded block stroke y0 = 0.25, tilt 0.064, bend 0.376,
    /// depth 0.569 detached one such tet at x = 0.58). Its largest face shared with
    /// another live tet stops being a cut face, so it stays with the tet across that face.
    fn keep_slivers_attached(&mut self) {
        let mut seen: BTreeSet<TetRef> = BTreeSet::new();
        let candidates: Vec<u32> = self.candidates.iter().copied().collect();
        for p in candidates {
            for r in self.tets_with_node(p) {
                if !seen.insert(r) {
                    continue;
                }
                let n = self.nodes_of(r);
                let faces = TET_FACES.map(|f| sorted3([n[f[0]], n[f[1]], n[f[2]]]));
                if faces.iter().all(|t| self.state.cut_faces.contains(t))
                    && let Some(t) = self.attaching_face(r, &faces)
                {
                    self.state.cut_faces.remove(&t);
                }
            }
        }
    }

    /// The face of tet `r` (its sorted `faces`) that keeps it attached: its largest one
    /// shared with another live tet (ties to the smallest ids); `None` when it shares none.
    fn attaching_face(&self, r: TetRef, faces: &[[u32; 3]; 4]) -> Option<[u32; 3]> {
        let shared = |t: &[u32; 3]| {
            self.tets_with_node(t[0])
                .into_iter()
                .any(|o| o != r && t.iter().all(|v| self.nodes_of(o).contains(v)))
        };
        let area = |t: &[u32; 3]| {
            let [a, b, c] = t.map(|v| self.rest(v));
            crate::mesh::geometry::triangle_area_f64(a, b, c)
        };
        faces
            .iter()
            .filter(|t| shared(t))
            .max_by(|a, b| area(a).total_cmp(&area(b)).then(b.cmp(a)))
            .copied()
    }

    /// Duplicates every candidate node whose star the cut faces separate.
    fn duplicate(&mut self) -> usize {
        self.keep_slivers_attached();
        let mut duplicated = 0;
        let candidates: Vec<u32> = self.candidates.iter().copied().collect();
        for p in candidates {
            let star = self.tets_with_node(p);
            if star.len() < 2 {
                continue;
            }
            let (roots, comps) = self.star_components(p, &star);
            // The first component keeps `p`; every other one gets a copy of it.
            for &root in comps.iter().skip(1) {
                let c = self.copy_node(p);
                duplicated += 1;
                for (i, &r) in star.iter().enumerate() {
                    if roots[i] == root {
                        self.relabel(r, p, c);
                    }
                }
            }
        }
        duplicated
    }

    /// The components of the `star` of node `p` joined across faces at `p` that are not
    /// cut faces: each tet's root, and the distinct roots in first-seen order.
    fn star_components(&self, p: u32, star: &[TetRef]) -> (Vec<u32>, Vec<u32>) {
        let mut uf = UnionFind::new(star.len());
        let mut first: HashMap<[u32; 3], usize> = HashMap::new();
        for (i, &r) in star.iter().enumerate() {
            let n = self.nodes_of(r);
            for f in TET_FACES {
                let tri = sorted3([n[f[0]], n[f[1]], n[f[2]]]);
                if !tri.contains(&p) || self.state.cut_faces.contains(&tri) {
                    continue;
                }
                match first.get(&tri) {
                    Some(&j) => {
                        uf.union(i as u32, j as u32);
                    }
                    None => {
                        first.insert(tri, i);
                    }
                }
            }
        }
        let roots: Vec<u32> = (0..star.len() as u32).map(|i| uf.find(i)).collect();
        let mut comps: Vec<u32> = Vec::new();
        for &r in &roots {
            if !comps.contains(&r) {
                comps.push(r);
            }
        }
        (roots, comps)
    }

    /// A copy of node `p` across the cut, on the same split edge, face or interior point.
    fn copy_node(&mut self, p: u32) -> u32 {
        let c = self.new_node(Source::Copy(p));
        if let Some(&s) = self.state.split_of.get(&p) {
            self.state.split_of.insert(c, s);
        }
        if let Some(&f) = self.state.face_of.get(&p) {
            self.state.face_of.insert(c, f);
        }
        if let Some(&b) = self.state.interior_of.get(&p) {
            self.state.interior_of.insert(c, b);
        }
        c
    }

    /// Moves tet `r` from node `p` to its copy `c`: its cut faces at `p` copied to `c`,
    /// its group's corners relabelled, the tet itself rewritten (a new one in place, an
    /// existing slot replaced).
    fn relabel(&mut self, r: TetRef, p: u32, c: u32) {
        let n = self.nodes_of(r);
        for f in TET_FACES {
            let tri = sorted3([n[f[0]], n[f[1]], n[f[2]]]);
            if tri.contains(&p) && self.state.cut_faces.contains(&tri) {
                self.state
                    .cut_faces
                    .insert(sorted3(tri.map(|v| if v == p { c } else { v })));
            }
        }
        let relabelled = n.map(|v| if v == p { c } else { v });
        let group = self.group_of(r);
        if let Some(g) = group {
            self.relabel_corner(g, p, c);
        }
        match r {
            TetRef::New(j) => {
                self.new_tets[j].nodes = relabelled;
                self.new_by_node.entry(c).or_default().push(j);
            }
            TetRef::Slot(_) => {
                let flags = self.flags_of(r);
                self.remove(r);
                self.insert(relabelled, flags, group);
            }
        }
    }

    /// Replaces corner `p` of group `g`'s original by its copy `c`.
    fn relabel_corner(&mut self, g: u32, p: u32, c: u32) {
        self.touch_group(g);
        if let Some(Some((corners, _))) = self.groups.get_mut(&g) {
            for v in corners.iter_mut() {
                if *v == p {
                    *v = c;
                }
            }
        }
    }

    /// Finishes the plan (duplications, springs, masses) and validates it.
    pub(crate) fn finish(mut self) -> Result<ReadyPlan, VolumeCutError> {
        let duplicated = self.duplicate();
        self.validate_tets()?;
        let (before, after) = self.edges_before_after();
        let springs_remove = self.springs_to_remove(&before, &after);
        let springs_add = self.springs_to_add(&before, &after);
        let masses = self.redistributed_masses()?;
        Ok(ReadyPlan {
            state: self.state,
            base: self.base,
            new_nodes: self.new_nodes,
            removed: self.removed_order,
            new_tets: self.new_tets,
            groups: self.groups,
            springs_remove,
            springs_add,
            masses,
            candidates: self.candidates.into_iter().collect(),
            duplicated,
            tets_cut: self.tets_cut,
            tets_created: self.tets_created,
            temporary_created: self.temporary_created,
            transfers: self.transfers.into_iter().collect(),
        })
    }

    /// Checks every planned tet: no repeated node, and a rest volume above 1e-12 of its
    /// longest edge cubed.
    fn validate_tets(&self) -> Result<(), VolumeCutError> {
        let key = self.last_key;
        for t in self.new_tets.iter().filter(|t| t.alive) {
            let n = t.nodes;
            let p = n.map(|v| self.rest(v));
            let v = tet_volume_f64(p[0], p[1], p[2], p[3]);
            let repeated = (0..4).any(|i| (0..i).any(|j| n[i] == n[j]));
            if repeated || is_flat(v, &p, 1e-12) {
                return Err(VolumeCutError::DegenerateTet {
                    key,
                    nodes: n,
                    volume: v,
                });
            }
        }
        Ok(())
    }

    /// The edges of the removed tets and of the new ones.
    fn edges_before_after(&self) -> (BTreeSet<[u32; 2]>, BTreeSet<[u32; 2]>) {
        let edges_of = |n: [u32; 4]| TET_EDGES.map(|e| sorted2(n[e[0]], n[e[1]]));
        let mut before: BTreeSet<[u32; 2]> = BTreeSet::new();
        for &s in &self.removed_order {
            before.extend(edges_of(self.tets().get(s)));
        }
        let mut after: BTreeSet<[u32; 2]> = BTreeSet::new();
        for t in self.new_tets.iter().filter(|t| t.alive) {
            after.extend(edges_of(t.nodes));
        }
        (before, after)
    }

    /// The springs of edges of removed tets that no tet uses any more.
    fn springs_to_remove(&self, before: &BTreeSet<[u32; 2]>, after: &BTreeSet<[u32; 2]>) -> Vec<usize> {
        let obj = self.obj;
        let topo = obj.topology();
        let mut springs_remove = Vec::new();
        for e in before.difference(after) {
            let used = topo.edge_id(e[0], e[1]).is_some_and(|id| {
                topo.edge_elements()
                    .row(id)
                    .iter()
                    .any(|&t| !self.removed.contains(&(t as usize)))
            });
            if !used && let Some(s) = spring_between(obj, e[0], e[1]) {
                springs_remove.push(s);
            }
        }
        springs_remove
    }

    /// A spring (at its rest length) for each new edge that has none.
    fn springs_to_add(
        &self,
        before: &BTreeSet<[u32; 2]>,
        after: &BTreeSet<[u32; 2]>,
    ) -> Vec<([u32; 2], f32)> {
        let mut springs_add = Vec::new();
        for e in after.difference(before) {
            if spring_between(self.obj, e[0], e[1]).is_none() {
                springs_add.push((*e, (self.rest(e[0]) - self.rest(e[1])).length()));
            }
        }
        springs_add
    }

    /// Masses: the nodes of removed and new tets share their old total by dual volume.
    fn redistributed_masses(&self) -> Result<Vec<(u32, f32)>, VolumeCutError> {
        let mut affected: BTreeSet<u32> = BTreeSet::new();
        for &s in &self.removed_order {
            affected.extend(self.tets().get(s));
        }
        for t in self.new_tets.iter().filter(|t| t.alive) {
            affected.extend(t.nodes);
        }
        let affected: Vec<u32> = affected.into_iter().collect();
        let total: f64 = affected
            .iter()
            .filter(|&&n| n < self.base)
            .map(|&n| self.obj.nodes().masses()[n as usize] as f64)
            .sum();
        let dual: Vec<f64> = affected.iter().map(|&n| self.dual_volume(n)).collect();
        if affected.is_empty() {
            return Ok(Vec::new());
        }
        let m = redistribute(total, &dual).ok_or(VolumeCutError::Mass)?;
        Ok(affected.into_iter().zip(m).collect())
    }

    /// A quarter of the rest volume of every planned tet round node `n`.
    fn dual_volume(&self, n: u32) -> f64 {
        self.tets_with_node(n)
            .iter()
            .map(|&r| {
                let p = self.nodes_of(r).map(|v| self.rest(v));
                0.25 * tet_volume_f64(p[0], p[1], p[2], p[3])
            })
            .sum()
    }
}
