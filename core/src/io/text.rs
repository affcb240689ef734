//! Shared helpers of the hand-written text readers: whole-file loading with UTF-8 and
//! emptiness checks, a token cursor that knows its line, and count capping.

use std::path::Path;

use super::error::{MeshReadError, MeshReadErrorKind as K};

/// Reads a whole file as bytes; an empty file is an error.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, MeshReadError> {
    let bytes = std::fs::read(path).map_err(|e| MeshReadError::new(path, None, K::Io(e)))?;
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(MeshReadError::new(path, None, K::Empty));
    }
    Ok(bytes)
}

/// Checks that `bytes` are UTF-8 text.
pub(crate) fn as_text<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str, MeshReadError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let offset = e.valid_up_to();
        let line = 1 + bytes[..offset].iter().filter(|&&b| b == b'\n').count();
        MeshReadError::new(path, Some(line), K::NotText { offset })
    })
}

/// 1-based line of byte `offset` in `bytes`.
#[cfg_attr(not(feature = "io"), allow(dead_code))] // used by the MSH reader
pub(crate) fn line_of(bytes: &[u8], offset: usize) -> usize {
    1 + bytes[..offset.min(bytes.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

/// Declared counts at most this far beyond what the file can hold are left to the
/// reading loop (which reports the truncation at its line); larger ones are rejected
/// up front as [`K::CountTooLarge`].
pub(crate) const GIGANTIC_MARGIN: u64 = 1 << 20;

/// Checks a declared count against what `file_bytes` bytes can hold when each item
/// takes at least `min_item_bytes`: rejects a gigantic one, and returns a capacity safe
/// to reserve (never more than the file can hold). Read loops still run to the
/// declared count and report a truncation where it happens.
pub(crate) fn capped_count(
    path: &Path,
    line: Option<usize>,
    what: &'static str,
    declared: u64,
    file_bytes: usize,
    min_item_bytes: usize,
) -> Result<usize, MeshReadError> {
    let max = (file_bytes / min_item_bytes.max(1)) as u64;
    if declared > max.saturating_add(GIGANTIC_MARGIN) {
        return Err(MeshReadError::new(
            path,
            line,
            K::CountTooLarge {
                what,
                declared,
                max,
                file_bytes: file_bytes as u64,
            },
        ));
    }
    Ok(declared.min(max) as usize)
}

/// A cursor over whitespace-separated tokens that tracks line numbers and skips
/// comments (from `comment` to the end of the line).
#[derive(Debug)]
pub(crate) struct Tokens<'a> {
    path: &'a Path,
    text: &'a str,
    pos: usize,
    line: usize,
    comment: Option<char>,
}

impl<'a> Tokens<'a> {
    pub(crate) fn new(path: &'a Path, text: &'a str, comment: Option<char>) -> Self {
        Self {
            path,
            text,
            pos: 0,
            line: 1,
            comment,
        }
    }

    /// Line of the last token returned (or of the cursor).
    pub(crate) fn line(&self) -> usize {
        self.line
    }

    /// Bytes not yet consumed.
    pub(crate) fn remaining_bytes(&self) -> usize {
        self.text.len() - self.pos
    }

    pub(crate) fn err(&self, kind: K) -> MeshReadError {
        MeshReadError::new(self.path, Some(self.line), kind)
    }

    /// The next token, or `None` at the end.
    pub(crate) fn next_token(&mut self) -> Option<&'a str> {
        let b = self.text.as_bytes();
        loop {
            while self.pos < b.len() && b[self.pos].is_ascii_whitespace() {
                if b[self.pos] == b'\n' {
                    self.line += 1;
                }
                self.pos += 1;
            }
            if self.pos >= b.len() {
                return None;
            }
            if let Some(c) = self.comment
                && b[self.pos] == c as u8
            {
                while self.pos < b.len() && b[self.pos] != b'\n' {
                    self.pos += 1;
                }
                continue;
            }
            let start = self.pos;
            while self.pos < b.len() && !b[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            return Some(&self.text[start..self.pos]);
        }
    }

    /// The next token, or a `Truncated` error naming `what`.
    pub(crate) fn expect(&mut self, what: &str) -> Result<&'a str, MeshReadError> {
        self.next_token().ok_or_else(|| {
            self.err(K::Truncated {
                expected: what.to_string(),
            })
        })
    }

    /// The next token parsed as a non-negative integer.
    pub(crate) fn expect_u64(&mut self, what: &str) -> Result<u64, MeshReadError> {
        let t = self.expect(what)?;
        t.parse::<u64>().map_err(|_| {
            self.err(K::Syntax {
                what: format!("expected {what} (a non-negative integer), found {t:?}"),
            })
        })
    }

    /// The next token parsed as an integer.
    pub(crate) fn expect_i64(&mut self, what: &str) -> Result<i64, MeshReadError> {
        let t = self.expect(what)?;
        t.parse::<i64>().map_err(|_| {
            self.err(K::Syntax {
                what: format!("expected {what} (an integer), found {t:?}"),
            })
        })
    }

    /// The next token parsed as a number.
    pub(crate) fn expect_f64(&mut self, what: &str) -> Result<f64, MeshReadError> {
        let t = self.expect(what)?;
        parse_f64(t).ok_or_else(|| {
            self.err(K::Syntax {
                what: format!("expected {what} (a number), found {t:?}"),
            })
        })
    }
}

/// Parses a number, rounded once, directly to the `f32` the meshes store (so the
/// shortest representation of an `f32` reads back to the same bits); accepts `nan` and
/// `inf` and values beyond `f32` (which become infinite), rejected later as non-finite.
pub(crate) fn parse_f64(t: &str) -> Option<f64> {
    t.parse::<f32>().ok().map(f64::from)
}

/// Checks that a coordinate is finite.
pub(crate) fn check_finite(
    path: &Path,
    line: Option<usize>,
    node: usize,
    axis: char,
    value: f64,
) -> Result<(), MeshReadError> {
    if value.is_finite() && (value as f32).is_finite() {
        Ok(())
    } else {
        Err(MeshReadError::new(path, line, K::NonFinite { node, axis, value }))
    }
}
