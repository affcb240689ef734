//! `incise render FILE --out FILE.png [--view iso|top|front|side] [--size WxH]
//! [--highlight-cut]`: a shaded, depth-correct picture of a surface or of a volume's
//! boundary, rendered headless on the CPU (deterministic).

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use incise_core::io::{MeshData, MeshFormat, read_mesh, vtk::read_vtk_with_extras};
use incise_core::mesh::ElementFlags;

use crate::Failure;
use incise_tools::render::{RenderOptions, View, render_mesh, write_png};

/// Arguments of `incise render`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Mesh file.
    pub file: PathBuf,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    /// Camera direction.
    #[arg(long, value_enum, default_value = "iso")]
    pub view: View,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "800x600", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Paint faces flagged as cut (cell data `cut_surface` / `created_by_cut` of a VTU
    /// or VTK file) in a second colour.
    #[arg(long)]
    pub highlight_cut: bool,
}

/// Parses `WxH` (each 1..=8192).
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WIDTHxHEIGHT, found {s:?}"))?;
    let p = |v: &str| v.trim().parse::<u32>().ok().filter(|&n| (1..=8192).contains(&n));
    match (p(w), p(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(format!(
            "width and height must be integers in 1..=8192, found {s:?}"
        )),
    }
}

/// Runs `incise render`.
pub fn run(args: Args) -> Result<(), Failure> {
    let (mesh, flags, faces) = read(&args.file)?;
    let opts = RenderOptions {
        view: args.view,
        width: args.size.0,
        height: args.size.1,
        highlight_cut: args.highlight_cut,
        ..RenderOptions::default()
    };
    let img = render_mesh(&mesh, &flags, &faces, &opts);
    write_png(&args.out, &img).map_err(|e| Failure::input(anyhow!("{e:#}")))?;
    println!(
        "{} -> {} ({}x{}, {:?} view)",
        args.file.display(),
        args.out.display(),
        img.width,
        img.height,
        args.view
    );
    Ok(())
}

/// A mesh as read, its element flags and its sorted cut-side triangles.
type ReadMesh = (MeshData, Vec<ElementFlags>, Vec<[u32; 3]>);

/// Reads the mesh; from VTK/VTU also its element flags and the (sorted) triangles
/// flagged as sides of the cut (both empty for other formats).
fn read(file: &Path) -> Result<ReadMesh, Failure> {
    let is_vtk = matches!(
        MeshFormat::from_path(file),
        Some(MeshFormat::Vtk | MeshFormat::Vtu)
    );
    if !is_vtk {
        return Ok((read_mesh(file).map_err(Failure::input)?, Vec::new(), Vec::new()));
    }
    let (m, x) = read_vtk_with_extras(file).map_err(Failure::input)?;
    let faces = x
        .side_triangles
        .iter()
        .filter(|(_, f)| !f.is_empty())
        .map(|(t, _)| {
            let mut s = *t;
            s.sort_unstable();
            s
        })
        .collect();
    Ok((m, x.element_flags, faces))
}
