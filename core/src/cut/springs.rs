//! Spring planning of a re-mesh: springs of removed edges go, new edges get springs
//! with rest length `|X_a − X_b|` (material copied from the edge they descend from), and
//! non-edge springs (between the layers of a layered surface) at a duplicated node are
//! re-attached to the side their partner is on, or duplicated so every side keeps one.
//! On a layered surface a new edge or face point is also joined to the other layer: to the
//! point the cut made on the partner edge or in the partner triangle there, once that layer
//! is cut ([`plan_layer_links`]).

use std::collections::{HashMap, HashSet};

use glam::Vec3;

use crate::collision::proximity::closest_point_on_triangle;
use crate::cut::plan_types::{NewSource, TriRef};
use crate::cut::workspace::{PlanWorkspace, sorted2};
use crate::mesh::ObjectKind;
use crate::mesh::nodes::NodeFlags;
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

/// Plans the springs of a re-mesh: those of the mesh edges it removes go, its new edges
/// get springs, and the non-edge springs at its duplicated nodes `splits` follow their
/// side (and, on a layered surface, new points are linked to the other layer).
pub(crate) fn plan_springs(pl: &mut PlanWorkspace<'_>, splits: &[Split]) {
    let change = EdgeChange::of(pl);
    let removed_springs = change.lost_springs(pl.obj);
    plan_edge_springs(pl, &change.after);
    // Non-edge springs (between layers) at duplicated nodes: each side keeps its own.
    for split in splits {
        plan_split_springs(pl, split, &removed_springs);
    }
    pl.plan.springs_remove = removed_springs;
    if pl.obj.kind() == ObjectKind::Layered {
        plan_layer_links(pl, splits);
    }
}

/// The mesh edges a plan changes: those of the triangles it removes or relabels
/// (`before`), those of the triangles it inserts or relabels (`after`), and the slots it
/// removes or relabels.
struct EdgeChange {
    before: HashSet<[u32; 2]>,
    after: HashSet<[u32; 2]>,
    affected_slots: HashSet<usize>,
}

impl EdgeChange {
    /// The edges and slots `pl`'s plan changes.
    fn of(pl: &PlanWorkspace<'_>) -> Self {
        let tris = pl.obj.triangles();
        let mut before: HashSet<[u32; 2]> = HashSet::new();
        let mut affected_slots: HashSet<usize> = pl.plan.removed.iter().copied().collect();
        for &s in &pl.plan.removed {
            before.extend(tri_edges(tris.get(s)));
        }
        for &s in pl.plan.modified.keys() {
            before.extend(tri_edges(tris.get(s)));
            affected_slots.insert(s);
        }
        let mut after: HashSet<[u32; 2]> = HashSet::new();
        for (t, _) in &pl.plan.inserted {
            after.extend(tri_edges(*t));
        }
        for t in pl.plan.modified.values() {
            after.extend(tri_edges(*t));
        }
        Self {
            before,
            after,
            affected_slots,
        }
    }

    /// The springs of the edges that are gone: in `before`, not in `after`, and in no
    /// triangle the plan leaves alone (ascending by edge).
    fn lost_springs(&self, obj: &DeformableObject) -> Vec<usize> {
        let topo = obj.topology();
        let mut removed_springs: Vec<usize> = Vec::new();
        let mut before_sorted: Vec<_> = self.before.difference(&self.after).copied().collect();
        before_sorted.sort_unstable();
        for e in before_sorted {
            let still_used = topo.edge_id(e[0], e[1]).is_some_and(|id| {
                topo.edge_elements()
                    .row(id)
                    .iter()
                    .any(|&s| !self.affected_slots.contains(&(s as usize)))
            });
            if !still_used && let Some(s) = spring_between(obj, e[0], e[1]) {
                removed_springs.push(s);
            }
        }
        removed_springs
    }
}

/// A spring for each edge of `after` the mesh does not have yet (ascending by edge):
/// rest length its rest length, the material of the edge it descends from.
fn plan_edge_springs(pl: &mut PlanWorkspace<'_>, after: &HashSet<[u32; 2]>) {
    let obj = pl.obj;
    let topo = obj.topology();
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
}

