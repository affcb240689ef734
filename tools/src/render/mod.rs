//! A headless, deterministic software renderer: orthographic camera, z-buffer, flat
//! Lambert + ambient shading, optional supersampling; cut faces in a second colour.
//!
//! Start at [`render_object`] (a [`DeformableObject`]) or [`render_mesh`] (a mesh as
//! read from a file); write the picture with [`write_png`]. The same input and options
//! give the same bytes on every machine (no threads, no GPU, IEEE f32 arithmetic only).

mod image;
mod raster;

pub use image::{RgbImage, read_png, write_png, write_rgb_png};
pub use raster::{Scene, render_scene};

use incise_core::io::MeshData;
use incise_core::mesh::geometry::TET_FACES;
use incise_core::mesh::{DeformableObject, ElementFlags};

/// Where the camera looks from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum View {
    /// From (+1, −1, +1) towards the centre, z up.
    Iso,
    /// From +z looking down, y up.
    Top,
    /// From −y, z up.
    Front,
    /// From +x, z up.
    Side,
}

/// How to render.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Camera direction (default iso).
    pub view: View,
    /// Width in pixels (default 800).
    pub width: u32,
    /// Height in pixels (default 600).
    pub height: u32,
    /// Paint cut faces (CUT_SURFACE / CUT_CREATED) in `cut_color` (default false).
    pub highlight_cut: bool,
    /// Tissue colour (default a liver red).
    pub base_color: [u8; 3],
    /// Colour of cut faces (default yellow).
    pub cut_color: [u8; 3],
    /// Background (default near white).
    pub background: [u8; 3],
    /// Samples per pixel along each axis (default 2: 4 samples per pixel, box-filtered).
    pub supersample: u32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            view: View::Iso,
            width: 800,
            height: 600,
            highlight_cut: false,
            base_color: [196, 96, 84],
            cut_color: [245, 200, 40],
            background: [250, 250, 250],
            supersample: 2,
        }
    }
}

/// Boundary faces of `tets` with the tet each belongs to.
fn boundary_with_tets(tets: &[(usize, [u32; 4])]) -> Vec<([u32; 3], usize)> {
    let mut fl: Vec<([u32; 3], [u32; 3], usize)> = Vec::with_capacity(4 * tets.len());
    for &(slot, t) in tets {
        for f in TET_FACES {
            let tri = [t[f[0]], t[f[1]], t[f[2]]];
            let mut s = tri;
            s.sort_unstable();
            fl.push((s, tri, slot));
        }
    }
    fl.sort_unstable_by_key(|a| a.0);
    let mut out = Vec::new();
    let mut i = 0;
    while i < fl.len() {
        let mut j = i + 1;
        while j < fl.len() && fl[j].0 == fl[i].0 {
            j += 1;
        }
        if j - i == 1 {
            out.push((fl[i].1, fl[i].2));
        }
        i = j;
    }
    out
}

fn is_cut(f: ElementFlags) -> bool {
    f.contains(ElementFlags::CUT_SURFACE) || f.contains(ElementFlags::CUT_CREATED)
}

/// Renders an object in its current configuration: its triangles (a volume's
/// boundary), highlighted where the triangle or (for volumes) its tet is flagged cut.
pub fn render_object(obj: &DeformableObject, opts: &RenderOptions) -> RgbImage {
    let p = obj.nodes().positions();
    let tris = obj.triangles();
    let mut triangles = Vec::with_capacity(tris.len());
    let mut cut = Vec::with_capacity(tris.len());
    let tet_of_face = |t: [u32; 3]| -> bool {
        let (Some(tets), Some(ft)) = (obj.tets(), obj.topology().face_tets()) else {
            return false;
        };
        obj.topology().face_id(t).map(|f| ft[f][0]).is_some_and(|k| {
            tets.is_alive(k as usize) && tets.flags(k as usize).contains(ElementFlags::CUT_CREATED)
        })
    };
    for (slot, t) in tris.iter() {
        triangles.push(t);
        cut.push(opts.highlight_cut && (is_cut(tris.flags(slot)) || tet_of_face(t)));
    }
    render_scene(
        &Scene {
            positions: p,
            triangles: &triangles,
            highlighted: &cut,
        },
        opts,
    )
}

/// The faces of `mesh` to draw (a volume's boundary) over its positions, and which are
/// cut (by `element_flags` of their element, or listed in `flagged_faces`).
fn drawn_faces<'m>(
    mesh: &'m MeshData,
    element_flags: &[ElementFlags],
    flagged_faces: &[[u32; 3]],
) -> (&'m [glam::Vec3], Vec<[u32; 3]>, Vec<bool>) {
    let flagged: std::collections::HashSet<[u32; 3]> = flagged_faces.iter().copied().collect();
    let el = |i: usize| element_flags.get(i).copied().is_some_and(is_cut);
    match mesh {
        MeshData::Surface(s) => (
            &s.positions,
            s.triangles.clone(),
            (0..s.triangles.len()).map(el).collect(),
        ),
        MeshData::Volume(v) => {
            let tets: Vec<(usize, [u32; 4])> = v.tets.iter().copied().enumerate().collect();
            let b = boundary_with_tets(&tets);
            let cut = b
                .iter()
                .map(|(t, k)| {
                    let mut s = *t;
                    s.sort_unstable();
                    el(*k) || flagged.contains(&s)
                })
                .collect();
            (&v.positions, b.into_iter().map(|x| x.0).collect(), cut)
        }
    }
}

/// Renders a mesh as read from a file (a volume by its boundary). `element_flags` (one
/// per triangle or tet, e.g. from a VTU's `created_by_cut`) and `flagged_faces` (sorted
/// node triples flagged `cut_surface`) choose the highlighted faces.
pub fn render_mesh(
    mesh: &MeshData,
    element_flags: &[ElementFlags],
    flagged_faces: &[[u32; 3]],
    opts: &RenderOptions,
) -> RgbImage {
    let (positions, triangles, cut) = drawn_faces(mesh, element_flags, flagged_faces);
    let cut: Vec<bool> = cut.into_iter().map(|c| c && opts.highlight_cut).collect();
    render_scene(
        &Scene {
            positions,
            triangles: &triangles,
            highlighted: &cut,
        },
        opts,
    )
}
