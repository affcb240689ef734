//! Gmsh `.msh`: 4.1 ASCII and binary read through `mshio`, 2.2 ASCII read by hand
//! (mshio reads 4.1 only), 4.1 ASCII and binary written by hand (no crate writes MSH).
//!
//! Element policy: when the file holds 3-D cells, they must all be 4-node tetrahedra
//! (others are [`MeshReadErrorKind::MixedElementTypes`](super::MeshReadErrorKind::MixedElementTypes)) and lower-dimensional elements
//! (points, lines, boundary triangles of physical groups) are ignored; otherwise the
//! 3-node triangles form a surface.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use glam::Vec3;

use super::MeshData;
use super::error::{MeshReadError, MeshReadErrorKind as K, MeshWriteError};
use super::text::{Tokens, as_text, capped_count, check_finite, line_of, read_bytes};
use crate::mesh::plain::{SurfaceMesh, VolumeMesh};

/// How an MSH file is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MshEncoding {
    /// Text.
    Ascii,
    /// Little-endian binary (sizes of 8 bytes).
    Binary,
}

/// Reads an MSH 4.1 (ASCII or binary) or 2.2 (ASCII) file.
pub fn read_msh(path: &Path) -> Result<MeshData, MeshReadError> {
    let bytes = read_bytes(path)?;
    let (version, file_type, data_size, line) = header(path, &bytes)?;
    let err = |kind| MeshReadError::new(path, Some(line), kind);
    if version.starts_with("2.") {
        if file_type != 0 {
            return Err(err(K::Unsupported {
                what: format!("MSH {version} binary (MSH 2 is read as ASCII only)"),
            }));
        }
        let text = as_text(path, &bytes)?;
        return read_msh2(path, text);
    }
    if version != "4.1" {
        return Err(err(K::Unsupported {
            what: format!("MSH version {version} (4.1 and 2.2 are supported)"),
        }));
    }
    if data_size != 8 && data_size != 4 {
        return Err(err(K::Unsupported {
            what: format!("MSH data size {data_size} (4 or 8 supported)"),
        }));
    }
    read_msh4(path, &bytes)
}

/// Parses the `$MeshFormat` header: version string, file type, data size, line.
fn header(path: &Path, bytes: &[u8]) -> Result<(String, u8, u64, usize), MeshReadError> {
    let start = bytes.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(0);
    let head = &bytes[start..bytes.len().min(start + 256)];
    let bad = |what: &str| {
        MeshReadError::new(
            path,
            Some(line_of(bytes, start)),
            K::Syntax {
                what: what.to_string(),
            },
        )
    };
    if !head.starts_with(b"$MeshFormat") {
        return Err(bad("not an MSH file: it must start with $MeshFormat"));
    }
    let rest = &head[b"$MeshFormat".len()..];
    let text_end = rest
        .iter()
        .position(|&b| b == b'\n' || b == b'\r')
        .unwrap_or(rest.len());
    let after = &rest[text_end..];
    let after = &after[after.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(0)..];
    let eol = after.iter().position(|&b| b == b'\n').unwrap_or(after.len());
    let line = std::str::from_utf8(&after[..eol]).map_err(|_| bad("unreadable $MeshFormat line"))?;
    let mut it = line.split_ascii_whitespace();
    let version = it.next().ok_or_else(|| bad("missing MSH version"))?.to_string();
    let file_type: u8 = it
        .next()
        .and_then(|s| s.parse().ok())
        .filter(|&t| t <= 1)
        .ok_or_else(|| bad("file type must be 0 (ASCII) or 1 (binary)"))?;
    let data_size: u64 = it
        .next()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| bad("missing data size"))?;
    Ok((version, file_type, data_size, line_of(bytes, start) + 1))
}