/// The non-edge springs at an existing node the plan duplicates: each goes to the copy
/// on its partner's side ([`side_of_partner`]), or is duplicated to every copy where that
/// is undecided. Springs in `removed` are left alone.
fn plan_split_springs(pl: &mut PlanWorkspace<'_>, (p, comps, copies): &Split, removed: &[usize]) {
    let (p, obj) = (*p, pl.obj);
    if p >= pl.plan.base {
        return;
    }
    let topo = obj.topology();
    let offsets = fan_offsets(pl, p, comps);
    let ep = obj.springs().endpoints();
    for &s in topo.node_springs().row(p as usize) {
        let s = s as usize;
        let e = ep[s];
        let x = if e[0] == p { e[1] } else { e[0] };
        if topo.edge_id(p, x).is_some() || removed.contains(&s) {
            continue;
        }
        match side_of_partner(pl, x, &offsets) {
            Some(0) => {}
            Some(c) => {
                let ne = if e[0] == p { [copies[c], x] } else { [x, copies[c]] };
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

/// Per fan component of split node `p`: the direction from `p` to the mean centroid of
/// the component's triangles (at rest), which [`side_of_partner`] compares a partner with.
fn fan_offsets(pl: &PlanWorkspace<'_>, p: u32, comps: &[Vec<TriRef>]) -> Vec<Vec3> {
    let rp = pl.rest(p);
    comps
        .iter()
        .map(|c| {
            let mut s = Vec3::ZERO;
            for &t in c {
                let n = pl.nodes_of(t);
                s += (pl.rest(n[0]) + pl.rest(n[1]) + pl.rest(n[2])) / 3.0;
            }
            s / c.len().max(1) as f32 - rp
        })
        .collect()
}

/// The other layer's end of node `a`'s spring between the layers (one per node of a
/// layered surface: the spring that is not on a mesh edge and joins the two layers).
fn layer_partner(obj: &DeformableObject, a: u32) -> Option<(u32, usize)> {
    let (topo, f) = (obj.topology(), obj.nodes().flags());
    let ep = obj.springs().endpoints();
    let layer = |n: u32| f[n as usize].contains(NodeFlags::SECOND_LAYER);
    topo.node_springs().row(a as usize).iter().find_map(|&s| {
        let e = ep[s as usize];
        let x = if e[0] == a { e[1] } else { e[0] };
        (layer(x) != layer(a) && topo.edge_id(a, x).is_none()).then_some((x, s as usize))
    })
}

/// Layered surfaces: each point this plan creates on an edge `a–b` or inside a triangle
/// `a b c` is joined by a spring (rest length its rest distance, the material of `a`'s
/// spring between the layers) to the point the cut already made on the partner edge
/// `a'–b'` or in the partner triangle `a' b' c'` of the other layer, if any: the existing
/// node there closest to the same place, and each copy of it where that layer has opened.
/// A point duplicated by this plan joins each partner copy from the side the copy is on
/// ([`side_of_partner`]), or from every side where that is undecided (as the springs
/// between the layers of a duplicated original node). The layer cut later links to this
/// one's point when it is re-meshed. (Without this, points the cut made had springs in
/// their own layer only, and the lips of a cut came apart from the other layer; a face
/// point is the crack tip where a blade stopped inside a triangle.)
fn plan_layer_links(pl: &mut PlanWorkspace<'_>, splits: &[Split]) {
    let obj = pl.obj;
    let mut links: Vec<([u32; 2], f32, SpringMaterial)> = Vec::new();
    for i in 0..pl.plan.new_nodes.len() {
        let NewSource::Interp { corners, bary } = pl.plan.new_nodes[i].source else {
            continue;
        };
        let w = bary.to_array();
        // An edge point has exactly two corners with weight, a face point three.
        let on: Vec<usize> = (0..3).filter(|&k| w[k] != 0.0).collect();
        let found = match on[..] {
            [ka, kb] => partner_on_edge([corners[ka], corners[kb]], w[kb], obj),
            [_, _, _] => partner_in_triangle(corners, w, obj),
            _ => None,
        };
        let Some((s, across_nodes)) = found else {
            continue;
        };
        link_across(pl, pl.plan.base + i as u32, s, &across_nodes, splits, &mut links);
    }
    pl.plan.springs_add.extend(links);
}

/// Plans the springs joining new point `p` to the points `across_nodes` of the other
/// layer found for it, those within reach (see [`plan_layer_links`]; `s` is the spring
/// between the layers whose material the new springs take).
fn link_across(
    pl: &PlanWorkspace<'_>,
    p: u32,
    s: usize,
    across_nodes: &[u32],
    splits: &[Split],
    links: &mut Vec<([u32; 2], f32, SpringMaterial)>,
) {
    let obj = pl.obj;
    let mat = material_of(obj, s);
    // The point across: about the layers' distance away (a point an earlier cut made
    // elsewhere on that edge is not it; three times allows a blade slanted by 70°).
    let across = 3.0 * obj.springs().rest_lengths()[s];
    let r = obj.nodes().rest_positions();
    let split = splits.iter().find(|(n, _, _)| *n == p);
    for &q in across_nodes {
        let l = (pl.rest(p) - r[q as usize]).length();
        if l > across {
            continue;
        }
        match split {
            None => links.push(([p, q], l, mat)),
            Some((_, comps, copies)) => {
                let offsets = fan_offsets(pl, p, comps);
                match side_of_partner(pl, q, &offsets) {
                    Some(c) => links.push(([copies[c], q], l, mat)),
                    None => links.extend(copies.iter().map(|&c| ([c, q], l, mat))),
                }
            }
        }
    }
}

/// The mesh neighbours of `ends` (each once, `ends` themselves left out).
fn mesh_neighbours(obj: &DeformableObject, ends: &[u32]) -> Vec<u32> {
    let (topo, ep) = (obj.topology(), obj.springs().endpoints());
    let mut out: Vec<u32> = Vec::new();
    for &end in ends {
        for &s in topo.node_springs().row(end as usize) {
            let e = ep[s as usize];
            let x = if e[0] == end { e[1] } else { e[0] };
            if topo.edge_id(end, x).is_some() && !ends.contains(&x) && !out.contains(&x) {
                out.push(x);
            }
        }
    }
    out
}

/// For a new point at parameter `t` along `a–b` (`ends`): the spring between the layers
/// of `a` (its material and length set the new spring's), and the existing nodes on the
/// partner edge `a'–b'` at rest nearest the same parameter (a point and its copies: one
/// rest position). Mesh neighbours of either end are searched (where that layer has
/// opened, each copy of a point keeps the piece of the edge on its own side, so it
/// neighbours one end only).
fn partner_on_edge(ends: [u32; 2], t: f32, obj: &DeformableObject) -> Option<(usize, Vec<u32>)> {
    let [pa2, pb2] = ends.map(|n| layer_partner(obj, n));
    let ((a2, s), (b2, _)) = (pa2?, pb2?);
    let r = obj.nodes().rest_positions();
    let (pa, pb) = (r[a2 as usize], r[b2 as usize]);
    let d = pb - pa;
    let len2 = d.length_squared();
    if len2 <= 0.0 {
        return None;
    }
    let on_edge: Vec<(f32, u32)> = mesh_neighbours(obj, &[a2, b2])
        .into_iter()
        .filter_map(|x| {
            let q = r[x as usize] - pa;
            let u = q.dot(d) / len2;
            let off = (q - d * u).length_squared();
            (u > 0.0 && u < 1.0 && off <= 1e-8 * len2).then_some((u, x))
        })
        .collect();
    let best = on_edge
        .iter()
        .map(|e| e.0)
        .min_by(|x, y| (x - t).abs().total_cmp(&(y - t).abs()))?;
    Some((s, on_edge.iter().filter(|e| e.0 == best).map(|e| e.1).collect()))
}

/// [`partner_on_edge`] for a new point inside triangle `corners` at barycentrics `w`: the
/// existing nodes strictly inside the partner triangle `a' b' c'` at rest nearest the
/// point with the same barycentrics there (mesh neighbours of its corners: a point the cut
/// made inside it is joined to some of them by the re-mesh around it). A node on the
/// partner's sides is an earlier cut's edge point, not the point across.
fn partner_in_triangle(corners: [u32; 3], w: [f32; 3], obj: &DeformableObject) -> Option<(usize, Vec<u32>)> {
    let [pa2, pb2, pc2] = corners.map(|n| layer_partner(obj, n));
    let ((a2, s), (b2, _), (c2, _)) = (pa2?, pb2?, pc2?);
    let tri = [a2, b2, c2];
    let r = obj.nodes().rest_positions();
    let [pa, pb, pc] = tri.map(|n| r[n as usize]);
    let target = pa * w[0] + pb * w[1] + pc * w[2];
    let inside: Vec<(f32, u32)> = mesh_neighbours(obj, &tri)
        .into_iter()
        .filter(|&x| in_triangle(r[x as usize], [pa, pb, pc]))
        .map(|x| ((r[x as usize] - target).length_squared(), x))
        .collect();
    let best = inside.iter().map(|e| e.0).min_by(f32::total_cmp)?;
    Some((s, inside.iter().filter(|e| e.0 == best).map(|e| e.1).collect()))
}

/// Whether `x` lies strictly inside triangle `t`: in it (its closest point there, from
/// the collision module's [`closest_point_on_triangle`], within a millionth of the longest
/// edge) at barycentrics of at least a ten-thousandth each.
fn in_triangle(x: Vec3, t: [Vec3; 3]) -> bool {
    let scale = (t[1] - t[0])
        .length_squared()
        .max((t[2] - t[0]).length_squared())
        .max((t[2] - t[1]).length_squared());
    let (q, w) = closest_point_on_triangle(x, &t);
    (q - x).length_squared() <= 1e-12 * scale && w.iter().all(|&k| k >= 1e-4)
}

/// The side (component index) a non-edge spring partner `x` belongs to, or `None` when
/// `x`'s own fan is closed or ambiguous, or `x` is a crack tip (then the spring is
/// duplicated to every side).
///
/// A crack tip is one node where the cut in its own layer stopped: its fan holds both
/// sides of that cut, so every copy of the node being split keeps a spring to it, and
/// when the tip is split in turn each of those springs goes to the copy on its side.
/// (Deciding a side by the tip's open fan left the other copies with none.)
pub(crate) fn side_of_partner(pl: &PlanWorkspace<'_>, x: u32, offsets: &[Vec3]) -> Option<usize> {
    let obj = pl.obj;
    if obj
        .nodes()
        .flags()
        .get(x as usize)
        .is_some_and(|f| f.contains(NodeFlags::CRACK_TIP))
    {
        return None;
    }
    let fan = pl.current_fan(x);
    if fan.is_empty() {
        return None;
    }
    let c = open_fan_centroid_sum(pl, x, &fan)?;
    let dx = c / fan.len() as f32 - pl.rest(x);
    clearest_side(offsets, dx)
}

/// The sum of the rest centroids of node `x`'s fan `fan`; `None` for a closed fan (every
/// edge at `x` shared by two triangles), which is not split: duplicate.
fn open_fan_centroid_sum(pl: &PlanWorkspace<'_>, x: u32, fan: &[usize]) -> Option<Vec3> {
    let mut count: HashMap<u32, usize> = HashMap::new();
    let mut c = Vec3::ZERO;
    for &s in fan {
        let n = pl.obj.triangles().get(s);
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
    Some(c)
}

/// The side whose offset points most along `dx`, where it does so clearly (its cosine
/// over 0.3 above the next side's).
fn clearest_side(offsets: &[Vec3], dx: Vec3) -> Option<usize> {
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
