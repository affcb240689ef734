//! Tool mesh files: an OBJ whose faces are the render mesh and whose `l` (polyline)
//! elements are the active edges.
//!
//! Convention (also in `docs/tools.md`):
//! - `v x y z` vertices and `f` faces (triangles or fans) in the tool frame form the
//!   render mesh;
//! - `l a b` marks the edge `a–b` active; its behaviour is the current group
//!   (`g cut` — the default — or `g push`; any group name starting with `cut` or `push`);
//! - `l a b c` (three vertices, in a `cut` group) cuts towards vertex `c`: the cutting
//!   direction is `c − (a + b)/2`, made perpendicular to the edge; `l a b` cuts along the
//!   tool's +x axis. A longer polyline `l a b c d …` in a `push` group marks each of its
//!   segments.
//!
//! Vertex indices are 1-based (negative: relative to the end), as in OBJ.

use std::path::Path;

use glam::Vec3;

use crate::mesh::SurfaceMesh;
use crate::tool::edge::{ActiveEdge, Behaviour};

/// Why a tool mesh could not be read. Lines are 1-based.
#[derive(Debug, thiserror::Error)]
pub enum ToolMeshError {
    /// The file could not be read.
    #[error("cannot read tool mesh {path}: {cause}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        cause: std::io::Error,
    },
    /// A line could not be parsed.
    #[error("tool mesh line {line}: {what}")]
    Parse {
        /// Line number.
        line: usize,
        /// What is wrong.
        what: String,
    },
    /// No `l` element marks an active edge.
    #[error("tool mesh has no active edge (mark them with `l a b` lines)")]
    NoActiveEdge,
}

/// Reads a tool mesh file (see the module docs).
pub fn read_tool_mesh(path: &Path) -> Result<(SurfaceMesh, Vec<ActiveEdge>), ToolMeshError> {
    let text = std::fs::read_to_string(path).map_err(|cause| ToolMeshError::Io {
        path: path.display().to_string(),
        cause,
    })?;
    parse_tool_obj(&text)
}

/// The 0-based index of the vertex named by token `tok` (`i`, `i/…`; negative:
/// relative to the end) of `n` vertices, on line `line`.
fn index(tok: &str, n: usize, line: usize) -> Result<usize, ToolMeshError> {
    let bad = |what: String| ToolMeshError::Parse { line, what };
    let first = tok.split('/').next().unwrap_or("");
    let i: i64 = first
        .parse()
        .map_err(|_| bad(format!("bad vertex index {tok:?}")))?;
    let idx = if i > 0 { i - 1 } else { n as i64 + i };
    if idx < 0 || idx as usize >= n {
        return Err(bad(format!("vertex index {i} out of range (1..={n})")));
    }
    Ok(idx as usize)
}

/// Parses the text of a tool mesh file (see the module docs).
///
/// # Examples
/// ```
/// use incise_core::tool::{Behaviour, parse_tool_obj};
/// let (mesh, edges) = parse_tool_obj("v 0 0 0\nv 0 0 -1\nv 1 0 -0.5\nf 1 2 3\ng cut\nl 1 2 3\n").unwrap();
/// assert_eq!(mesh.triangles.len(), 1);
/// assert_eq!(edges[0].behaviour, Behaviour::Cut);
/// assert!((edges[0].cut_direction.x - 1.0).abs() < 1e-6);
/// ```
pub fn parse_tool_obj(text: &str) -> Result<(SurfaceMesh, Vec<ActiveEdge>), ToolMeshError> {
    let mut mesh = SurfaceMesh::default();
    let mut edges = Vec::new();
    let mut behaviour = Behaviour::Cut;
    for (ln, raw) in text.lines().enumerate() {
        let raw = raw.split('#').next().unwrap_or("");
        let mut tok = raw.split_whitespace();
        let Some(head) = tok.next() else { continue };
        let l = ObjLine {
            line: ln + 1,
            rest: tok.collect(),
        };
        match head {
            "v" => mesh.positions.push(l.vertex()?),
            "f" => l.face(&mut mesh)?,
            "g" | "o" => l.group(&mut behaviour),
            "l" => l.active_edges(&mesh.positions, behaviour, &mut edges)?,
            _ => {}
        }
    }
    if edges.is_empty() {
        return Err(ToolMeshError::NoActiveEdge);
    }
    Ok((mesh, edges))
}

