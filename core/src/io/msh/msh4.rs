//! MSH 4.1 (ASCII or binary) through `mshio`: its nodes and element blocks to a mesh.

use std::collections::HashMap;
use std::path::Path;

use glam::Vec3;

use super::element_kind;
use crate::io::MeshData;
use crate::io::cells::Cells;
use crate::io::error::{MeshReadError, MeshReadErrorKind as K};
use crate::io::text::{check_finite, line_of};

/// A file as mshio parses it (`size_t` tags, `int` entity numbers, `double` coordinates).
type MshFile = mshio::MshFile<u64, i32, f64>;

/// Reads an MSH 4.1 file.
pub(super) fn read_msh4(path: &Path, bytes: &[u8]) -> Result<MeshData, MeshReadError> {
    let msh = parse(path, bytes)?;
    let err = |kind| MeshReadError::new(path, None, kind);
    let nodes = msh.data.nodes.ok_or_else(|| {
        err(K::Truncated {
            expected: "a $Nodes section".into(),
        })
    })?;
    let (positions, index) = node_positions(path, &nodes)?;
    let elements = msh.data.elements.ok_or_else(|| err(K::NoElements))?;
    let cells = element_cells(path, &elements, &index)?;
    cells.finish(path, positions)
}

/// Parses with mshio, containing its panics.
fn parse(path: &Path, bytes: &[u8]) -> Result<MshFile, MeshReadError> {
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
    match parsed {
        Ok(Ok(m)) => Ok(m),
        Ok(Err((offset, message))) => Err(parse_error(path, bytes, offset, message)),
        Err(_) => Err(MeshReadError::new(
            path,
            None,
            K::Crate {
                crate_name: "mshio",
                message: "the parser panicked on malformed input".into(),
            },
        )),
    }
}

/// mshio's error at byte `offset`: at its line in a text file, at the byte in a binary one.
fn parse_error(path: &Path, bytes: &[u8], offset: usize, message: String) -> MeshReadError {
    let line = bytes
        .contains(&0)
        .then_some(())
        .map_or(Some(line_of(bytes, offset)), |_| None);
    MeshReadError::new(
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
    )
}

/// The tags of a node block's nodes: its own map, or consecutive from `running`.
fn block_tags(block: &mshio::NodeBlock<u64, i32, f64>, running: &mut u64) -> Vec<u64> {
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
                *t = *running;
                *running += 1;
            }
        }
    }
    tags
}

/// The nodes in file order (checked finite and counted) and the index of each tag.
fn node_positions(
    path: &Path,
    nodes: &mshio::Nodes<u64, i32, f64>,
) -> Result<(Vec<Vec3>, HashMap<u64, u32>), MeshReadError> {
    let mut positions = Vec::new();
    let mut tag_of_node: Vec<u64> = Vec::new();
    let mut running = nodes.min_node_tag;
    for block in &nodes.node_blocks {
        let tags = block_tags(block, &mut running);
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
        return Err(MeshReadError::new(
            path,
            None,
            K::CountMismatch {
                what: "nodes",
                declared: nodes.num_nodes,
                found: positions.len() as u64,
            },
        ));
    }
    let index = tag_of_node
        .iter()
        .enumerate()
        .map(|(i, &t)| (t, i as u32))
        .collect();
    Ok((positions, index))
}

/// The elements of all blocks under the element policy, their node tags resolved.
fn element_cells(
    path: &Path,
    elements: &mshio::Elements<u64, i32>,
    index: &HashMap<u64, u32>,
) -> Result<Cells, MeshReadError> {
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
                        .ok_or_else(|| MeshReadError::new(path, None, K::UnknownNodeTag { element, tag }))?,
                );
            }
            cells.push(path, None, element, dim, kind, &ids)?;
            element += 1;
        }
    }
    Ok(cells)
}
