//! The data of one re-mesh: the plan the planner produces and the transaction applies
//! (new nodes, triangles to remove, insert and relabel, springs, masses, crack-tip
//! groups), the cutter state both read, and why a plan is rejected.

use std::collections::{BTreeMap, HashMap, HashSet};

use glam::Vec3;
use thiserror::Error;

use crate::cut::crack_tip::{RestIndex, TempGroup};
use crate::cut::record::RecordKey;
use crate::cut::triangle_cases::TriangleCase;
use crate::mesh::elements::ElementFlags;
use crate::mesh::nodes::NodeFlags;
use crate::mesh::springs::SpringMaterial;

/// Why a re-mesh was not applied; the object is unchanged.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum CutError {
    /// The record's primitive no longer exists.
    #[error("{key:?}: the primitive no longer exists")]
    MissingPrimitive {
        /// The primitive.
        key: RecordKey,
    },
    /// The case table gives no re-mesh for this record.
    #[error("{key:?}: case {case:?} has no re-mesh")]
    NotARemesh {
        /// The primitive.
        key: RecordKey,
        /// The case.
        case: TriangleCase,
    },
    /// The polygon around the cut could not be triangulated with positive areas.
    #[error("{key:?}: no positive-area triangulation of the {what}")]
    Triangulation {
        /// The primitive.
        key: RecordKey,
        /// Which polygon.
        what: &'static str,
    },
    /// A planned triangle is degenerate or repeats a node.
    #[error("{key:?}: planned triangle {nodes:?} is degenerate (rest area {area:e})")]
    DegenerateTriangle {
        /// The primitive.
        key: RecordKey,
        /// The triangle's nodes.
        nodes: [u32; 3],
        /// Its rest area.
        area: f64,
    },
    /// The mesh around the primitive is not a manifold the cut can handle.
    #[error("{key:?}: {why}")]
    Topology {
        /// The primitive.
        key: RecordKey,
        /// What is wrong.
        why: &'static str,
    },
    /// The masses could not be redistributed (zero or non-finite area).
    #[error("{key:?}: mass redistribution failed (zero or non-finite area)")]
    Mass {
        /// The primitive.
        key: RecordKey,
    },
    /// A failure injected by a unit test, after planning and before applying (only in
    /// core's own test build: a user of the crate never sees it).
    #[cfg(test)]
    #[error("{key:?}: injected failure")]
    Injected {
        /// The primitive.
        key: RecordKey,
    },
}

/// State of a surface cutter that outlives one re-mesh: crack-tip groups, the map from
/// pieces to groups, and the cut edges not yet opened.
#[derive(Clone, Debug, Default)]
pub struct CutState {
    /// Crack-tip groups by id.
    pub groups: HashMap<u32, TempGroup>,
    /// Piece slot → group id.
    pub piece_group: HashMap<usize, u32>,
    /// Cut segments (sorted node pairs); an edge in this set never joins the two sides
    /// of a node's fan when duplications are decided.
    pub cut_edges: HashSet<[u32; 2]>,
    /// Next group id.
    pub next_group: u32,
    /// Nodes by rest position (the other lip of an opened cut, `crack_tip::twin_lip`).
    pub rest_index: RestIndex,
    /// Smallest mass a re-mesh gives a node where its total allows
    /// ([`crate::cut::mass::MIN_NODE_MASS_FRACTION`] of the object's mean node mass at its
    /// first re-mesh); `None` before it.
    pub mass_floor: Option<f64>,
}

impl CutState {
    /// The record key of the primitive a triangle slot belongs to.
    pub fn key_of_slot(&self, slot: usize) -> RecordKey {
        match self.piece_group.get(&slot) {
            Some(&g) => RecordKey::Group(g),
            None => RecordKey::Triangle(slot),
        }
    }
}

/// How a planned node gets its fields.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum NewSource {
    /// Barycentric interpolation of three existing corner nodes.
    Interp { corners: [u32; 3], bary: Vec3 },
    /// A copy (duplicate) of another node, existing or planned earlier.
    Copy(u32),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct NewNode {
    pub(crate) source: NewSource,
    pub(crate) flags: NodeFlags,
}

/// A triangle of the plan: an existing slot or an inserted one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum TriRef {
    Slot(usize),
    Inserted(usize),
}

#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PlannedGroup {
    /// The group this one replaces (its pieces are removed), if any.
    pub(crate) replaces: Option<u32>,
    /// The plain triangle it is made from, if any (its record moves to the group).
    pub(crate) from_slot: Option<usize>,
    /// (index into `inserted`, corner barys, on-edge).
    pub(crate) pieces: Vec<(usize, [Vec3; 3], [Option<u8>; 3])>,
    pub(crate) original_flags: ElementFlags,
}

/// The planned update of one re-mesh.
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    pub(crate) base: u32,
    pub(crate) new_nodes: Vec<NewNode>,
    pub(crate) removed: Vec<usize>,
    pub(crate) inserted: Vec<([u32; 3], ElementFlags)>,
    pub(crate) modified: BTreeMap<usize, [u32; 3]>,
    pub(crate) groups: Vec<PlannedGroup>,
    pub(crate) main_group: Option<u32>,
    pub(crate) cut_add: Vec<[u32; 2]>,
    pub(crate) cut_remove: Vec<[u32; 2]>,
    pub(crate) springs_remove: Vec<usize>,
    pub(crate) springs_reattach: Vec<(usize, [u32; 2])>,
    pub(crate) springs_add: Vec<([u32; 2], f32, SpringMaterial)>,
    pub(crate) masses: Vec<(u32, f32)>,
    pub(crate) flags_on: Vec<(u32, NodeFlags)>,
    pub(crate) flags_off: Vec<(u32, NodeFlags)>,
    /// Permanent triangles inserted (the cut primitive's replacement).
    pub(crate) permanent_created: usize,
    /// Temporary pieces inserted (neighbours around crack tips).
    pub(crate) temporary_created: usize,
    /// The face node of a partial re-mesh.
    pub(crate) tip_node: Option<u32>,
}

impl Plan {
    /// An empty plan for an object of `base` nodes that removes the original's slots
    /// `removed` (and its group `main_group`, if it is one).
    pub(crate) fn new(base: u32, removed: Vec<usize>, main_group: Option<u32>) -> Self {
        Self {
            base,
            new_nodes: Vec::new(),
            removed,
            inserted: Vec::new(),
            modified: BTreeMap::new(),
            groups: Vec::new(),
            main_group,
            cut_add: Vec::new(),
            cut_remove: Vec::new(),
            springs_remove: Vec::new(),
            springs_reattach: Vec::new(),
            springs_add: Vec::new(),
            masses: Vec::new(),
            flags_on: Vec::new(),
            flags_off: Vec::new(),
            permanent_created: 0,
            temporary_created: 0,
            tip_node: None,
        }
    }
}