/// One element line of a tool mesh: its 1-based number and the tokens after its head.
struct ObjLine<'a> {
    line: usize,
    rest: Vec<&'a str>,
}

impl ObjLine<'_> {
    /// A parse error on this line.
    fn bad(&self, what: String) -> ToolMeshError {
        ToolMeshError::Parse {
            line: self.line,
            what,
        }
    }

    /// The 0-based vertex indices of the tokens, `n` vertices read so far.
    fn indices(&self, n: usize) -> Result<Vec<usize>, ToolMeshError> {
        self.rest
            .iter()
            .map(|t| index(t, n, self.line))
            .collect::<Result<Vec<_>, _>>()
    }

    /// `v x y z`: a finite vertex.
    fn vertex(&self) -> Result<Vec3, ToolMeshError> {
        if self.rest.len() < 3 {
            return Err(self.bad("a vertex needs x y z".into()));
        }
        let mut c = [0.0f32; 3];
        for (k, t) in self.rest.iter().take(3).enumerate() {
            c[k] = t.parse().map_err(|_| self.bad(format!("bad coordinate {t:?}")))?;
            if !c[k].is_finite() {
                return Err(self.bad(format!("coordinate {t:?} is not finite")));
            }
        }
        Ok(Vec3::from_array(c))
    }

    /// `f a b c …`: a face, appended to `mesh` as a fan of triangles.
    fn face(&self, mesh: &mut SurfaceMesh) -> Result<(), ToolMeshError> {
        let ids = self.indices(mesh.positions.len())?;
        if ids.len() < 3 {
            return Err(self.bad("a face needs three vertices".into()));
        }
        for k in 1..ids.len() - 1 {
            mesh.triangles
                .push([ids[0] as u32, ids[k] as u32, ids[k + 1] as u32]);
        }
        Ok(())
    }

    /// `g name` / `o name`: the behaviour of the active edges that follow.
    fn group(&self, behaviour: &mut Behaviour) {
        let name = self.rest.first().copied().unwrap_or("").to_ascii_lowercase();
        if name.starts_with("push") {
            *behaviour = Behaviour::Push;
        } else if name.starts_with("cut") || name.is_empty() {
            *behaviour = Behaviour::Cut;
        }
    }

    /// `l a b …`: active edges of the current `behaviour`, appended to `edges`.
    fn active_edges(
        &self,
        p: &[Vec3],
        behaviour: Behaviour,
        edges: &mut Vec<ActiveEdge>,
    ) -> Result<(), ToolMeshError> {
        let ids = self.indices(p.len())?;
        if ids.len() < 2 {
            return Err(self.bad("an active edge needs two vertices".into()));
        }
        if behaviour == Behaviour::Cut {
            edges.push(self.cut_edge(p, &ids)?);
        } else {
            for w in ids.windows(2) {
                edges.push(ActiveEdge {
                    a: p[w[0]],
                    b: p[w[1]],
                    behaviour,
                    cut_direction: Vec3::ZERO,
                });
            }
        }
        Ok(())
    }

    /// `l a b` or `l a b c` in a `cut` group: one cutting edge, towards `c` (or +x),
    /// made perpendicular to the edge.
    fn cut_edge(&self, p: &[Vec3], ids: &[usize]) -> Result<ActiveEdge, ToolMeshError> {
        if ids.len() > 3 {
            return Err(self.bad("a cut edge is `l a b` or `l a b c`".into()));
        }
        let (a, b) = (p[ids[0]], p[ids[1]]);
        let axis = (b - a).normalize_or_zero();
        if axis == Vec3::ZERO {
            return Err(self.bad("an active edge has zero length".into()));
        }
        let want = ids.get(2).map_or(Vec3::X, |&c| p[c] - 0.5 * (a + b));
        let dir = (want - axis * want.dot(axis)).normalize_or_zero();
        if dir == Vec3::ZERO {
            return Err(self.bad("the cutting direction is parallel to the edge".into()));
        }
        Ok(ActiveEdge {
            a,
            b,
            behaviour: Behaviour::Cut,
            cut_direction: dir,
        })
    }
}
