//! Mesh checks behind `incise check`: counts, bounding box, connected components,
//! surface topology (closed, manifold, consistently wound), volume conformity, measures,
//! element quality, inverted and degenerate elements, gathered in a [`CheckReport`].
//!
//! Which findings make a mesh ill-formed (`well_formed == false`, exit status 1):
//! surfaces: a non-manifold edge (three or more triangles), inconsistent winding across
//! an edge, a degenerate triangle or one that repeats a node; volumes: a face shared by
//! three or more tets, a boundary that is not closed (a hanging node), an inverted or
//! degenerate tet or one that repeats a node, a boundary edge with more than two boundary
//! faces (a hanging node, or pieces touching only along an edge). An open surface with a clean boundary
//! (like a sheet) is reported as open but is well formed.
//!
//! # Examples
//! ```
//! use incise_core::io::{MeshData, check::check_mesh};
//! use incise_core::scene::procedural::tet_block;
//! let r = check_mesh(&MeshData::Volume(tet_block(2, 1.0)));
//! assert!(r.well_formed && r.volume_topology.unwrap().conforming);
//! assert!((r.volume - 1.0).abs() < 1e-6);
//! ```

use glam::Vec3;
use serde::Serialize;

use super::MeshData;
use crate::mesh::object::DeformableObject;
use crate::mesh::quality::{QualityStats, face_incidence, tet_mesh_quality, triangle_mesh_quality};
use crate::mesh::union_find::UnionFind;

/// Axis-aligned bounding box.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Bounds {
    /// Smallest corner.
    pub min: [f32; 3],
    /// Largest corner.
    pub max: [f32; 3],
}

/// Edge topology of a triangle surface (a volume's boundary surface for volumes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SurfaceTopology {
    /// Unique edges.
    pub edges: usize,
    /// Edges of exactly one triangle.
    pub boundary_edges: usize,
    /// Edges of three or more triangles.
    pub non_manifold_edges: usize,
    /// Two-triangle edges traversed in the same direction by both (winding flips).
    pub inconsistent_edges: usize,
    /// No boundary edges and no non-manifold edges.
    pub closed: bool,
    /// No non-manifold edges.
    pub manifold: bool,
    /// No inconsistent edges.
    pub consistently_wound: bool,
    /// V − E + F over the nodes the triangles use.
    pub euler_characteristic: i64,
    /// Connected components of the triangles (sharing nodes).
    pub components: usize,
}

/// Face conformity of a tetrahedral mesh.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct VolumeTopology {
    /// Unique faces.
    pub faces: usize,
    /// Faces of exactly two tets.
    pub interior_faces: usize,
    /// Faces of exactly one tet.
    pub boundary_faces: usize,
    /// Faces of three or more tets.
    pub overshared_faces: usize,
    /// Edges of the boundary surface not balanced (an odd count, or unequal numbers of
    /// faces traversing them each way): a hanging node or a crack that does not close.
    pub unbalanced_boundary_edges: usize,
    /// Every edge of the boundary surface has exactly two boundary faces.
    pub boundary_manifold: bool,
    /// Every face has one or two tets and the boundary is a closed 2-manifold (a
    /// hanging node shows up as boundary edges of one or of four faces).
    pub conforming: bool,
}

/// Everything `incise check` reports (the keys of its `--json` object).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CheckReport {
    /// The file checked, when there is one.
    pub file: Option<String>,
    /// Its format (`obj`, `msh`, …), when read from a file.
    pub format: Option<String>,
    /// `surface` or `volume`.
    pub kind: &'static str,
    /// Nodes.
    pub nodes: usize,
    /// Triangles (a surface's; for a volume, its boundary faces).
    pub triangles: usize,
    /// Tetrahedra (0 for a surface).
    pub tets: usize,
    /// Nodes no element uses.
    pub unreferenced_nodes: usize,
    /// Bounding box of all nodes.
    pub bounds: Bounds,
    /// Connected components of the elements (sharing nodes).
    pub components: usize,
    /// Topology of the surface, or of a volume's boundary surface.
    pub surface_topology: SurfaceTopology,
    /// Face conformity (volumes only).
    pub volume_topology: Option<VolumeTopology>,
    /// Total area of the triangles (a volume's boundary area).
    pub area: f64,
    /// Total signed volume of the tets; for a closed surface, the volume it encloses
    /// (positive when its triangles face outward); 0 for an open surface.
    pub volume: f64,
    /// Element quality (tets for volumes, triangles for surfaces).
    pub quality: QualityStats,
    /// Inverted tets (negative volume).
    pub inverted: usize,
    /// Degenerate elements (see [`super::DEGENERATE_REL`]).
    pub degenerate: usize,
    /// Elements that use a node twice.
    pub repeated_node_elements: usize,
    /// Whether every invariant holds (exit status 0).
    pub well_formed: bool,
    /// Violated invariants, in words (empty when well formed).
    pub problems: Vec<String>,
    /// Findings that do not violate an invariant (e.g. an open surface).
    pub notes: Vec<String>,
}

