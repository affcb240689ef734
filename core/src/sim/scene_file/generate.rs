//! The procedural meshes a scene file's `generate` section names, within bounded sizes.

use super::*;

/// Largest generated meshes: 4 M sheet quads, 100 cubes per block side (6 M tets), 8
/// ellipsoid subdivisions (1.3 M triangles). Larger values would overflow or exhaust memory.
const MAX_SHEET_QUADS: usize = 4 << 20;
const MAX_BLOCK_N: usize = 100;
const MAX_ELLIPSOID_SUBDIVISIONS: usize = 8;

/// The mesh of a `generate` section, its parameters checked against the limits above.
pub(super) fn generate(g: &Generator) -> Result<MeshData, SceneBuildError> {
    Ok(match *g {
        Generator::Sheet {
            nx,
            ny,
            width,
            height,
        } => {
            if nx == 0 || ny == 0 || nx.saturating_mul(ny) > MAX_SHEET_QUADS {
                bail!("generator sheet nx = {nx}, ny = {ny}: need 1 ≤ nx·ny ≤ {MAX_SHEET_QUADS}");
            }
            generator_positive("width", width)?;
            generator_positive("height", height)?;
            MeshData::Surface(procedural::sheet(nx, ny, width, height))
        }
        Generator::Block { n, size } => {
            if !(1..=MAX_BLOCK_N).contains(&n) {
                bail!("generator block n = {n} must be in 1..={MAX_BLOCK_N}");
            }
            generator_positive("size", size)?;
            MeshData::Volume(procedural::tet_block(n, size))
        }
        Generator::Polyp {
            outer,
            radius,
            height,
            segments,
        } => generate_polyp(outer, radius, height, segments)?,
        Generator::Ellipsoid { radii, subdivisions } => generate_ellipsoid(radii, subdivisions)?,
    })
}

/// A generator's parameter `name` checked finite and positive.
fn generator_positive(name: &str, v: f32) -> Result<(), SceneBuildError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bail!("generator {name} = {v} must be finite and > 0")
    }
}

/// The polyp generator, checked (`radius < outer`, all positive).
fn generate_polyp(
    outer: f32,
    radius: f32,
    height: f32,
    segments: usize,
) -> Result<MeshData, SceneBuildError> {
    generator_positive("outer", outer)?;
    generator_positive("radius", radius)?;
    generator_positive("height", height)?;
    if radius >= outer {
        bail!("generator polyp radius = {radius} must be smaller than outer = {outer}");
    }
    Ok(MeshData::Surface(crate::tool::polyp(
        outer,
        radius,
        height,
        segments.clamp(3, 4096),
    )))
}

/// The ellipsoid generator, checked (positive radii, at most
/// [`MAX_ELLIPSOID_SUBDIVISIONS`]).
fn generate_ellipsoid(radii: [f32; 3], subdivisions: usize) -> Result<MeshData, SceneBuildError> {
    if subdivisions > MAX_ELLIPSOID_SUBDIVISIONS {
        bail!("generator ellipsoid subdivisions = {subdivisions} must be ≤ {MAX_ELLIPSOID_SUBDIVISIONS}");
    }
    for r in radii {
        generator_positive("radius", r)?;
    }
    Ok(MeshData::Surface(procedural::ellipsoid(
        Vec3::from_array(radii),
        subdivisions,
    )))
}
