//! Procedural meshes for tests and benches: a rectangular sheet, a tet block of n×n×n
//! cubes, and an ellipsoid surface.

use glam::{Vec2, Vec3};

pub use crate::mesh::plain::{SurfaceMesh, VolumeMesh};

/// A `width × height` sheet in the xy plane at z = 0, `nx × ny` quads each split into
/// two triangles (normals +z), with uv = (x / width, y / height). Node `(i, j)` is
/// `j * (nx + 1) + i`.
pub fn sheet(nx: usize, ny: usize, width: f32, height: f32) -> SurfaceMesh {
    let nx = nx.max(1);
    let ny = ny.max(1);
    let mut positions = Vec::with_capacity((nx + 1) * (ny + 1));
    let mut uv = Vec::with_capacity(positions.capacity());
    for j in 0..=ny {
        for i in 0..=nx {
            let (u, v) = (i as f32 / nx as f32, j as f32 / ny as f32);
            positions.push(Vec3::new(u * width, v * height, 0.0));
            uv.push(Vec2::new(u, v));
        }
    }
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut triangles = Vec::with_capacity(2 * nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            // Alternate the diagonal so the sheet has no preferred shear direction.
            if (i + j) % 2 == 0 {
                triangles.push([a, b, c]);
                triangles.push([a, c, d]);
            } else {
                triangles.push([a, b, d]);
                triangles.push([b, c, d]);
            }
        }
    }
    SurfaceMesh {
        positions,
        triangles,
        uv: Some(uv),
    }
}

/// A block of `n × n × n` cubes of edge `size / n` from the origin, each cube split
/// into 6 tetrahedra around its main diagonal (Kuhn subdivision: conforming, all
/// positively oriented). `n = 26` gives 105,456 tets on 19,683 nodes.
pub fn tet_block(n: usize, size: f32) -> VolumeMesh {
    tet_box(n, n, n, Vec3::splat(size))
}

/// A box of `nx × ny × nz` cubes spanning `[0, extent]`, split as [`tet_block`].
pub fn tet_box(nx: usize, ny: usize, nz: usize, extent: Vec3) -> VolumeMesh {
    let (nx, ny, nz) = (nx.max(1), ny.max(1), nz.max(1));
    let h = extent / Vec3::new(nx as f32, ny as f32, nz as f32);
    let mut positions = Vec::with_capacity((nx + 1) * (ny + 1) * (nz + 1));
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                positions.push(Vec3::new(i as f32, j as f32, k as f32) * h);
            }
        }
    }
    let id = |i: usize, j: usize, k: usize| ((k * (ny + 1) + j) * (nx + 1) + i) as u32;
    // The 6 paths from corner 000 to 111 along the axes; each gives one tet.
    const PATHS: [[usize; 3]; 6] = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
    let mut tets = Vec::with_capacity(6 * nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                for path in PATHS {
                    let mut c = [i, j, k];
                    let mut t = [id(c[0], c[1], c[2]); 4];
                    for (s, &axis) in path.iter().enumerate() {
                        c[axis] += 1;
                        t[s + 1] = id(c[0], c[1], c[2]);
                    }
                    // Orientation depends on the parity of the axis permutation.
                    let p = &positions;
                    let v = (p[t[1] as usize] - p[t[0] as usize])
                        .cross(p[t[2] as usize] - p[t[0] as usize])
                        .dot(p[t[3] as usize] - p[t[0] as usize]);
                    if v < 0.0 {
                        t.swap(2, 3);
                    }
                    tets.push(t);
                }
            }
        }
    }
    VolumeMesh { positions, tets }
}

/// The faces of the icosahedron of [`icosahedron_vertices`], outward.
const ICOSAHEDRON_FACES: [[u32; 3]; 20] = [
    [0, 11, 5],
    [0, 5, 1],
    [0, 1, 7],
    [0, 7, 10],
    [0, 10, 11],
    [1, 5, 9],
    [5, 11, 4],
    [11, 10, 2],
    [10, 7, 6],
    [7, 1, 8],
    [3, 9, 4],
    [3, 4, 2],
    [3, 2, 6],
    [3, 6, 8],
    [3, 8, 9],
    [4, 9, 5],
    [2, 4, 11],
    [6, 2, 10],
    [8, 6, 7],
    [9, 8, 1],
];

/// The 12 vertices of an icosahedron on the unit sphere.
fn icosahedron_vertices() -> Vec<Vec3> {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|a| Vec3::from_array(*a).normalize())
    .collect()
}

/// Splits each triangle into four at its edge midpoints (pushed onto `p`, projected to
/// the unit sphere, one per edge).
fn subdivide(p: &mut Vec<Vec3>, f: Vec<[u32; 3]>) -> Vec<[u32; 3]> {
    let mut mid = std::collections::HashMap::new();
    let mut midpoint = |a: u32, b: u32, p: &mut Vec<Vec3>| -> u32 {
        let key = if a < b { (a, b) } else { (b, a) };
        *mid.entry(key).or_insert_with(|| {
            p.push(((p[a as usize] + p[b as usize]) * 0.5).normalize());
            (p.len() - 1) as u32
        })
    };
    let mut nf = Vec::with_capacity(f.len() * 4);
    for [a, b, c] in f {
        let ab = midpoint(a, b, p);
        let bc = midpoint(b, c, p);
        let ca = midpoint(c, a, p);
        nf.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
    }
    nf
}

/// A closed ellipsoid surface with semi-axes `radii`, made by subdividing an
/// icosahedron `subdivisions` times (20 · 4^s triangles), outward-oriented.
pub fn ellipsoid(radii: Vec3, subdivisions: usize) -> SurfaceMesh {
    let mut p = icosahedron_vertices();
    let mut f: Vec<[u32; 3]> = ICOSAHEDRON_FACES.to_vec();
    for _ in 0..subdivisions {
        f = subdivide(&mut p, f);
    }
    for v in &mut p {
        *v *= radii;
    }
    SurfaceMesh {
        positions: p,
        triangles: f,
        uv: None,
    }
}
