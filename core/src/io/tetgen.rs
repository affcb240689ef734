//! TetGen `.node` / `.ele`: 0- or 1-based (the first node's number decides), with or
//! without attributes and boundary markers (read and dropped); 10-node tets keep their
//! four corners.

use std::io::Write;
use std::path::{Path, PathBuf};

use glam::Vec3;

use super::error::{MeshReadError, MeshReadErrorKind as K, MeshWriteError};
use super::text::{Tokens, as_text, capped_count, check_finite, read_bytes};
use crate::mesh::plain::VolumeMesh;

/// The `.node` and `.ele` paths for a `.node` path, an `.ele` path or their stem.
pub fn tetgen_paths(path: &Path) -> (PathBuf, PathBuf) {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    if ext.eq_ignore_ascii_case("node") || ext.eq_ignore_ascii_case("ele") {
        (path.with_extension("node"), path.with_extension("ele"))
    } else {
        let s = path.as_os_str().to_owned();
        let mut n = s.clone();
        n.push(".node");
        let mut e = s;
        e.push(".ele");
        (PathBuf::from(n), PathBuf::from(e))
    }
}

/// Reads a TetGen mesh from its `.node` path, `.ele` path or stem.
pub fn read_tetgen(path: &Path) -> Result<VolumeMesh, MeshReadError> {
    let (node_path, ele_path) = tetgen_paths(path);
    let (positions, base) = read_node(&node_path)?;
    let tets = read_ele(&ele_path, positions.len(), base)?;
    Ok(VolumeMesh { positions, tets })
}

fn check_trailing(t: &mut Tokens<'_>, what: &'static str, declared: u64) -> Result<(), MeshReadError> {
    if t.next_token().is_some() {
        return Err(t.err(K::CountMismatch {
            what,
            declared,
            found: declared + 1,
        }));
    }
    Ok(())
}

fn read_node(path: &Path) -> Result<(Vec<Vec3>, u8), MeshReadError> {
    let bytes = read_bytes(path)?;
    let text = as_text(path, &bytes)?;
    let mut t = Tokens::new(path, text, Some('#'));
    let n = t.expect_u64("number of nodes")?;
    let header_line = t.line();
    let dim = t.expect_u64("dimension")?;
    if dim != 3 {
        return Err(t.err(K::Unsupported {
            what: format!("dimension {dim} (only 3 is supported)"),
        }));
    }
    let nattr = t.expect_u64("number of attributes")?;
    let nmark = t.expect_u64("number of boundary markers")?;
    if nmark > 1 {
        return Err(t.err(K::Syntax {
            what: format!("boundary marker flag must be 0 or 1, found {nmark}"),
        }));
    }
    let per = 4 + nattr.min(1 << 20) as usize + nmark as usize;
    let cap = capped_count(path, Some(header_line), "nodes", n, t.remaining_bytes(), 2 * per)?;
    let n = n as usize;
    let mut positions = Vec::with_capacity(cap);
    let mut base = 0u8;
    for i in 0..n {
        let what = format!("node {i} of {n}");
        let id = t.expect_i64(&what)?;
        if i == 0 {
            if id != 0 && id != 1 {
                return Err(t.err(K::Syntax {
                    what: format!("the first node must be numbered 0 or 1, found {id}"),
                }));
            }
            base = id as u8;
        } else if id != i as i64 + base as i64 {
            return Err(t.err(K::Syntax {
                what: format!(
                    "node {i}: numbered {id}, expected {} (numbers must be consecutive)",
                    i as i64 + base as i64
                ),
            }));
        }
        let mut c = [0f64; 3];
        for (k, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
            c[k] = t.expect_f64(&what)?;
            check_finite(path, Some(t.line()), i, axis, c[k])?;
        }
        for _ in 0..nattr + nmark {
            t.expect_f64(&what)?;
        }
        positions.push(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32));
    }
    check_trailing(&mut t, "nodes", n as u64)?;
    Ok((positions, base))
}

