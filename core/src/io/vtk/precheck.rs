//! The count check run before vtkio sees a file (see the module doc of [`super`]).

use std::path::Path;

use crate::io::error::{MeshReadError, MeshReadErrorKind as K};
use crate::io::text::{GIGANTIC_MARGIN, line_of};

/// Rejects declared counts larger than the file can hold (see the module doc).
pub(super) fn precheck(path: &Path, bytes: &[u8]) -> Result<(), MeshReadError> {
    let mut offset = 0usize;
    for raw in bytes.split(|&b| b == b'\n') {
        let start = offset;
        offset += raw.len() + 1;
        let Ok(text) = std::str::from_utf8(raw) else {
            continue;
        };
        let line = CountLine {
            path,
            bytes,
            start,
            text,
        };
        line.check_keyword_counts()?;
        line.check_attribute_counts()?;
    }
    Ok(())
}

/// One line of a file under [`precheck`], with what its errors name.
struct CountLine<'a> {
    /// The file.
    path: &'a Path,
    /// The whole file.
    bytes: &'a [u8],
    /// Byte offset of the line's start.
    start: usize,
    /// The line.
    text: &'a str,
}

impl CountLine<'_> {
    /// An error at this line.
    fn err(&self, kind: K) -> MeshReadError {
        MeshReadError::new(self.path, Some(line_of(self.bytes, self.start)), kind)
    }

    /// A `CountTooLarge` error at this line.
    fn too_large(&self, declared: u64, max: u64) -> MeshReadError {
        self.err(K::CountTooLarge {
            what: "VTK declared count",
            declared,
            max,
            file_bytes: self.bytes.len() as u64,
        })
    }

    /// The counts after a legacy keyword (`POINTS n`, `CELLS n size`, …).
    fn check_keyword_counts(&self) -> Result<(), MeshReadError> {
        let mut it = self.text.split_ascii_whitespace();
        let min_bytes = match it.next().unwrap_or("") {
            "POINTS" => 3,
            "CELLS" | "CELL_TYPES" | "POINT_DATA" | "CELL_DATA" | "POLYGONS" => 1,
            _ => 0,
        };
        if let Some(max) = self.bytes.len().checked_div(min_bytes) {
            let max = max as u64;
            for tok in it.take(2) {
                if let Ok(n) = tok.parse::<u64>()
                    && n > max.saturating_add(GIGANTIC_MARGIN)
                {
                    return Err(self.too_large(n, max));
                }
            }
        }
        Ok(())
    }

    /// The counts of XML attributes (`NumberOfPoints="n"`, …).
    fn check_attribute_counts(&self) -> Result<(), MeshReadError> {
        let len = self.bytes.len() as u64;
        for attr in ["NumberOfPoints=\"", "NumberOfCells=\"", "NumberOfPolys=\""] {
            let mut rest = self.text;
            while let Some(i) = rest.find(attr) {
                rest = &rest[i + attr.len()..];
                let digits: String = rest.chars().take_while(|c| *c != '"').collect();
                let n: u64 = digits.trim().parse().map_err(|_| {
                    self.err(K::Syntax {
                        what: format!("{}{digits}\" is not a count", attr),
                    })
                })?;
                if n > len.saturating_add(GIGANTIC_MARGIN) {
                    return Err(self.too_large(n, len));
                }
            }
        }
        Ok(())
    }
}
