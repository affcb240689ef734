//! `incise convert IN OUT`: convert a mesh between formats, chosen by extension.

use std::path::PathBuf;

use incise_core::io::{MeshData, MshEncoding, read_mesh, write_mesh};

use crate::Failure;

/// Arguments of `incise convert`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input mesh (obj, stl, ply, msh, node/ele or their stem, vtk, vtu).
    pub input: PathBuf,
    /// Output mesh (obj, stl, ply, msh, node/ele, vtk, vtu); a volume written to a
    /// surface format gets its boundary surface.
    pub output: PathBuf,
    /// Write `.msh` as binary MSH 4.1 instead of ASCII.
    #[arg(long)]
    pub binary: bool,
}

/// Runs `incise convert`.
pub fn run(args: Args) -> Result<(), Failure> {
    let mesh = read_mesh(&args.input).map_err(Failure::input)?;
    let is_msh = args
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("msh"));
    let written = if args.binary && is_msh {
        match &mesh {
            MeshData::Surface(s) => incise_core::io::msh::write_msh_surface(&args.output, s, MshEncoding::Binary),
            MeshData::Volume(v) => incise_core::io::msh::write_msh_volume(&args.output, v, MshEncoding::Binary),
        }
    } else {
        write_mesh(&args.output, &mesh)
    };
    written.map_err(Failure::input)?;
    let (kind, n, m) = match &mesh {
        MeshData::Surface(s) => ("surface", s.positions.len(), s.triangles.len()),
        MeshData::Volume(v) => ("volume", v.positions.len(), v.tets.len()),
    };
    println!(
        "{} -> {}: {kind}, {n} nodes, {m} {}",
        args.input.display(),
        args.output.display(),
        if kind == "surface" { "triangles" } else { "tets" }
    );
    Ok(())
}
