//! Executable invariants of a cut surface: conformity (no T-junction, no hanging node,
//! manifold and consistently oriented edges) and connected components.

use std::collections::HashMap;

use glam::Vec3;
use thiserror::Error;

use super::node_grid::NodeGrid;
use crate::mesh::object::DeformableObject;
use crate::mesh::union_find::UnionFind;

/// Why a surface is not conforming.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum ConformityError {
    /// An edge is used by more than two triangles.
    #[error("edge {edge:?} is used by {count} triangles")]
    NonManifoldEdge {
        /// The edge (sorted nodes).
        edge: [u32; 2],
        /// How many triangles use it.
        count: usize,
    },
    /// Two triangles traverse a shared edge in the same direction.
    #[error("edge {edge:?} is traversed the same way by both its triangles")]
    InconsistentOrientation {
        /// The edge, as traversed.
        edge: [u32; 2],
    },
    /// A node lies inside a boundary edge of another triangle (a T-junction).
    #[error("node {node} lies inside boundary edge {edge:?} (T-junction)")]
    TJunction {
        /// The hanging node.
        node: u32,
        /// The edge.
        edge: [u32; 2],
    },
}

/// Checks that every edge has one or two triangles, consistently oriented, and that no
/// node lies strictly inside a boundary edge (in the rest configuration) unless it is
/// one of the edge's coincident duplicates.
pub fn check_conforming(obj: &DeformableObject) -> Result<(), ConformityError> {
    let uses = edge_uses(obj);
    let rest = obj.nodes().rest_positions();
    let used = obj.triangles().iter().flat_map(|(_, t)| t);
    let grid = NodeGrid::new(rest, used, uses.keys().copied());
    let mut keys: Vec<_> = uses.keys().copied().collect();
    keys.sort_unstable();
    for e in keys {
        let u = &uses[&e];
        if u.len() > 2 {
            return Err(ConformityError::NonManifoldEdge {
                edge: e,
                count: u.len(),
            });
        }
        if u.len() == 2 && u[0] == u[1] {
            return Err(ConformityError::InconsistentOrientation { edge: u[0] });
        }
        if u.len() == 1
            && let Some(n) = hanging_node(&grid, rest, e)
        {
            return Err(ConformityError::TJunction { node: n, edge: e });
        }
    }
    Ok(())
}

/// Each edge (sorted node pair) with its uses, as directed by the triangles using it.
fn edge_uses(obj: &DeformableObject) -> HashMap<[u32; 2], Vec<[u32; 2]>> {
    let mut uses: HashMap<[u32; 2], Vec<[u32; 2]>> = HashMap::new();
    for (_, t) in obj.triangles().iter() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let key = if a < b { [a, b] } else { [b, a] };
            uses.entry(key).or_default().push([a, b]);
        }
    }
    uses
}

/// A node strictly inside boundary edge `e` at rest (a T-junction), if any.
fn hanging_node(grid: &NodeGrid, rest: &[Vec3], e: [u32; 2]) -> Option<u32> {
    let (a, b) = (rest[e[0] as usize], rest[e[1] as usize]);
    let d = b - a;
    let l2 = d.length_squared();
    grid.near(grid.key(a.min(b)), grid.key(a.max(b))).find(|&n| {
        let p = rest[n as usize];
        let s = (p - a).dot(d) / l2;
        if s <= 1e-3 || s >= 1.0 - 1e-3 {
            return false;
        }
        let off = (p - (a + d * s)).length_squared();
        off < 1e-10 * l2
    })
}

/// Number of connected components of the nodes used by triangles, joined by triangle
/// edges and by springs (so a layered surface's layers count as one while joined).
pub fn components(obj: &DeformableObject) -> usize {
    let n = obj.nodes().len();
    let mut uf = UnionFind::new(n);
    let mut used = vec![false; n];
    for (_, t) in obj.triangles().iter() {
        for &k in &t {
            used[k as usize] = true;
        }
        uf.union(t[0], t[1]);
        uf.union(t[1], t[2]);
    }
    for e in obj.springs().endpoints() {
        if used[e[0] as usize] || used[e[1] as usize] {
            used[e[0] as usize] = true;
            used[e[1] as usize] = true;
            uf.union(e[0], e[1]);
        }
    }
    uf.count_roots(|i| used[i as usize])
}
