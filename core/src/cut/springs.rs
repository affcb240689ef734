//! Spring planning of a re-mesh: springs of removed edges go, new edges get springs
//! with rest length `|X_a − X_b|` (material copied from the edge they descend from), and
//! non-edge springs (between the layers of a layered surface) at a duplicated node are
//! re-attached to the side their partner is on, or duplicated so every side keeps one.

use std::collections::{HashMap, HashSet};

use glam::Vec3;

use crate::cut::planner::{Planner, sorted2};
use crate::cut::transaction::TriRef;
use crate::mesh::object::DeformableObject;
use crate::mesh::springs::SpringMaterial;

/// A duplicated node: the node, its fan components, and its copies (`copies[0]` is the
/// node itself, `copies[c]` holds component `c`).
pub(crate) type Split = (u32, Vec<Vec<TriRef>>, Vec<u32>);

pub(crate) fn tri_edges(t: [u32; 3]) -> [[u32; 2]; 3] {
    [sorted2(t[0], t[1]), sorted2(t[1], t[2]), sorted2(t[2], t[0])]
}

pub(crate) fn spring_between(obj: &DeformableObject, a: u32, b: u32) -> Option<usize> {
    if a as usize >= obj.nodes().len() || b as usize >= obj.nodes().len() {
        return None;
    }
    let ep = obj.springs().endpoints();
    obj.topology()
        .node_springs()
        .row(a as usize)
        .iter()
        .map(|&s| s as usize)
        .find(|&s| sorted2(ep[s][0], ep[s][1]) == sorted2(a, b))
}

pub(crate) fn material_of(obj: &DeformableObject, s: usize) -> SpringMaterial {
    let sp = obj.springs();
    SpringMaterial {
        stiffness: sp.stiffnesses()[s],
        damping: sp.dampings()[s],
        law: sp.laws()[s],
        breaking_force: obj.material().breaking_force,
    }
}

pub(crate) fn plan_springs(pl: &mut Planner<'_>, splits: &[Split]) {
    let obj = pl.obj;
    let topo = obj.topology();
    let mut before: HashSet<[u32; 2]> = HashSet::new();
    let mut affected_slots: HashSet<usize> = pl.plan.removed.iter().copied().collect();
    for &s in &pl.plan.removed {
        before.extend(tri_edges(obj.triangles().get(s)));
    }
    for &s in pl.plan.modified.keys() {
        before.extend(tri_edges(obj.triangles().get(s)));
        affected_slots.insert(s);
    }
    let mut after: HashSet<[u32; 2]> = HashSet::new();
    for (t, _) in &pl.plan.inserted {
        after.extend(tri_edges(*t));
    }
    for t in pl.plan.modified.values() {
        after.extend(tri_edges(*t));
    }
    let mut removed_springs: Vec<usize> = Vec::new();
    let mut before_sorted: Vec<_> = before.difference(&after).copied().collect();
    before_sorted.sort_unstable();
    for e in before_sorted {
        let still_used = topo.edge_id(e[0], e[1]).is_some_and(|id| {
            topo.edge_elements()
                .row(id)
                .iter()
                .any(|&s| !affected_slots.contains(&(s as usize)))
        });
        if !still_used && let Some(s) = spring_between(obj, e[0], e[1]) {
            removed_springs.push(s);
        }
    }
    let mut after_sorted: Vec<_> = after.iter().copied().collect();
    after_sorted.sort_unstable();
    for e in after_sorted {
        let exists = e[1] < pl.plan.base && topo.edge_id(e[0], e[1]).is_some();
        if exists {
            continue;
        }
        let (oa, ob) = (pl.origin(e[0]), pl.origin(e[1]));
        let mat = spring_between(obj, oa, ob)
            .map(|s| material_of(obj, s))
            .unwrap_or(*obj.material());
        let l = (pl.rest(e[0]) - pl.rest(e[1])).length();
        pl.plan.springs_add.push((e, l, mat));
    }
    // Non-edge springs (between layers) at duplicated nodes: each side keeps its own.
    for (p, comps, copies) in splits {
        if *p >= pl.plan.base {
            continue;
        }
        let rp = pl.rest(*p);
        let offsets: Vec<Vec3> = comps
            .iter()
            .map(|c| {
                let mut s = Vec3::ZERO;
                for &t in c {
                    let n = pl.nodes_of(t);
                    s += (pl.rest(n[0]) + pl.rest(n[1]) + pl.rest(n[2])) / 3.0;
                }
                s / c.len().max(1) as f32 - rp
            })
            .collect();
        let ep = obj.springs().endpoints();
        for &s in topo.node_springs().row(*p as usize) {
            let s = s as usize;
            let e = ep[s];
            let x = if e[0] == *p { e[1] } else { e[0] };
            if topo.edge_id(*p, x).is_some() || removed_springs.contains(&s) {
                continue;
            }
            let side = side_of_partner(pl, x, &offsets);
            match side {
                Some(0) => {}
                Some(c) => {
                    let ne = if e[0] == *p {
                        [copies[c], x]
                    } else {
                        [x, copies[c]]
                    };
                    pl.plan.springs_reattach.push((s, ne));
                }
                None => {
                    let l = obj.springs().rest_lengths()[s];
                    for &c in &copies[1..] {
                        pl.plan.springs_add.push(([c, x], l, material_of(obj, s)));
                    }
                }
            }
        }
    }
    pl.plan.springs_remove = removed_springs;
}

/// The side (component index) a non-edge spring partner `x` belongs to, or `None` when
/// `x`'s own fan is closed or ambiguous (then the spring is duplicated to every side).
pub(crate) fn side_of_partner(pl: &Planner<'_>, x: u32, offsets: &[Vec3]) -> Option<usize> {
    let obj = pl.obj;
    let fan = pl.current_fan(x);
    if fan.is_empty() {
        return None;
    }
    // A closed fan (every edge at x shared by two triangles) is not split: duplicate.
    let mut count: HashMap<u32, usize> = HashMap::new();
    let mut c = Vec3::ZERO;
    for &s in &fan {
        let n = obj.triangles().get(s);
        for &y in &n {
            if y != x {
                *count.entry(y).or_default() += 1;
            }
        }
        c += (pl.rest(n[0]) + pl.rest(n[1]) + pl.rest(n[2])) / 3.0;
    }
    if count.values().all(|&k| k == 2) {
        return None;
    }
    let dx = c / fan.len() as f32 - pl.rest(x);
    let mut dots: Vec<(f32, usize)> = offsets
        .iter()
        .enumerate()
        .map(|(i, d)| (d.normalize_or_zero().dot(dx.normalize_or_zero()), i))
        .collect();
    dots.sort_by(|a, b| b.0.total_cmp(&a.0));
    if dots.len() >= 2 && dots[0].0 - dots[1].0 > 0.3 {
        Some(dots[0].1)
    } else {
        None
    }
}