fn read_msh4(path: &Path, bytes: &[u8]) -> Result<MeshData, MeshReadError> {
    // mshio has a few panicking paths on malformed input (unwraps, integer underflow in
    // its tag arithmetic); contain them and report them as errors.
    let parsed = std::panic::catch_unwind(|| {
        mshio::parse_msh_bytes(bytes).map_err(|e| {
            let offset = e
                .backtrace
                .first()
                .map(|(rest, _)| bytes.len() - rest.len())
                .unwrap_or(0);
            let msg: Vec<String> = e.backtrace.iter().rev().map(|(_, k)| k.to_string()).collect();
            (offset, msg.join(": "))
        })
    });
    let msh = match parsed {
        Ok(Ok(m)) => m,
        Ok(Err((offset, message))) => {
            let line = bytes
                .contains(&0)
                .then_some(())
                .map_or(Some(line_of(bytes, offset)), |_| None);
            return Err(MeshReadError::new(
                path,
                line,
                K::Crate {
                    crate_name: "mshio",
                    message: if line.is_none() {
                        format!("{message} (at byte {offset})")
                    } else {
                        message
                    },
                },
            ));
        }
        Err(_) => {
            return Err(MeshReadError::new(
                path,
                None,
                K::Crate {
                    crate_name: "mshio",
                    message: "the parser panicked on malformed input".into(),
                },
            ));
        }
    };
    let err = |kind| MeshReadError::new(path, None, kind);
    let nodes = msh.data.nodes.ok_or_else(|| {
        err(K::Truncated {
            expected: "a $Nodes section".into(),
        })
    })?;
    let mut positions = Vec::new();
    let mut tag_of_node: Vec<u64> = Vec::new();
    let mut running = nodes.min_node_tag;
    for block in &nodes.node_blocks {
        let mut tags = vec![0u64; block.nodes.len()];
        match &block.node_tags {
            Some(map) => {
                for (&tag, &i) in map {
                    if let Some(t) = tags.get_mut(i) {
                        *t = tag;
                    }
                }
            }
            None => {
                for t in &mut tags {
                    *t = running;
                    running += 1;
                }
            }
        }
        for (node, tag) in block.nodes.iter().zip(tags) {
            let i = positions.len();
            check_finite(path, None, i, 'x', node.x)?;
            check_finite(path, None, i, 'y', node.y)?;
            check_finite(path, None, i, 'z', node.z)?;
            positions.push(Vec3::new(node.x as f32, node.y as f32, node.z as f32));
            tag_of_node.push(tag);
        }
    }
    if positions.len() as u64 != nodes.num_nodes {
        return Err(err(K::CountMismatch {
            what: "nodes",
            declared: nodes.num_nodes,
            found: positions.len() as u64,
        }));
    }
    let index: HashMap<u64, u32> = tag_of_node
        .iter()
        .enumerate()
        .map(|(i, &t)| (t, i as u32))
        .collect();
    let elements = msh.data.elements.ok_or_else(|| err(K::NoElements))?;
    let mut cells = Cells::default();
    let mut element = 0usize;
    for block in &elements.element_blocks {
        let (dim, kind) = element_kind(block.element_type as i32);
        for el in &block.elements {
            let mut ids = Vec::with_capacity(el.nodes.len());
            for &tag in &el.nodes {
                ids.push(
                    *index
                        .get(&tag)
                        .ok_or_else(|| err(K::UnknownNodeTag { element, tag }))?,
                );
            }
            cells.push(path, None, element, dim, kind, &ids)?;
            element += 1;
        }
    }
    cells.finish(path, positions)
}

/// Dimension and name of a Gmsh element type; name "tet4"/"tri3" are the kept kinds.
pub(crate) fn element_kind(ty: i32) -> (u8, &'static str) {
    match ty {
        15 => (0, "point"),
        1 => (1, "line"),
        8 => (1, "line3"),
        2 => (2, "tri3"),
        3 => (2, "quad4"),
        9 => (2, "tri6"),
        10 => (2, "quad9"),
        16 => (2, "quad8"),
        4 => (3, "tet4"),
        5 => (3, "hex8"),
        6 => (3, "prism6"),
        7 => (3, "pyramid5"),
        11 => (3, "tet10"),
        12 => (3, "hex27"),
        13 => (3, "prism18"),
        14 => (3, "pyramid14"),
        17 => (3, "hex20"),
        _ => (255, "unknown"),
    }
}