/// Reads the tets of an `.ele` file over `node_count` nodes numbered from `base`.
fn read_ele(path: &Path, node_count: usize, base: u8) -> Result<Vec<[u32; 4]>, MeshReadError> {
    let bytes = read_bytes(path)?;
    let text = as_text(path, &bytes)?;
    let mut t = Tokens::new(path, text, Some('#'));
    let m = t.expect_u64("number of tetrahedra")?;
    let header_line = t.line();
    let npt = t.expect_u64("nodes per tetrahedron")?;
    if npt != 4 && npt != 10 {
        return Err(t.err(K::UnsupportedElement {
            element: 0,
            found: format!("{npt}-node element (4 or 10 expected)"),
        }));
    }
    let nattr = t.expect_u64("number of attributes")?;
    let per = 1 + npt as usize + nattr.min(1 << 20) as usize;
    let cap = capped_count(
        path,
        Some(header_line),
        "tetrahedra",
        m,
        t.remaining_bytes(),
        2 * per,
    )?;
    let m = m as usize;
    let mut tets = Vec::with_capacity(cap);
    let layout = EleLayout {
        npt,
        nattr,
        node_count,
        base,
    };
    for e in 0..m {
        tets.push(read_tet(&mut t, e, m, &layout)?);
    }
    check_trailing(&mut t, "tetrahedra", m as u64)?;
    if tets.is_empty() {
        return Err(MeshReadError::new(path, None, K::NoElements));
    }
    Ok(tets)
}

/// What each `.ele` record holds, and the nodes it may name.
struct EleLayout {
    /// Nodes per tetrahedron (4 or 10; the first four are kept).
    npt: u64,
    /// Attributes per tetrahedron (read and dropped).
    nattr: u64,
    /// Number of nodes.
    node_count: usize,
    /// The node numbering base (0 or 1).
    base: u8,
}

/// Tetrahedron `e` of `m`: its number, its nodes, its attributes.
fn read_tet(t: &mut Tokens<'_>, e: usize, m: usize, layout: &EleLayout) -> Result<[u32; 4], MeshReadError> {
    let what = format!("tetrahedron {e} of {m}");
    let id = t.expect_i64(&what)?;
    let first = if e == 0 { id } else { 0 };
    if e == 0 && first != 0 && first != 1 {
        return Err(t.err(K::Syntax {
            what: format!("the first tetrahedron must be numbered 0 or 1, found {id}"),
        }));
    }
    let mut tet = [0u32; 4];
    for k in 0..layout.npt as usize {
        let raw = t.expect_i64(&what)?;
        if k >= 4 {
            continue;
        }
        let i = raw - layout.base as i64;
        if i < 0 || i as usize >= layout.node_count {
            return Err(t.err(K::IndexOutOfRange {
                element: e,
                index: raw,
                node_count: layout.node_count,
                base: layout.base,
            }));
        }
        tet[k] = i as u32;
    }
    for _ in 0..layout.nattr {
        t.expect_f64(&what)?;
    }
    Ok(tet)
}

/// Writes `mesh` as TetGen `.node` + `.ele` (0-based, no attributes or markers) beside
/// `path` (a `.node`, `.ele` path or stem).
pub fn write_tetgen(path: &Path, mesh: &VolumeMesh) -> Result<(), MeshWriteError> {
    let (node_path, ele_path) = tetgen_paths(path);
    let create = |p: &Path| {
        std::fs::File::create(p)
            .map(std::io::BufWriter::new)
            .map_err(|e| MeshWriteError::io(p, e))
    };
    let mut w = create(&node_path)?;
    let io = |e| MeshWriteError::io(&node_path, e);
    writeln!(w, "{} 3 0 0", mesh.positions.len()).map_err(io)?;
    for (i, p) in mesh.positions.iter().enumerate() {
        writeln!(w, "{i} {} {} {}", p.x, p.y, p.z).map_err(io)?;
    }
    writeln!(w, "# written by incise").map_err(io)?;
    w.flush().map_err(io)?;
    let mut w = create(&ele_path)?;
    let io = |e| MeshWriteError::io(&ele_path, e);
    writeln!(w, "{} 4 0", mesh.tets.len()).map_err(io)?;
    for (i, t) in mesh.tets.iter().enumerate() {
        writeln!(w, "{i} {} {} {} {}", t[0], t[1], t[2], t[3]).map_err(io)?;
    }
    writeln!(w, "# written by incise").map_err(io)?;
    w.flush().map_err(io)
}
