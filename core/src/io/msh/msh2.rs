//! MSH 2.2 ASCII, read by hand (mshio reads 4.1 only): `$Nodes` and `$Elements`; other
//! sections are skipped.

use std::collections::HashMap;
use std::path::Path;

use glam::Vec3;

use super::element_kind;
use crate::io::MeshData;
use crate::io::cells::Cells;
use crate::io::error::{MeshReadError, MeshReadErrorKind as K};
use crate::io::text::{Tokens, capped_count, check_finite};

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

/// Reads the `end` token closing a section of `declared` items; anything else there
/// means the section holds more items than declared.
fn expect_end(t: &mut Tokens<'_>, end: &str, what: &'static str, declared: u64) -> Result<(), MeshReadError> {
    if t.expect(end)? != end {
        return Err(t.err(K::CountMismatch {
            what,
            declared,
            found: declared + 1,
        }));
    }
    Ok(())
}

/// The MSH 2.2 reader: the token cursor and what the sections gave so far.
struct Msh2Reader<'a> {
    /// The file.
    path: &'a Path,
    /// The cursor.
    t: Tokens<'a>,
    /// Nodes in file order.
    positions: Vec<Vec3>,
    /// The position of each node tag in `positions`.
    index: HashMap<u64, u32>,
    /// Elements under the element policy.
    cells: Cells,
    /// Whether a `$Nodes` section was read.
    have_nodes: bool,
    /// Whether an `$Elements` section was read.
    have_elements: bool,
}

/// Reads an MSH 2.2 ASCII file.
pub(super) fn read_msh2(path: &Path, text: &str) -> Result<MeshData, MeshReadError> {
    let mut r = Msh2Reader {
        path,
        t: Tokens::new(path, text, None),
        positions: Vec::new(),
        index: HashMap::new(),
        cells: Cells::default(),
        have_nodes: false,
        have_elements: false,
    };
    while let Some(tok) = r.t.next_token() {
        r.section(tok)?;
    }
    if !r.have_elements {
        return Err(MeshReadError::new(
            path,
            None,
            K::Truncated {
                expected: "an $Elements section".into(),
            },
        ));
    }
    r.cells.finish(path, r.positions)
}

impl<'a> Msh2Reader<'a> {
    /// Reads or skips the section that `tok` opens.
    fn section(&mut self, tok: &'a str) -> Result<(), MeshReadError> {
        match tok {
            "$MeshFormat" => skip_section(&mut self.t, tok),
            "$Nodes" => self.read_nodes(),
            "$Elements" => self.read_elements(),
            s if s.starts_with('$') && !s.starts_with("$End") => skip_section(&mut self.t, s),
            s => Err(self.t.err(K::Syntax {
                what: format!("expected a $Section, found {s:?}"),
            })),
        }
    }

    /// The body of `$Nodes`: the count, then `tag x y z` per node.
    fn read_nodes(&mut self) -> Result<(), MeshReadError> {
        let n = self.t.expect_u64("number of nodes")?;
        let cap = capped_count(
            self.path,
            Some(self.t.line()),
            "nodes",
            n,
            self.t.remaining_bytes(),
            8,
        )?;
        self.positions.reserve(cap);
        let n = n as usize;
        for i in 0..n {
            self.read_node(i, n)?;
        }
        expect_end(&mut self.t, "$EndNodes", "nodes", n as u64)?;
        self.have_nodes = true;
        Ok(())
    }

    /// Node `i` of `n`.
    fn read_node(&mut self, i: usize, n: usize) -> Result<(), MeshReadError> {
        let what = format!("node {i} of {n}");
        let tag = self.t.expect_u64(&what)?;
        let mut c = [0f64; 3];
        for (k, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
            c[k] = self.t.expect_f64(&what)?;
            check_finite(self.path, Some(self.t.line()), i, axis, c[k])?;
        }
        if self.index.insert(tag, i as u32).is_some() {
            return Err(self.t.err(K::Syntax {
                what: format!("node tag {tag} defined twice"),
            }));
        }
        self.positions
            .push(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32));
        Ok(())
    }

    /// The body of `$Elements` (after `$Nodes`): the count, then one element per line.
    fn read_elements(&mut self) -> Result<(), MeshReadError> {
        if !self.have_nodes {
            return Err(self.t.err(K::Syntax {
                what: "$Elements before $Nodes".into(),
            }));
        }
        let m = self.t.expect_u64("number of elements")?;
        capped_count(
            self.path,
            Some(self.t.line()),
            "elements",
            m,
            self.t.remaining_bytes(),
            10,
        )?;
        let m = m as usize;
        for e in 0..m {
            self.read_element(e, m)?;
        }
        expect_end(&mut self.t, "$EndElements", "elements", m as u64)?;
        self.have_elements = true;
        Ok(())
    }

    /// Element `e` of `m`: `number type ntags tags… nodes…`.
    fn read_element(&mut self, e: usize, m: usize) -> Result<(), MeshReadError> {
        let what = format!("element {e} of {m}");
        self.t.expect_u64(&what)?;
        let ty = self.t.expect_i64(&what)?;
        let line = Some(self.t.line());
        let Some(k) = nodes_per_element(ty as i32) else {
            return Err(self.t.err(K::UnsupportedElement {
                element: e,
                found: format!("Gmsh type {ty}"),
            }));
        };
        self.skip_tags(e, &what)?;
        let ids = self.node_ids(e, k, &what)?;
        let (dim, kind) = element_kind(ty as i32);
        self.cells.push(self.path, line, e, dim, kind, &ids)
    }

    /// The tag count of element `e` (at most 64) and its tags, which are dropped.
    fn skip_tags(&mut self, e: usize, what: &str) -> Result<(), MeshReadError> {
        let ntags = self.t.expect_u64(what)?;
        if ntags > 64 {
            return Err(self.t.err(K::Syntax {
                what: format!("element {e}: {ntags} tags"),
            }));
        }
        for _ in 0..ntags {
            self.t.expect_i64(what)?;
        }
        Ok(())
    }

    /// The `k` node tags of element `e`, resolved to node positions.
    fn node_ids(&mut self, e: usize, k: usize, what: &str) -> Result<Vec<u32>, MeshReadError> {
        let mut ids = Vec::with_capacity(k);
        for _ in 0..k {
            let tag = self.t.expect_u64(what)?;
            ids.push(
                *self
                    .index
                    .get(&tag)
                    .ok_or_else(|| self.t.err(K::UnknownNodeTag { element: e, tag }))?,
            );
        }
        Ok(ids)
    }
}