/// Nodes per element of the MSH 2.2 types [`element_kind`] knows.
fn nodes_per_element(ty: i32) -> Option<usize> {
    Some(match ty {
        15 => 1,
        1 => 2,
        8 => 3,
        2 => 3,
        3 => 4,
        9 => 6,
        10 => 9,
        16 => 8,
        4 => 4,
        5 => 8,
        6 => 6,
        7 => 5,
        11 => 10,
        12 => 27,
        13 => 18,
        14 => 14,
        17 => 20,
        _ => return None,
    })
}

/// Collects tets and triangles while enforcing the element policy of the module.
#[derive(Default)]
pub(crate) struct Cells {
    tets: Vec<[u32; 4]>,
    tris: Vec<[u32; 3]>,
    first_3d: Option<&'static str>,
    first_2d: Option<&'static str>,
}

impl Cells {
    pub(crate) fn push(
        &mut self,
        path: &Path,
        line: Option<usize>,
        element: usize,
        dim: u8,
        kind: &'static str,
        ids: &[u32],
    ) -> Result<(), MeshReadError> {
        let err = |kind| MeshReadError::new(path, line, kind);
        match dim {
            3 => {
                let first = *self.first_3d.get_or_insert(kind);
                if kind != "tet4" {
                    return Err(err(if first == "tet4" || !self.tets.is_empty() {
                        K::MixedElementTypes {
                            element,
                            found: kind.into(),
                            expected: "tet4".into(),
                        }
                    } else {
                        K::UnsupportedElement {
                            element,
                            found: kind.into(),
                        }
                    }));
                }
                if let Some(f) = self.first_3d.filter(|f| *f != "tet4") {
                    return Err(err(K::MixedElementTypes {
                        element,
                        found: "tet4".into(),
                        expected: f.into(),
                    }));
                }
                self.tets.push([ids[0], ids[1], ids[2], ids[3]]);
            }
            2 => {
                self.first_2d.get_or_insert(kind);
                if kind == "tri3" {
                    self.tris.push([ids[0], ids[1], ids[2]]);
                } else if self.first_3d.is_none() && !self.tris.is_empty() {
                    return Err(err(K::MixedElementTypes {
                        element,
                        found: kind.into(),
                        expected: "tri3".into(),
                    }));
                }
            }
            0 | 1 => {}
            _ => {
                return Err(err(K::UnsupportedElement {
                    element,
                    found: kind.into(),
                }));
            }
        }
        Ok(())
    }

    pub(crate) fn finish(self, path: &Path, positions: Vec<Vec3>) -> Result<MeshData, MeshReadError> {
        if !self.tets.is_empty() {
            Ok(MeshData::Volume(VolumeMesh {
                positions,
                tets: self.tets,
            }))
        } else if !self.tris.is_empty() {
            if let Some(k) = self.first_2d.filter(|k| *k != "tri3") {
                return Err(MeshReadError::new(
                    path,
                    None,
                    K::MixedElementTypes {
                        element: 0,
                        found: k.into(),
                        expected: "tri3".into(),
                    },
                ));
            }
            Ok(MeshData::Surface(SurfaceMesh {
                positions,
                triangles: self.tris,
                uv: None,
            }))
        } else if let Some(k) = self.first_2d {
            Err(MeshReadError::new(
                path,
                None,
                K::UnsupportedElement {
                    element: 0,
                    found: k.into(),
                },
            ))
        } else {
            Err(MeshReadError::new(path, None, K::NoElements))
        }
    }
}

/// Skips a section body up to its `$End…` token.
fn skip_section(t: &mut Tokens<'_>, name: &str) -> Result<(), MeshReadError> {
    let end = format!("$End{}", &name[1..]);
    loop {
        let tok = t.expect(&end)?;
        if tok == end {
            return Ok(());
        }
    }
}

