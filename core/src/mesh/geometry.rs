//! Elementary measures of triangles and tetrahedra, in f64 where they are summed.

use glam::{DVec3, Vec3};

/// Local numbering of a tetrahedron's edges: edge `k` joins `TET_EDGES[k][0]` and
/// `TET_EDGES[k][1]` (0: ab, 1: ac, 2: ad, 3: bc, 4: bd, 5: cd).
pub const TET_EDGES: [[usize; 2]; 6] = [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]];

/// Local numbering of a tetrahedron's faces: face `k` is opposite vertex `k`, its nodes
/// ordered counter-clockwise seen from outside a positively oriented tet.
pub const TET_FACES: [[usize; 3]; 4] = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];

/// Local numbering of a triangle's edges: edge `k` joins vertex `k` and `(k + 1) % 3`.
pub const TRI_EDGES: [[usize; 2]; 3] = [[0, 1], [1, 2], [2, 0]];

/// Area of triangle `abc`.
#[inline]
pub fn triangle_area(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    0.5 * (b - a).cross(c - a).length()
}

/// Area of triangle `abc`, in f64.
#[inline]
pub fn triangle_area_f64(a: Vec3, b: Vec3, c: Vec3) -> f64 {
    let (a, b, c) = (a.as_dvec3(), b.as_dvec3(), c.as_dvec3());
    0.5 * (b - a).cross(c - a).length()
}

/// Unnormalised normal `(b - a) × (c - a)` (twice the area, outward for CCW).
#[inline]
pub fn triangle_normal(a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    (b - a).cross(c - a)
}

/// Signed volume of tetrahedron `abcd`: positive when positively oriented.
#[inline]
pub fn tet_volume(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> f32 {
    (b - a).cross(c - a).dot(d - a) / 6.0
}

/// Signed volume of tetrahedron `abcd`, in f64.
#[inline]
pub fn tet_volume_f64(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> f64 {
    let (a, b, c, d) = (a.as_dvec3(), b.as_dvec3(), c.as_dvec3(), d.as_dvec3());
    (b - a).cross(c - a).dot(d - a) / 6.0
}

/// Mixed Voronoi areas (Meyer et al. 2003) of the three corners of triangle `abc`.
///
/// They sum to the triangle's area exactly (up to rounding): the circumcentric Voronoi
/// cell for non-obtuse triangles, and half / quarter splits for obtuse ones.
pub fn mixed_voronoi_areas(a: Vec3, b: Vec3, c: Vec3) -> [f64; 3] {
    let p = [a.as_dvec3(), b.as_dvec3(), c.as_dvec3()];
    let area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
    if area <= 0.0 {
        return [0.0; 3];
    }
    let corner = |i: usize| -> (DVec3, DVec3) { (p[(i + 1) % 3] - p[i], p[(i + 2) % 3] - p[i]) };
    // Obtuse triangle: the obtuse corner gets half the area, the others a quarter.
    for i in 0..3 {
        let (u, v) = corner(i);
        if u.dot(v) < 0.0 {
            let mut out = [0.25 * area; 3];
            out[i] = 0.5 * area;
            return out;
        }
    }
    // Non-obtuse: A_i = 1/8 (|e_ij|^2 cot(k) + |e_ik|^2 cot(j)).
    let cot = |i: usize| -> f64 {
        let (u, v) = corner(i);
        u.dot(v) / u.cross(v).length()
    };
    let cots = [cot(0), cot(1), cot(2)];
    let mut out = [0.0; 3];
    for i in 0..3 {
        let j = (i + 1) % 3;
        let k = (i + 2) % 3;
        let eij = (p[j] - p[i]).length_squared();
        let eik = (p[k] - p[i]).length_squared();
        out[i] = 0.125 * (eij * cots[k] + eik * cots[j]);
    }
    // Remove the rounding residue so the three parts sum to the area.
    let s: f64 = out.iter().sum();
    if s > 0.0 {
        for o in &mut out {
            *o *= area / s;
        }
    }
    out
}
