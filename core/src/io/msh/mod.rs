//! Gmsh `.msh`: 4.1 ASCII and binary read through `mshio`, 2.2 ASCII read by hand
//! (mshio reads 4.1 only), 4.1 ASCII and binary written by hand (no crate writes MSH).
//!
//! Element policy: when the file holds 3-D cells, they must all be 4-node tetrahedra
//! (others are [`MeshReadErrorKind::MixedElementTypes`](super::MeshReadErrorKind::MixedElementTypes)) and lower-dimensional elements
//! (points, lines, boundary triangles of physical groups) are ignored; otherwise the
//! 3-node triangles form a surface.
//!
//! [`read_msh`] reads the `$MeshFormat` header here and hands the file to `msh4` or
//! `msh2`; the writers are in `write`.

mod msh2;
mod msh4;
mod write;

use std::path::Path;

use super::MeshData;
use super::error::{MeshReadError, MeshReadErrorKind as K};
use super::text::{as_text, line_of, read_bytes};

pub use write::{write_msh_surface, write_msh_volume};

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
    let MshHeader {
        version,
        file_type,
        data_size,
        line,
    } = header(path, &bytes)?;
    let err = |kind| MeshReadError::new(path, Some(line), kind);
    if version.starts_with("2.") {
        if file_type != 0 {
            return Err(err(K::Unsupported {
                what: format!("MSH {version} binary (MSH 2 is read as ASCII only)"),
            }));
        }
        let text = as_text(path, &bytes)?;
        return msh2::read_msh2(path, text);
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
    msh4::read_msh4(path, &bytes)
}

/// The `$MeshFormat` header of a file.
struct MshHeader {
    /// The version string (`4.1`, `2.2`, …).
    version: String,
    /// 0 (ASCII) or 1 (binary).
    file_type: u8,
    /// The size of `size_t` the file declares.
    data_size: u64,
    /// The line of the version (for errors about it).
    line: usize,
}

/// Parses the `$MeshFormat` header.
fn header(path: &Path, bytes: &[u8]) -> Result<MshHeader, MeshReadError> {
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
    let line = format_line(&head[b"$MeshFormat".len()..]);
    let line = std::str::from_utf8(line).map_err(|_| bad("unreadable $MeshFormat line"))?;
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
    Ok(MshHeader {
        version,
        file_type,
        data_size,
        line: line_of(bytes, start) + 1,
    })
}

/// The line after `$MeshFormat` (the rest of its own line and the whitespace after it
/// skipped), without its newline.
fn format_line(rest: &[u8]) -> &[u8] {
    let text_end = rest
        .iter()
        .position(|&b| b == b'\n' || b == b'\r')
        .unwrap_or(rest.len());
    let after = &rest[text_end..];
    let after = &after[after.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(0)..];
    let eol = after.iter().position(|&b| b == b'\n').unwrap_or(after.len());
    &after[..eol]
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