fn read_msh2(path: &Path, text: &str) -> Result<MeshData, MeshReadError> {
    let mut t = Tokens::new(path, text, None);
    let mut positions: Vec<Vec3> = Vec::new();
    let mut index: HashMap<u64, u32> = HashMap::new();
    let mut cells = Cells::default();
    let mut have_nodes = false;
    let mut have_elements = false;
    while let Some(tok) = t.next_token() {
        match tok {
            "$MeshFormat" => skip_section(&mut t, tok)?,
            "$Nodes" => {
                let n = t.expect_u64("number of nodes")?;
                let cap = capped_count(path, Some(t.line()), "nodes", n, t.remaining_bytes(), 8)?;
                positions.reserve(cap);
                let n = n as usize;
                for i in 0..n {
                    let what = format!("node {i} of {n}");
                    let tag = t.expect_u64(&what)?;
                    let mut c = [0f64; 3];
                    for (k, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
                        c[k] = t.expect_f64(&what)?;
                        check_finite(path, Some(t.line()), i, axis, c[k])?;
                    }
                    if index.insert(tag, i as u32).is_some() {
                        return Err(t.err(K::Syntax {
                            what: format!("node tag {tag} defined twice"),
                        }));
                    }
                    positions.push(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32));
                }
                let end = t.expect("$EndNodes")?;
                if end != "$EndNodes" {
                    return Err(t.err(K::CountMismatch {
                        what: "nodes",
                        declared: n as u64,
                        found: n as u64 + 1,
                    }));
                }
                have_nodes = true;
            }
            "$Elements" => {
                if !have_nodes {
                    return Err(t.err(K::Syntax {
                        what: "$Elements before $Nodes".into(),
                    }));
                }
                let m = t.expect_u64("number of elements")?;
                capped_count(path, Some(t.line()), "elements", m, t.remaining_bytes(), 10)?;
                let m = m as usize;
                for e in 0..m {
                    let what = format!("element {e} of {m}");
                    t.expect_u64(&what)?;
                    let ty = t.expect_i64(&what)?;
                    let line = Some(t.line());
                    let Some(k) = nodes_per_element(ty as i32) else {
                        return Err(t.err(K::UnsupportedElement {
                            element: e,
                            found: format!("Gmsh type {ty}"),
                        }));
                    };
                    let ntags = t.expect_u64(&what)?;
                    if ntags > 64 {
                        return Err(t.err(K::Syntax {
                            what: format!("element {e}: {ntags} tags"),
                        }));
                    }
                    for _ in 0..ntags {
                        t.expect_i64(&what)?;
                    }
                    let mut ids = Vec::with_capacity(k);
                    for _ in 0..k {
                        let tag = t.expect_u64(&what)?;
                        ids.push(
                            *index
                                .get(&tag)
                                .ok_or_else(|| t.err(K::UnknownNodeTag { element: e, tag }))?,
                        );
                    }
                    let (dim, kind) = element_kind(ty as i32);
                    cells.push(path, line, e, dim, kind, &ids)?;
                }
                let end = t.expect("$EndElements")?;
                if end != "$EndElements" {
                    return Err(t.err(K::CountMismatch {
                        what: "elements",
                        declared: m as u64,
                        found: m as u64 + 1,
                    }));
                }
                have_elements = true;
            }
            s if s.starts_with('$') && !s.starts_with("$End") => skip_section(&mut t, s)?,
            s => {
                return Err(t.err(K::Syntax {
                    what: format!("expected a $Section, found {s:?}"),
                }));
            }
        }
    }
    if !have_elements {
        return Err(MeshReadError::new(
            path,
            None,
            K::Truncated {
                expected: "an $Elements section".into(),
            },
        ));
    }
    cells.finish(path, positions)
}

