//! `incise check FILE [--json FILE]`: load a mesh and report counts, bounding box,
//! components, topology (closed/manifold or conforming), measures, element quality
//! and inverted elements. Exit 0 well formed, 1 an invariant is violated, 2 unreadable.

use std::path::PathBuf;

use anyhow::Context;
use incise_core::io::check::{CheckReport, check_mesh};
use incise_core::io::{MeshFormat, read_mesh};

use crate::Failure;

/// Arguments of `incise check`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Mesh file (obj, stl, ply, msh, node/ele or their stem, vtk, vtu).
    pub file: PathBuf,
    /// Also write the report as one JSON object to this file (`-` for stdout).
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// Loads and checks `file`, filling in its name and format.
pub fn check_file(file: &std::path::Path) -> Result<CheckReport, Failure> {
    let mesh = read_mesh(file).map_err(Failure::input)?;
    let mut r = check_mesh(&mesh);
    r.file = Some(file.display().to_string());
    r.format = Some(
        MeshFormat::from_path(file)
            .map_or("tetgen", |f| f.name())
            .to_string(),
    );
    Ok(r)
}

/// Prints the report as text, one aspect per section.
fn print_report(r: &CheckReport) {
    print_counts(r);
    print_topology(r);
    println!("area        {:.6}", r.area);
    println!("volume      {:.6}", r.volume);
    print_quality(r);
    for n in &r.notes {
        println!("note        {n}");
    }
    for p in &r.problems {
        println!("PROBLEM     {p}");
    }
    println!("well formed {}", r.well_formed);
}

/// The file, its kind and counts, its bounds and components.
fn print_counts(r: &CheckReport) {
    println!(
        "file        {} ({})",
        r.file.as_deref().unwrap_or("-"),
        r.format.as_deref().unwrap_or("-")
    );
    println!(
        "kind        {}: {} nodes, {} triangles{}, {} tets",
        r.kind,
        r.nodes,
        r.triangles,
        if r.kind == "volume" { " (boundary)" } else { "" },
        r.tets
    );
    println!(
        "bounds      min [{:.4}, {:.4}, {:.4}]  max [{:.4}, {:.4}, {:.4}]",
        r.bounds.min[0], r.bounds.min[1], r.bounds.min[2], r.bounds.max[0], r.bounds.max[1], r.bounds.max[2]
    );
    println!("components  {}", r.components);
}

/// The surface's topology and, for a volume, its conformity.
fn print_topology(r: &CheckReport) {
    let s = &r.surface_topology;
    println!(
        "surface     closed {}, manifold {}, consistently wound {}, boundary edges {}, non-manifold edges {}, Euler {}",
        s.closed,
        s.manifold,
        s.consistently_wound,
        s.boundary_edges,
        s.non_manifold_edges,
        s.euler_characteristic
    );
    if let Some(v) = &r.volume_topology {
        println!(
            "volume      conforming {}: {} faces ({} interior, {} boundary, {} shared by 3+), {} unbalanced boundary edges",
            v.conforming,
            v.faces,
            v.interior_faces,
            v.boundary_faces,
            v.overshared_faces,
            v.unbalanced_boundary_edges
        );
    }
}

/// Element quality and the inverted, degenerate and repeated-node counts.
fn print_quality(r: &CheckReport) {
    let q = &r.quality;
    if let (Some(d), Some(rr)) = (&q.dihedral_deg, &q.radius_ratio) {
        println!(
            "dihedral    min {:.3}  median {:.3}  max {:.3} deg",
            d.min, d.median, d.max
        );
        println!(
            "radius rat. min {:.4}  median {:.4}  max {:.4}",
            rr.min, rr.median, rr.max
        );
    }
    if let Some(a) = &q.min_angle_deg {
        println!(
            "min angle   min {:.3}  median {:.3}  max {:.3} deg",
            a.min, a.median, a.max
        );
    }
    println!(
        "aspect      min {:.4}  median {:.4}  max {:.4}",
        q.aspect.min, q.aspect.median, q.aspect.max
    );
    println!(
        "inverted    {}   degenerate {}   repeated-node elements {}",
        r.inverted, r.degenerate, r.repeated_node_elements
    );
}

/// Writes `value` as pretty JSON to `path` (`-` for stdout).
pub fn write_json(path: &std::path::Path, value: &impl serde::Serialize) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value).context("serialising the report")?;
    if path.as_os_str() == "-" {
        println!("{text}");
    } else {
        std::fs::write(path, text + "\n")
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::input)?;
    }
    Ok(())
}

/// Runs `incise check`.
pub fn run(args: Args) -> Result<(), Failure> {
    let r = check_file(&args.file)?;
    let to_stdout = args.json.as_ref().is_some_and(|p| p.as_os_str() == "-");
    if !to_stdout {
        print_report(&r);
    }
    if let Some(p) = &args.json {
        write_json(p, &r)?;
    }
    if r.well_formed {
        Ok(())
    } else {
        Err(Failure::property(anyhow::anyhow!(
            "{}: {}",
            args.file.display(),
            r.problems.join("; ")
        )))
    }
}