fn components(n: usize, elements: impl Iterator<Item = Vec<u32>>) -> usize {
    let mut uf = UnionFind::new(n);
    let mut used = vec![false; n];
    for e in elements {
        for &v in &e {
            used[v as usize] = true;
            uf.union(e[0], v);
        }
    }
    uf.count_roots(|i| used[i as usize])
}

/// Edge topology of `triangles` over `node_count` nodes.
pub fn surface_topology(node_count: usize, triangles: &[[u32; 3]]) -> SurfaceTopology {
    // (sorted edge, +1 if traversed low→high, -1 otherwise)
    let mut e: Vec<([u32; 2], i32)> = Vec::with_capacity(3 * triangles.len());
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            e.push(if a < b { ([a, b], 1) } else { ([b, a], -1) });
        }
    }
    e.sort_unstable();
    let mut top = SurfaceTopology::default();
    let mut i = 0;
    while i < e.len() {
        let mut j = i;
        let mut dir = 0;
        while j < e.len() && e[j].0 == e[i].0 {
            dir += e[j].1;
            j += 1;
        }
        top.edges += 1;
        match j - i {
            1 => top.boundary_edges += 1,
            2 if dir != 0 => top.inconsistent_edges += 1,
            2 => {}
            _ => top.non_manifold_edges += 1,
        }
        i = j;
    }
    let mut used = vec![false; node_count];
    for t in triangles {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let v = used.iter().filter(|u| **u).count() as i64;
    top.euler_characteristic = v - top.edges as i64 + triangles.len() as i64;
    top.manifold = top.non_manifold_edges == 0;
    top.closed = top.manifold && top.boundary_edges == 0;
    top.consistently_wound = top.inconsistent_edges == 0;
    top.components = components(node_count, triangles.iter().map(|t| t.to_vec()));
    top
}

fn unbalanced_edges(triangles: &[[u32; 3]]) -> usize {
    let mut e: Vec<([u32; 2], i32)> = Vec::with_capacity(3 * triangles.len());
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            e.push(if a < b { ([a, b], 1) } else { ([b, a], -1) });
        }
    }
    e.sort_unstable();
    let mut n = 0;
    let mut i = 0;
    while i < e.len() {
        let mut j = i;
        let mut dir = 0;
        while j < e.len() && e[j].0 == e[i].0 {
            dir += e[j].1;
            j += 1;
        }
        if dir != 0 {
            n += 1;
        }
        i = j;
    }
    n
}

fn bounds(p: &[Vec3]) -> Bounds {
    if p.is_empty() {
        return Bounds::default();
    }
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for &v in p {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    Bounds {
        min: lo.to_array(),
        max: hi.to_array(),
    }
}

fn area_of(p: &[Vec3], tris: &[[u32; 3]]) -> f64 {
    tris.iter()
        .map(|t| {
            crate::mesh::geometry::triangle_area_f64(p[t[0] as usize], p[t[1] as usize], p[t[2] as usize])
        })
        .sum()
}

fn repeated<const N: usize>(els: &[[u32; N]]) -> usize {
    els.iter()
        .filter(|t| (0..N).any(|k| t[..k].contains(&t[k])))
        .count()
}

/// Checks a surface given as positions and triangles.
pub fn check_surface_parts(positions: &[Vec3], triangles: &[[u32; 3]]) -> CheckReport {
    let top = surface_topology(positions.len(), triangles);
    let quality = triangle_mesh_quality(positions, triangles);
    let mut r = CheckReport {
        kind: "surface",
        nodes: positions.len(),
        triangles: triangles.len(),
        bounds: bounds(positions),
        components: top.components,
        surface_topology: top,
        area: area_of(positions, triangles),
        degenerate: quality.degenerate,
        repeated_node_elements: repeated(triangles),
        quality,
        ..Default::default()
    };
    r.unreferenced_nodes = unreferenced(positions.len(), triangles.iter().flat_map(|t| t.iter().copied()));
    if top.closed {
        r.volume = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| positions[i as usize].as_dvec3());
                a.dot(b.cross(c)) / 6.0
            })
            .sum();
        if r.volume < 0.0 {
            r.notes
                .push("the closed surface's triangles face inward (enclosed volume < 0)".into());
        }
    } else {
        r.notes
            .push(format!("open surface: {} boundary edges", top.boundary_edges));
    }
    if top.non_manifold_edges > 0 {
        r.problems.push(format!(
            "{} non-manifold edges (3 or more triangles)",
            top.non_manifold_edges
        ));
    }
    if top.inconsistent_edges > 0 {
        r.problems.push(format!(
            "{} edges with inconsistent winding",
            top.inconsistent_edges
        ));
    }
    finish(r)
}

fn unreferenced(n: usize, used: impl Iterator<Item = u32>) -> usize {
    let mut u = vec![false; n];
    for i in used {
        u[i as usize] = true;
    }
    u.iter().filter(|x| !**x).count()
}