/// What an MSH writer writes: nodes and one block of one element type.
fn write_msh_parts(
    path: &Path,
    positions: &[Vec3],
    elements: &[&[u32]],
    dim: i32,
    ty: i32,
    encoding: MshEncoding,
) -> Result<(), MeshWriteError> {
    let f = std::fs::File::create(path).map_err(|e| MeshWriteError::io(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    let io = |e| MeshWriteError::io(path, e);
    let n = positions.len() as u64;
    let m = elements.len() as u64;
    match encoding {
        MshEncoding::Ascii => {
            writeln!(w, "$MeshFormat\n4.1 0 8\n$EndMeshFormat").map_err(io)?;
            writeln!(w, "$Nodes\n1 {n} 1 {n}\n{dim} 1 0 {n}").map_err(io)?;
            for i in 1..=n {
                writeln!(w, "{i}").map_err(io)?;
            }
            for p in positions {
                writeln!(w, "{} {} {}", p.x, p.y, p.z).map_err(io)?;
            }
            writeln!(w, "$EndNodes\n$Elements\n1 {m} 1 {m}\n{dim} 1 {ty} {m}").map_err(io)?;
            for (e, el) in elements.iter().enumerate() {
                write!(w, "{}", e + 1).map_err(io)?;
                for &k in el.iter() {
                    write!(w, " {}", k as u64 + 1).map_err(io)?;
                }
                writeln!(w).map_err(io)?;
            }
            writeln!(w, "$EndElements").map_err(io)?;
        }
        MshEncoding::Binary => {
            let mut b: Vec<u8> = Vec::new();
            b.extend_from_slice(b"$MeshFormat\n4.1 1 8\n");
            b.extend_from_slice(&1i32.to_le_bytes());
            b.extend_from_slice(b"\n$EndMeshFormat\n$Nodes\n");
            for v in [1u64, n, 1, n.max(1)] {
                b.extend_from_slice(&v.to_le_bytes());
            }
            for v in [dim, 1, 0] {
                b.extend_from_slice(&v.to_le_bytes());
            }
            b.extend_from_slice(&n.to_le_bytes());
            for i in 1..=n {
                b.extend_from_slice(&i.to_le_bytes());
            }
            for p in positions {
                for c in p.to_array() {
                    b.extend_from_slice(&(c as f64).to_le_bytes());
                }
            }
            b.extend_from_slice(b"\n$EndNodes\n$Elements\n");
            for v in [1u64, m, 1, m.max(1)] {
                b.extend_from_slice(&v.to_le_bytes());
            }
            for v in [dim, 1, ty] {
                b.extend_from_slice(&v.to_le_bytes());
            }
            b.extend_from_slice(&m.to_le_bytes());
            for (e, el) in elements.iter().enumerate() {
                b.extend_from_slice(&(e as u64 + 1).to_le_bytes());
                for &k in el.iter() {
                    b.extend_from_slice(&(k as u64 + 1).to_le_bytes());
                }
            }
            b.extend_from_slice(b"\n$EndElements\n");
            w.write_all(&b).map_err(io)?;
        }
    }
    w.flush().map_err(io)
}

/// Writes a volume as MSH 4.1 (one node block, one tet block on volume entity 1).
pub fn write_msh_volume(path: &Path, mesh: &VolumeMesh, encoding: MshEncoding) -> Result<(), MeshWriteError> {
    let els: Vec<&[u32]> = mesh.tets.iter().map(|t| &t[..]).collect();
    write_msh_parts(path, &mesh.positions, &els, 3, 4, encoding)
}

/// Writes a surface as MSH 4.1 (one node block, one triangle block on surface entity 1).
pub fn write_msh_surface(
    path: &Path,
    mesh: &SurfaceMesh,
    encoding: MshEncoding,
) -> Result<(), MeshWriteError> {
    let els: Vec<&[u32]> = mesh.triangles.iter().map(|t| &t[..]).collect();
    write_msh_parts(path, &mesh.positions, &els, 2, 2, encoding)
}
