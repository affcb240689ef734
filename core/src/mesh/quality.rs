//! Element quality: dihedral angles, radius ratio and aspect of tetrahedra; angles and
//! aspect of triangles; and their summaries over a mesh.
//!
//! Conventions (as `shared/data/PROVENANCE.md`): radius ratio `ρ = 3 r_in / R_circ`
//! (1 regular, 0 degenerate, negative for an inverted tet); tet aspect
//! `l_max / (2√6 r_in)` and triangle aspect `l_max / (2√3 r_in)` (1 regular, ∞
//! degenerate). Angles are in degrees.
//!
//! # Examples
//! ```
//! use incise_core::mesh::quality::tet_quality;
//! use glam::Vec3;
//! let s = 1.0 / 2f32.sqrt();
//! let q = tet_quality([Vec3::new(1., 0., -s), Vec3::new(-1., 0., -s), Vec3::new(0., 1., s), Vec3::new(0., -1., s)]);
//! assert!((q.radius_ratio - 1.0).abs() < 1e-5);
//! assert!((q.min_dihedral_deg - 70.528_78).abs() < 1e-3);
//! ```

use glam::{DVec3, Vec3};
use serde::Serialize;

use crate::mesh::geometry::{TET_EDGES, TET_FACES};

/// Quality of one tetrahedron.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TetQuality {
    /// Smallest of the six dihedral angles (degrees).
    pub min_dihedral_deg: f64,
    /// Largest of the six dihedral angles (degrees).
    pub max_dihedral_deg: f64,
    /// `3 r_in / R_circ`, signed by the orientation.
    pub radius_ratio: f64,
    /// `l_max / (2√6 r_in)`.
    pub aspect: f64,
    /// Signed volume.
    pub volume: f64,
}

/// Quality of one triangle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TriangleQuality {
    /// Smallest angle (degrees).
    pub min_angle_deg: f64,
    /// Largest angle (degrees).
    pub max_angle_deg: f64,
    /// `l_max / (2√3 r_in)`.
    pub aspect: f64,
    /// Area.
    pub area: f64,
}

/// The six dihedral angles of a tetrahedron (degrees), in [`TET_EDGES`] order.
pub fn tet_dihedral_angles(p: [Vec3; 4]) -> [f64; 6] {
    let q = p.map(|v| v.as_dvec3());
    let mut out = [0.0; 6];
    for (k, e) in TET_EDGES.iter().enumerate() {
        let (i, j) = (e[0], e[1]);
        let others: Vec<usize> = (0..4).filter(|&m| m != i && m != j).collect();
        let u = (q[j] - q[i]).normalize_or_zero();
        let proj = |v: DVec3| v - u * v.dot(u);
        let a = proj(q[others[0]] - q[i]);
        let b = proj(q[others[1]] - q[i]);
        let c = (a.dot(b) / (a.length() * b.length())).clamp(-1.0, 1.0);
        out[k] = if c.is_finite() { c.acos().to_degrees() } else { 0.0 };
    }
    out
}

/// Quality of tetrahedron `p`.
pub fn tet_quality(p: [Vec3; 4]) -> TetQuality {
    let q = p.map(|v| v.as_dvec3());
    let (a, b, c) = (q[1] - q[0], q[2] - q[0], q[3] - q[0]);
    let six_v = a.dot(b.cross(c));
    let volume = six_v / 6.0;
    let area_sum: f64 = TET_FACES
        .iter()
        .map(|f| 0.5 * (q[f[1]] - q[f[0]]).cross(q[f[2]] - q[f[0]]).length())
        .sum();
    let r_in = 3.0 * volume.abs() / area_sum;
    let num = a.length_squared() * b.cross(c) + b.length_squared() * c.cross(a) + c.length_squared() * a.cross(b);
    let r_circ = num.length() / (2.0 * six_v.abs());
    let l_max = TET_EDGES.iter().map(|e| (q[e[0]] - q[e[1]]).length()).fold(0.0, f64::max);
    let rho = if r_circ.is_finite() && r_circ > 0.0 && r_in.is_finite() {
        (3.0 * r_in / r_circ).copysign(volume)
    } else {
        0.0
    };
    let d = tet_dihedral_angles(p);
    TetQuality {
        min_dihedral_deg: d.iter().copied().fold(f64::INFINITY, f64::min),
        max_dihedral_deg: d.iter().copied().fold(0.0, f64::max),
        radius_ratio: rho,
        aspect: if r_in > 0.0 { l_max / (2.0 * 6f64.sqrt() * r_in) } else { f64::INFINITY },
        volume,
    }
}

/// Quality of triangle `p`.
pub fn triangle_quality(p: [Vec3; 3]) -> TriangleQuality {
    let q = p.map(|v| v.as_dvec3());
    let mut angles = [0.0f64; 3];
    for i in 0..3 {
        let u = q[(i + 1) % 3] - q[i];
        let v = q[(i + 2) % 3] - q[i];
        let c = (u.dot(v) / (u.length() * v.length())).clamp(-1.0, 1.0);
        angles[i] = if c.is_finite() { c.acos().to_degrees() } else { 0.0 };
    }
    let l = [(q[1] - q[0]).length(), (q[2] - q[1]).length(), (q[0] - q[2]).length()];
    let area = 0.5 * (q[1] - q[0]).cross(q[2] - q[0]).length();
    let r_in = 2.0 * area / (l[0] + l[1] + l[2]);
    let l_max = l[0].max(l[1]).max(l[2]);
    TriangleQuality {
        min_angle_deg: angles.iter().copied().fold(f64::INFINITY, f64::min),
        max_angle_deg: angles.iter().copied().fold(0.0, f64::max),
        aspect: if r_in > 0.0 { l_max / (2.0 * 3f64.sqrt() * r_in) } else { f64::INFINITY },
        area,
    }
}