fn finish(mut r: CheckReport) -> CheckReport {
    if r.degenerate > 0 {
        r.problems.push(format!("{} degenerate elements", r.degenerate));
    }
    if r.inverted > 0 {
        r.problems.push(format!("{} inverted tetrahedra", r.inverted));
    }
    if r.repeated_node_elements > 0 {
        r.problems
            .push(format!("{} elements repeat a node", r.repeated_node_elements));
    }
    if r.unreferenced_nodes > 0 {
        r.notes
            .push(format!("{} nodes are used by no element", r.unreferenced_nodes));
    }
    r.well_formed = r.problems.is_empty();
    r
}

/// The face conformity of `tets`, their boundary faces, and the topology of those.
fn volume_topology(node_count: usize, tets: &[[u32; 4]]) -> (VolumeTopology, Vec<[u32; 3]>, SurfaceTopology) {
    let inc = face_incidence(tets);
    let boundary: Vec<[u32; 3]> = inc.iter().filter(|f| f.2 == 1).map(|f| f.1).collect();
    let vt = VolumeTopology {
        faces: inc.len(),
        interior_faces: inc.iter().filter(|f| f.2 == 2).count(),
        boundary_faces: boundary.len(),
        overshared_faces: inc.iter().filter(|f| f.2 > 2).count(),
        unbalanced_boundary_edges: unbalanced_edges(&boundary),
        boundary_manifold: false,
        conforming: false,
    };
    let top = surface_topology(node_count, &boundary);
    let vt = VolumeTopology {
        boundary_manifold: top.manifold,
        conforming: vt.overshared_faces == 0 && vt.unbalanced_boundary_edges == 0 && top.manifold,
        ..vt
    };
    (vt, boundary, top)
}

/// The total signed volume of `tets`.
fn signed_volume(positions: &[Vec3], tets: &[[u32; 4]]) -> f64 {
    tets.iter()
        .map(|t| {
            let q = t.map(|i| positions[i as usize]);
            crate::mesh::geometry::tet_volume_f64(q[0], q[1], q[2], q[3])
        })
        .sum()
}

/// The conformity problems of a volume.
fn volume_problems(r: &mut CheckReport, vt: &VolumeTopology, top: &SurfaceTopology) {
    if vt.overshared_faces > 0 {
        r.problems.push(format!(
            "not conforming: {} faces shared by 3 or more tets",
            vt.overshared_faces
        ));
    }
    if vt.unbalanced_boundary_edges > 0 {
        r.problems.push(format!(
            "not conforming: the boundary does not close at {} edges (hanging nodes?)",
            vt.unbalanced_boundary_edges
        ));
    }
    if !top.manifold {
        r.problems.push(format!(
            "not conforming: {} boundary edges have more than two boundary faces (a hanging node, or tets touching only along an edge)",
            top.non_manifold_edges
        ));
    }
}

/// Checks a tetrahedral mesh given as positions and tets.
pub fn check_volume_parts(positions: &[Vec3], tets: &[[u32; 4]]) -> CheckReport {
    let (vt, boundary, top) = volume_topology(positions.len(), tets);
    let quality = tet_mesh_quality(positions, tets);
    let mut r = CheckReport {
        kind: "volume",
        nodes: positions.len(),
        triangles: boundary.len(),
        tets: tets.len(),
        bounds: bounds(positions),
        components: components(positions.len(), tets.iter().map(|t| t.to_vec())),
        surface_topology: top,
        volume_topology: Some(vt),
        area: area_of(positions, &boundary),
        volume: signed_volume(positions, tets),
        inverted: quality.inverted,
        degenerate: quality.degenerate,
        repeated_node_elements: repeated(tets),
        quality,
        ..Default::default()
    };
    r.unreferenced_nodes = unreferenced(positions.len(), tets.iter().flat_map(|t| t.iter().copied()));
    volume_problems(&mut r, &vt, &top);
    finish(r)
}

/// Checks a mesh as read by [`super::read_mesh`].
pub fn check_mesh(mesh: &MeshData) -> CheckReport {
    match mesh {
        MeshData::Surface(s) => check_surface_parts(&s.positions, &s.triangles),
        MeshData::Volume(v) => check_volume_parts(&v.positions, &v.tets),
    }
}

/// Checks an object in its current configuration (its live elements; a volume by its
/// tets), and adds the object's own invariants ([`DeformableObject::check_well_formed`]).
pub fn check_object(obj: &DeformableObject) -> CheckReport {
    let p = obj.nodes().positions();
    let mut r = match obj.tets() {
        Some(t) => check_volume_parts(p, &t.to_vec()),
        None => check_surface_parts(p, &obj.triangles().to_vec()),
    };
    if let Err(e) = obj.check_well_formed() {
        r.problems.push(format!("object invariant: {e}"));
        r.well_formed = false;
    }
    r
}
