//! Errors of mesh reading and writing: every one names the file, and where it can the
//! line (text formats) or the element, and the problem.

use std::fmt;
use std::path::{Path, PathBuf};

use thiserror::Error;

/// Why a mesh file could not be read.
///
/// `Display` gives `path:line: problem` (or `path: problem` when no line applies).
#[derive(Debug, Error)]
pub struct MeshReadError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line of a text format, when the problem has one.
    pub line: Option<usize>,
    /// What is wrong.
    pub kind: MeshReadErrorKind,
}

impl fmt::Display for MeshReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: {}", self.path.display(), l, self.kind),
            None => write!(f, "{}: {}", self.path.display(), self.kind),
        }
    }
}

impl MeshReadError {
    /// An error at `line` (if any) of `path`.
    pub fn new(path: &Path, line: Option<usize>, kind: MeshReadErrorKind) -> Self {
        Self {
            path: path.to_path_buf(),
            line,
            kind,
        }
    }
}

/// The problems a mesh file can have. Element and node numbers are 0-based positions in
/// the file's element / node list unless the variant says otherwise.
#[derive(Debug, Error)]
pub enum MeshReadErrorKind {
    /// The file could not be opened or read.
    #[error("cannot read the file: {0}")]
    Io(#[from] std::io::Error),
    /// The extension names no supported format.
    #[error("unknown mesh format (extension {extension:?}); supported: {supported}")]
    UnknownFormat {
        /// The extension found.
        extension: String,
        /// The supported extensions.
        supported: &'static str,
    },
    /// The file is empty (or holds only whitespace and comments).
    #[error("the file is empty")]
    Empty,
    /// A text format holds bytes that are not UTF-8 (binary garbage).
    #[error("not a text file: invalid UTF-8 at byte {offset}")]
    NotText {
        /// Byte offset of the first invalid byte.
        offset: usize,
    },
    /// A token or line could not be parsed.
    #[error("{what}")]
    Syntax {
        /// What was expected or found.
        what: String,
    },
    /// The file ended before the data it declares.
    #[error("unexpected end of file: expected {expected}")]
    Truncated {
        /// What was still expected.
        expected: String,
    },
    /// A declared count does not match the data.
    #[error("{what}: {declared} declared, {found} found")]
    CountMismatch {
        /// What is counted.
        what: &'static str,
        /// The count the file declares.
        declared: u64,
        /// The count present.
        found: u64,
    },
    /// A declared count is larger than the file could hold (nothing is allocated for it).
    #[error("{what}: {declared} declared, but a file of {file_bytes} bytes can hold at most {max}")]
    CountTooLarge {
        /// What is counted.
        what: &'static str,
        /// The count the file declares.
        declared: u64,
        /// Upper bound from the file size.
        max: u64,
        /// File size.
        file_bytes: u64,
    },
    /// An element references a node that does not exist.
    #[error("element {element}: node index {index} out of range ({node_count} nodes, {base}-based)")]
    IndexOutOfRange {
        /// The element.
        element: usize,
        /// The index as written in the file.
        index: i64,
        /// Number of nodes.
        node_count: usize,
        /// Index base of the format (0 or 1).
        base: u8,
    },
    /// A 1-based format holds index 0 or a negative index that does not resolve.
    #[error("element {element}: index {index} is invalid in a 1-based format")]
    BadOneBasedIndex {
        /// The element.
        element: usize,
        /// The index as written.
        index: i64,
    },
    /// A node references a tag that is not defined.
    #[error("element {element}: node tag {tag} is not defined")]
    UnknownNodeTag {
        /// The element.
        element: usize,
        /// The tag.
        tag: u64,
    },
    /// A coordinate is NaN or infinite.
    #[error("node {node}: coordinate {axis} is not finite ({value})")]
    NonFinite {
        /// The node.
        node: usize,
        /// x, y, z, u or v.
        axis: char,
        /// The value.
        value: f64,
    },
    /// Elements of a kind that cannot be mixed with the others (e.g. hexahedra beside
    /// tetrahedra).
    #[error("element {element}: {found} mixed with {expected}; only one cell kind per mesh is supported")]
    MixedElementTypes {
        /// The element.
        element: usize,
        /// The kind found.
        found: String,
        /// The kind of the mesh.
        expected: String,
    },
    /// An element type that is not supported at all.
    #[error("element {element}: unsupported element type {found}")]
    UnsupportedElement {
        /// The element.
        element: usize,
        /// The type.
        found: String,
    },
    /// The file holds no triangles and no tetrahedra.
    #[error("no triangles or tetrahedra found")]
    NoElements,
    /// An element uses a node twice.
    #[error("element {element}: node {node} is repeated")]
    RepeatedNode {
        /// The element.
        element: usize,
        /// The repeated node (0-based).
        node: u32,
    },
    /// A triangle of zero area or a tetrahedron of zero volume ([`super::read_mesh_strict`]).
    #[error("element {element}: degenerate (measure {measure:e})")]
    Degenerate {
        /// The element.
        element: usize,
        /// Its area or signed volume.
        measure: f64,
    },
    /// A tetrahedron with negative volume ([`super::read_mesh_strict`]).
    #[error("tetrahedron {element}: inverted (volume {volume:e})")]
    Inverted {
        /// The element.
        element: usize,
        /// Its signed volume.
        volume: f64,
    },
    /// The format is recognised but this variant of it is not supported.
    #[error("unsupported: {what}")]
    Unsupported {
        /// What.
        what: String,
    },
    /// A parser crate failed (its message), or panicked on malformed input.
    #[error("{crate_name}: {message}")]
    Crate {
        /// The crate.
        crate_name: &'static str,
        /// Its message.
        message: String,
    },
}

/// Why a mesh could not be written.
#[derive(Debug, Error)]
pub enum MeshWriteError {
    /// The file could not be created or written.
    #[error("{path}: cannot write: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The extension names no writable format.
    #[error("{path}: cannot write format {extension:?}; writable: {supported}")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// The extension.
        extension: String,
        /// The writable extensions.
        supported: &'static str,
    },
    /// The format cannot hold this kind of mesh (e.g. tetrahedra to STL).
    #[error("{path}: {what}")]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What cannot be written.
        what: String,
    },
    /// A writer crate failed.
    #[error("{path}: {crate_name}: {message}")]
    Crate {
        /// The file.
        path: PathBuf,
        /// The crate.
        crate_name: &'static str,
        /// Its message.
        message: String,
    },
}

impl MeshWriteError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