/// Minimum, median, mean and maximum of a set of values (all 0 for an empty set).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Smallest value.
    pub min: f64,
    /// Median (the lower middle value for an even count).
    pub median: f64,
    /// Mean.
    pub mean: f64,
    /// Largest value.
    pub max: f64,
}

impl Summary {
    /// Summarises `values` (NaN values are ignored; sorts the slice in place).
    pub fn of(values: &mut Vec<f64>) -> Self {
        values.retain(|v| !v.is_nan());
        if values.is_empty() {
            return Self::default();
        }
        values.sort_unstable_by(f64::total_cmp);
        let n = values.len();
        Self {
            min: values[0],
            median: values[(n - 1) / 2],
            mean: values.iter().sum::<f64>() / n as f64,
            max: values[n - 1],
        }
    }
}

/// Quality of a mesh's elements: tets (dihedral angle, radius ratio, aspect) or
/// triangles (minimum angle per triangle, aspect).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct QualityStats {
    /// Number of elements summarised.
    pub elements: usize,
    /// Tets: over all six dihedral angles of every tet (degrees).
    pub dihedral_deg: Option<Summary>,
    /// Tets: radius ratio per tet.
    pub radius_ratio: Option<Summary>,
    /// Triangles: the smallest angle of each triangle (degrees).
    pub min_angle_deg: Option<Summary>,
    /// Aspect per element (tet or triangle definition).
    pub aspect: Summary,
    /// Tets with volume ≤ 0 (inverted or flat), counted by sign of the signed volume.
    pub inverted: usize,
    /// Elements whose measure is at most `1e-12` times the cube (square) of their longest edge.
    pub degenerate: usize,
}

/// Quality summary of tetrahedra `tets` over `positions`.
pub fn tet_mesh_quality(positions: &[Vec3], tets: &[[u32; 4]]) -> QualityStats {
    let mut dihedral = Vec::with_capacity(6 * tets.len());
    let mut rho = Vec::with_capacity(tets.len());
    let mut aspect = Vec::with_capacity(tets.len());
    let (mut inverted, mut degenerate) = (0, 0);
    for t in tets {
        let p = t.map(|i| positions[i as usize]);
        let q = tet_quality(p);
        dihedral.extend_from_slice(&tet_dihedral_angles(p));
        rho.push(q.radius_ratio);
        aspect.push(q.aspect);
        let l = TET_EDGES
            .iter()
            .map(|e| (p[e[0]] - p[e[1]]).length() as f64)
            .fold(0.0, f64::max);
        if !(q.volume.abs() > 1e-12 * l * l * l) {
            degenerate += 1;
        } else if q.volume < 0.0 {
            inverted += 1;
        }
    }
    QualityStats {
        elements: tets.len(),
        dihedral_deg: Some(Summary::of(&mut dihedral)),
        radius_ratio: Some(Summary::of(&mut rho)),
        min_angle_deg: None,
        aspect: Summary::of(&mut aspect),
        inverted,
        degenerate,
    }
}

/// Quality summary of triangles `triangles` over `positions`.
pub fn triangle_mesh_quality(positions: &[Vec3], triangles: &[[u32; 3]]) -> QualityStats {
    let mut angle = Vec::with_capacity(triangles.len());
    let mut aspect = Vec::with_capacity(triangles.len());
    let mut degenerate = 0;
    for t in triangles {
        let p = t.map(|i| positions[i as usize]);
        let q = triangle_quality(p);
        angle.push(q.min_angle_deg);
        aspect.push(q.aspect);
        let l2 = (p[1] - p[0])
            .length_squared()
            .max((p[2] - p[1]).length_squared())
            .max((p[0] - p[2]).length_squared()) as f64;
        if !(q.area > 1e-12 * l2) {
            degenerate += 1;
        }
    }
    QualityStats {
        elements: triangles.len(),
        dihedral_deg: None,
        radius_ratio: None,
        min_angle_deg: Some(Summary::of(&mut angle)),
        aspect: Summary::of(&mut aspect),
        inverted: 0,
        degenerate,
    }
}

/// Faces of `tets` with their number of tets, sorted by the sorted node triple; each
/// entry keeps one oriented copy (as it appears in the first tet holding it, outward
/// for a positively oriented tet).
pub fn face_incidence(tets: &[[u32; 4]]) -> Vec<([u32; 3], [u32; 3], u32)> {
    let mut fl: Vec<([u32; 3], [u32; 3])> = Vec::with_capacity(4 * tets.len());
    for t in tets {
        for f in TET_FACES {
            let tri = [t[f[0]], t[f[1]], t[f[2]]];
            let mut s = tri;
            s.sort_unstable();
            fl.push((s, tri));
        }
    }
    fl.sort_unstable_by_key(|a| a.0);
    let mut out: Vec<([u32; 3], [u32; 3], u32)> = Vec::new();
    for (s, tri) in fl {
        match out.last_mut() {
            Some(last) if last.0 == s => last.2 += 1,
            _ => out.push((s, tri, 1)),
        }
    }
    out
}

/// Boundary faces of `tets`: faces held by exactly one tet, oriented as in that tet.
pub fn boundary_faces(tets: &[[u32; 4]]) -> Vec<[u32; 3]> {
    face_incidence(tets)
        .into_iter()
        .filter(|f| f.2 == 1)
        .map(|f| f.1)
        .collect()
}
