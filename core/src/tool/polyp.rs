//! The paper's loop-cautery test shape: a disc of tissue with a finger-like polyp.

use std::f32::consts::TAU;

use glam::Vec3;

use crate::mesh::SurfaceMesh;

/// A surface of revolution about +z: a flat disc of radius `outer` at z = 0 with a
/// cylindrical polyp of radius `radius` and height `height` capped by a hemisphere,
/// `segments` around and rings spaced about like the segments (normals up and out;
/// `polyp(1.0, 0.15, 0.5, 40)` has 4,600 triangles, like the paper's 5,000-triangle
/// polyp). Ring nodes come in profile order from the outer rim; the apex is last.
pub fn polyp(outer: f32, radius: f32, height: f32, segments: usize) -> SurfaceMesh {
    let m = segments.max(3);
    let profile = profile(outer, radius, height);
    let mut positions = Vec::with_capacity(profile.len() * m + 1);
    for &(r, z) in &profile {
        for j in 0..m {
            let a = TAU * j as f32 / m as f32;
            positions.push(Vec3::new(r * a.cos(), r * a.sin(), z));
        }
    }
    let apex = positions.len() as u32;
    positions.push(Vec3::new(0.0, 0.0, height + radius));
    SurfaceMesh {
        positions,
        triangles: triangles(profile.len(), m, apex),
        uv: None,
    }
}

/// The polyp's profile as (radius, z), from the outer rim in: the disc, the cylinder,
/// and the cap up to (not including) its apex.
fn profile(outer: f32, radius: f32, height: f32) -> Vec<(f32, f32)> {
    let (base, cyl, cap) = (24usize, 24usize, 12usize);
    let mut profile: Vec<(f32, f32)> = Vec::new();
    for i in 0..base {
        let s = i as f32 / (base - 1) as f32;
        profile.push((outer + (radius - outer) * s, 0.0));
    }
    for i in 1..cyl {
        profile.push((radius, height * i as f32 / (cyl - 1) as f32));
    }
    for i in 1..cap {
        let a = 0.5 * std::f32::consts::PI * i as f32 / cap as f32;
        profile.push((radius * a.cos(), height + radius * a.sin()));
    }
    profile
}

/// The triangles of `rings` rings of `m` nodes each (ring-major), two per quad between
/// consecutive rings, and a fan from the last ring to `apex`.
fn triangles(rings: usize, m: usize, apex: u32) -> Vec<[u32; 3]> {
    let id = |p: usize, j: usize| (p * m + j % m) as u32;
    let mut triangles = Vec::new();
    for p in 0..rings - 1 {
        for j in 0..m {
            let (a, b, c, d) = (id(p, j), id(p, j + 1), id(p + 1, j + 1), id(p + 1, j));
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    let last = rings - 1;
    for j in 0..m {
        triangles.push([id(last, j), id(last, j + 1), apex]);
    }
    triangles
}
