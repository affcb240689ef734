//! The overlay of the tet set that a plan edits: the tets, nodes and groups as planned
//! (existing slots less the removed ones, plus the inserted tets and new nodes), found
//! through the object's topology and the plan's own per-node index.

use glam::Vec3;

use super::{NewNode, NewTet, Source, TetRef, VolumePlan};
use crate::cut::volume::record::VolumeKey;
use crate::mesh::elements::ElementFlags;

impl<'a> VolumePlan<'a> {
    pub(super) fn tets(&self) -> &'a crate::mesh::TetSet {
        self.obj.tets().expect("a volume")
    }

    pub(super) fn rest(&self, n: u32) -> Vec3 {
        if n < self.base {
            self.obj.nodes().rest_positions()[n as usize]
        } else {
            self.new_nodes[(n - self.base) as usize].rest
        }
    }

    pub(super) fn nodes_of(&self, r: TetRef) -> [u32; 4] {
        match r {
            TetRef::Slot(s) => self.tets().get(s),
            TetRef::New(i) => self.new_tets[i].nodes,
        }
    }

    fn alive(&self, r: TetRef) -> bool {
        match r {
            TetRef::Slot(s) => self.tets().is_alive(s) && !self.removed.contains(&s),
            TetRef::New(i) => self.new_tets[i].alive,
        }
    }

    pub(super) fn group_of(&self, r: TetRef) -> Option<u32> {
        match r {
            TetRef::Slot(s) => {
                let g = *self.state.piece_group.get(&s)?;
                match self.groups.get(&g) {
                    Some(None) => None,
                    _ => Some(g),
                }
            }
            TetRef::New(i) => self.new_tets[i].group,
        }
    }

    pub(super) fn flags_of(&self, r: TetRef) -> ElementFlags {
        match r {
            TetRef::Slot(s) => self.tets().flags(s),
            TetRef::New(i) => self.new_tets[i].flags,
        }
    }

    /// The pre-existing tets around `p` (through its springs: every tet edge has one).
    fn old_tets_with_node(&self, p: u32, out: &mut Vec<TetRef>) {
        if p >= self.base {
            return;
        }
        let topo = self.obj.topology();
        let ep = self.obj.springs().endpoints();
        for &s in topo.node_springs().row(p as usize) {
            let e = ep[s as usize];
            let q = if e[0] == p { e[1] } else { e[0] };
            if let Some(id) = topo.edge_id(p, q) {
                for &t in topo.edge_elements().row(id) {
                    out.push(TetRef::Slot(t as usize));
                }
            }
        }
    }

    /// Live tets of the plan holding node `p`, deterministic order.
    pub(super) fn tets_with_node(&self, p: u32) -> Vec<TetRef> {
        let mut out = Vec::new();
        self.old_tets_with_node(p, &mut out);
        if let Some(v) = self.new_by_node.get(&p) {
            out.extend(v.iter().map(|&i| TetRef::New(i)));
        }
        out.sort_unstable();
        out.dedup();
        out.retain(|&r| self.alive(r) && self.nodes_of(r).contains(&p));
        out
    }

    pub(super) fn tets_with_edge(&self, a: u32, b: u32) -> Vec<TetRef> {
        let mut out = Vec::new();
        if a < self.base && b < self.base {
            let topo = self.obj.topology();
            if let Some(id) = topo.edge_id(a, b) {
                out.extend(
                    topo.edge_elements()
                        .row(id)
                        .iter()
                        .map(|&t| TetRef::Slot(t as usize)),
                );
            }
        }
        if let Some(v) = self.new_by_node.get(&a) {
            out.extend(v.iter().map(|&i| TetRef::New(i)));
        }
        out.sort_unstable();
        out.dedup();
        out.retain(|&r| {
            let n = self.nodes_of(r);
            self.alive(r) && n.contains(&a) && n.contains(&b)
        });
        out
    }

    pub(super) fn remove(&mut self, r: TetRef) {
        match r {
            TetRef::Slot(s) => {
                if self.removed.insert(s) {
                    self.removed_order.push(s);
                }
            }
            TetRef::New(i) => self.new_tets[i].alive = false,
        }
        if let Some(g) = self.group_of(r) {
            self.touch_group(g);
            if let Some(Some((_, p))) = self.groups.get_mut(&g) {
                p.retain(|&x| x != r);
            }
        }
    }

    pub(super) fn insert(&mut self, nodes: [u32; 4], flags: ElementFlags, group: Option<u32>) -> TetRef {
        let i = self.new_tets.len();
        self.new_tets.push(NewTet {
            nodes,
            flags,
            group,
            alive: true,
        });
        for &n in &nodes {
            self.new_by_node.entry(n).or_default().push(i);
        }
        let r = TetRef::New(i);
        if let Some(g) = group {
            self.touch_group(g);
            if let Some(Some((_, p))) = self.groups.get_mut(&g) {
                p.push(r);
            }
        }
        r
    }

    /// Copies group `g` from the state into the plan on first touch.
    pub(super) fn touch_group(&mut self, g: u32) {
        if self.groups.contains_key(&g) {
            return;
        }
        let entry = self
            .state
            .groups
            .get(&g)
            .map(|grp| (grp.corners, grp.pieces.iter().map(|&s| TetRef::Slot(s)).collect()));
        self.groups.insert(g, entry);
    }

    pub(super) fn new_node(&mut self, source: Source) -> u32 {
        let rest = match source {
            Source::Lerp { a, b, t } => self.rest(a).lerp(self.rest(b), t),
            Source::Copy(p) => self.rest(p),
            Source::Combo { n, w } => (0..4).map(|k| self.rest(n[k]) * w[k]).sum(),
        };
        self.new_nodes.push(NewNode { source, rest });
        self.base + self.new_nodes.len() as u32 - 1
    }

    /// The group of `r`; a plain tet becomes the original of a new group.
    pub(super) fn ensure_group(&mut self, r: TetRef) -> u32 {
        if let Some(g) = self.group_of(r) {
            return g;
        }
        let n = self.nodes_of(r);
        let g = self.state.next_group;
        self.state.next_group += 1;
        self.groups.insert(g, Some((n, vec![r])));
        match r {
            TetRef::Slot(s) => {
                self.state.piece_group.insert(s, g);
                self.transfers.insert(s, g);
            }
            TetRef::New(i) => self.new_tets[i].group = Some(g),
        }
        g
    }

    /// The corners of a record's original, following transfers within this plan.
    pub(super) fn resolve(&self, key: VolumeKey) -> Option<(VolumeKey, [u32; 4])> {
        match key {
            VolumeKey::Tet(s) => match self.transfers.get(&s) {
                Some(&g) => self.resolve(VolumeKey::Group(g)),
                None => {
                    let r = TetRef::Slot(s);
                    (self.alive(r) && self.group_of(r).is_none()).then(|| (key, self.nodes_of(r)))
                }
            },
            VolumeKey::Group(g) => match self.groups.get(&g) {
                Some(Some((c, _))) => Some((key, *c)),
                Some(None) => None,
                None => self.state.groups.get(&g).map(|grp| (key, grp.corners)),
            },
        }
    }

    /// The pieces become permanent plain tets (pieces from earlier steps re-inserted).
    pub(super) fn make_permanent(&mut self, pieces: &[TetRef]) {
        for &r in pieces {
            let n = self.nodes_of(r);
            let flags = self.flags_of(r).difference(ElementFlags::TEMPORARY) | ElementFlags::CUT_CREATED;
            match r {
                TetRef::New(i) => {
                    self.new_tets[i].flags = flags;
                    self.new_tets[i].group = None;
                }
                TetRef::Slot(s) => {
                    if self.removed.insert(s) {
                        self.removed_order.push(s);
                    }
                    self.insert(n, flags, None);
                }
            }
        }
    }
}
