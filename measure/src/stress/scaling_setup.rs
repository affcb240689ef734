//! What the scaling run measures on: the generated blocks and a mesh file set up as a
//! block is, the lower bound on the bytes a step moves, and the STREAM-style triad.

use std::path::Path;
use std::time::{Duration, Instant};

use incise_core::io::{MeshData, read_mesh};
use incise_core::mesh::{DeformableObject, SpringMaterial, VolumeBuilder};
use incise_core::scene::procedural;
use rayon::prelude::*;

use super::cut_scene::scale_masses;
use super::scaling_options::ScalingRunError;

/// Bytes a semi-implicit step must move at least (as `incise_benches`): 84 B per node,
/// 28 B per spring.
pub fn step_bytes(nodes: usize, springs: usize) -> usize {
    nodes * (72 + 12) + springs * 28
}

/// The median of `v` (ms; 0 when empty), sorting it.
pub(super) fn median(v: &mut [Duration]) -> f64 {
    v.sort_unstable();
    v.get(v.len() / 2).map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

/// `tet_block(n, 1.0)` with density 1000, masses scaled, bottom face fixed, stretched.
pub(super) fn block(n: usize, dt: f32) -> DeformableObject {
    let m = procedural::tet_block(n, 1.0);
    let material = SpringMaterial::default();
    let mut o = VolumeBuilder::new(m.positions, m.tets)
        .density(1000.0)
        .material(material)
        .build()
        .expect("a generated block is well formed");
    scale_masses(&mut o, material, dt);
    o.fix_nodes_where(|p| p.z < 1e-6);
    stretch(&mut o);
    o
}

/// A volume mesh from a file, set up as a block is (its bottom tenth by z fixed).
pub(super) fn file_object(path: &Path, dt: f32) -> Result<DeformableObject, ScalingRunError> {
    let data = read_mesh(path).map_err(ScalingRunError::MeshRead)?;
    let MeshData::Volume(m) = data else {
        return Err(ScalingRunError::NotAVolume(path.to_path_buf()));
    };
    let material = SpringMaterial::default();
    let mut o = VolumeBuilder::new(m.positions, m.tets)
        .density(1000.0)
        .material(material)
        .build()
        .map_err(|error| ScalingRunError::Build {
            path: path.to_path_buf(),
            error,
        })?;
    scale_masses(&mut o, material, dt);
    let r = o.nodes().rest_positions();
    let (lo, hi) = r
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p.z), b.max(p.z)));
    let floor = lo + 0.1 * (hi - lo);
    o.fix_nodes_where(|p| p.z <= floor);
    stretch(&mut o);
    Ok(o)
}

/// Stretches every node 1–1.5 % along z about the lowest rest z, so springs carry force.
fn stretch(o: &mut DeformableObject) {
    let z0 = o
        .nodes()
        .rest_positions()
        .iter()
        .fold(f32::MAX, |a, p| a.min(p.z));
    for (i, p) in o.nodes_mut().positions_mut().iter_mut().enumerate() {
        p.z = z0 + (p.z - z0) * (1.01 + 1e-3 * (i % 5) as f32);
    }
}

/// Best-of-5 bandwidth (GiB/s) of the STREAM-style triad `a = b + s·c` over three
/// `len`-entry f32 arrays on `pool` (after one warm-up pass).
pub fn triad(pool: &rayon::ThreadPool, len: usize) -> f64 {
    let mut a = vec![0.0f32; len];
    let b: Vec<f32> = (0..len).map(|i| i as f32).collect();
    let c: Vec<f32> = (0..len).map(|i| (i % 7) as f32).collect();
    let mut best = f64::MAX;
    for k in 0..6 {
        let s = 1.5 + k as f32;
        let t = Instant::now();
        pool.install(|| {
            a.par_chunks_mut(1 << 16).enumerate().for_each(|(j, chunk)| {
                let (o, l) = (j << 16, chunk.len());
                for ((x, &y), &z) in chunk.iter_mut().zip(&b[o..o + l]).zip(&c[o..o + l]) {
                    *x = y + s * z;
                }
            })
        });
        if k > 0 {
            best = best.min(t.elapsed().as_secs_f64());
        }
    }
    std::hint::black_box(a.get(len / 2).copied());
    (3 * 4 * len) as f64 / best / (1u64 << 30) as f64
}
