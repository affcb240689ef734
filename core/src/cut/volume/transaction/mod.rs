//! The object update of one volume cutter step, as one transaction: every re-mesh of the
//! step is planned on an overlay of the tet set (edge bisections of every tet of each
//! split edge's ring, cut faces, node duplications, springs, masses), the plan is
//! validated, then applied at once; a rejected plan leaves the object and the cutter
//! state exactly as before.
//!
//! # The split rule
//! Each cut edge is split by bisecting every live tet that holds it (`(a,b,c,d)` →
//! `(m,b,c,d)`, `(a,m,c,d)`), edges taken in decreasing `(max id, min id)` order. A tet
//! halved this way is always positive, its halves cover it exactly, and neighbours are
//! split together, so the mesh stays conforming with no Steiner point and no
//! intersection test. On a face with two split edges this order puts the quad's
//! diagonal through its smallest-id corner (Dompierre et al.'s rule), from global ids
//! only, so both tets sharing the face agree.

mod apply;
mod cone;
mod finish;
mod overlay;
mod remesh;
mod split;

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};

use glam::Vec3;

use crate::cut::volume::record::{VolumeCutState, VolumeKey};
use crate::cut::volume::tet_cases::PartialKind;
use crate::mesh::elements::ElementFlags;
use crate::mesh::geometry::TET_EDGES;
use crate::mesh::object::DeformableObject;
use crate::mesh::topology::BoundaryChange;

/// Why a volume step's re-meshes were not applied; the object is unchanged.
#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum VolumeCutError {
    /// The object has no tets.
    #[error("the object is not a volume")]
    NotAVolume,
    /// A planned tet is degenerate, inverted or repeats a node.
    #[error("{key:?}: planned tet {nodes:?} is degenerate (rest volume {volume:e})")]
    DegenerateTet {
        /// The record being re-meshed (or the last one) when it was found.
        key: VolumeKey,
        /// The tet's nodes.
        nodes: [u32; 4],
        /// Its rest volume.
        volume: f64,
    },
    /// The masses could not be redistributed (zero or non-finite volume).
    #[error("mass redistribution failed (zero or non-finite dual volume)")]
    Mass,
    /// A failure injected by a unit test, after planning and before applying (only in
    /// core's own test build: a user of the crate never sees it).
    #[cfg(test)]
    #[error("injected failure")]
    Injected,
}

/// A tet of the plan: an existing slot or an inserted one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum TetRef {
    Slot(usize),
    New(usize),
}

#[derive(Clone, Copy, Debug)]
enum Source {
    Lerp {
        a: u32,
        b: u32,
        t: f32,
    },
    Copy(u32),
    /// A weighted combination of up to four nodes (weights summing to 1; unused ones 0):
    /// face nodes (of the sub-triangle they split) and cone centres (of the corners).
    Combo {
        n: [u32; 4],
        w: [f32; 4],
    },
}

#[derive(Clone, Copy, Debug)]
struct NewNode {
    source: Source,
    rest: Vec3,
}

#[derive(Clone, Debug)]
struct NewTet {
    nodes: [u32; 4],
    flags: ElementFlags,
    group: Option<u32>,
    alive: bool,
}

/// What one applied step changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VolumeRemeshOutcome {
    /// Tet slots removed.
    pub removed_tets: Vec<usize>,
    /// Tet slots inserted (a slot may also be in `removed_tets`, reused).
    pub inserted_tets: Vec<usize>,
    /// Nodes created.
    pub nodes_created: usize,
    /// Nodes duplicated where the cut opened.
    pub nodes_duplicated: usize,
    /// Original tets re-meshed permanently (complete cases).
    pub tets_cut: usize,
    /// Permanent tets those re-meshes left.
    pub tets_created: usize,
    /// Temporary pieces created (the rings of split edges).
    pub temporary_created: usize,
    /// Record transfers: a plain tet slot whose record now belongs to a group.
    pub transfers: Vec<(usize, u32)>,
    /// Boundary triangles removed and inserted by the local patch; `None` when the
    /// boundary was re-derived whole (every triangle slot may have changed).
    pub boundary: Option<BoundaryChange>,
}

/// A group as planned: corners and pieces; `None` once dissolved.
type PlannedGroup = Option<([u32; 4], Vec<TetRef>)>;

/// The plan of one step: an overlay of the object's tets.
pub(crate) struct VolumePlan<'a> {
    obj: &'a DeformableObject,
    pub(crate) state: VolumeCutState,
    base: u32,
    new_nodes: Vec<NewNode>,
    removed: HashSet<usize>,
    removed_order: Vec<usize>,
    new_tets: Vec<NewTet>,
    new_by_node: HashMap<u32, Vec<usize>>,
    /// Groups as planned: id → (corners, pieces); `None` = dissolved.
    groups: HashMap<u32, PlannedGroup>,
    transfers: HashMap<usize, u32>,
    candidates: BTreeSet<u32>,
    tets_cut: usize,
    tets_created: usize,
    temporary_created: usize,
    snap: f32,
    snap_to_vertex: bool,
    last_key: VolumeKey,
    /// Cone re-meshes that fell back (loop not on the faces, or a sliver).
    pub(crate) cone_fallbacks: usize,
    /// Partial cones opened by the blade boundary's face points (`remesh_with_ends`).
    pub(crate) end_openings: usize,
    /// Face points snapped onto a sub-triangle edge or node (`snap_face_point`).
    pub(crate) snapped_face_points: usize,
    /// Whether face points near a sub-triangle edge snap onto it (else: no face node).
    pub(crate) snap_face_points: bool,
    /// Partial re-meshes by family, number of face points and outcome.
    pub(crate) partial_outcomes: BTreeMap<(PartialKind, u8, PartialOpening), usize>,
    /// Test hook: cone only partial tets with two face points (the rule before).
    #[cfg(test)]
    pub(crate) two_face_points_only: bool,
}

/// What the re-mesh of a partial tet (the crack front ends inside it) did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PartialOpening {
    /// Re-meshed as a cone: the cut opens up to the front inside the tet.
    Opened,
    /// The recorded points span no part of the cut inside the tet (one edge node and at
    /// most one face point, or two edge nodes and no face point: all on one face): the
    /// cut edges are split, nothing opens.
    NothingToOpen,
    /// A cone was possible in principle but fell back to the edge splits (the points do
    /// not form one path along the faces, or a cone tet would be flat).
    FellBack,
}

const TEMP_FLAGS: ElementFlags = ElementFlags::TEMPORARY.union(ElementFlags::CUT_CREATED);

impl<'a> VolumePlan<'a> {
    /// An empty plan over `obj` (a volume) with a copy of the cutter state. A crossing
    /// within `snap` (a fraction of the edge) of an edge end snaps to that vertex when
    /// `snap_to_vertex`, else is clamped `snap` away from it (never below [`MIN_T`]).
    pub(crate) fn new(
        obj: &'a DeformableObject,
        state: &VolumeCutState,
        snap: f32,
        snap_to_vertex: bool,
    ) -> Self {
        Self {
            obj,
            state: state.clone(),
            base: obj.nodes().len() as u32,
            new_nodes: Vec::new(),
            removed: HashSet::new(),
            removed_order: Vec::new(),
            new_tets: Vec::new(),
            new_by_node: HashMap::new(),
            groups: HashMap::new(),
            transfers: HashMap::new(),
            candidates: BTreeSet::new(),
            tets_cut: 0,
            tets_created: 0,
            temporary_created: 0,
            snap: snap.clamp(MIN_T, 0.45),
            snap_to_vertex: snap_to_vertex && snap > MIN_T,
            last_key: VolumeKey::Tet(0),
            cone_fallbacks: 0,
            end_openings: 0,
            snapped_face_points: 0,
            snap_face_points: false,
            partial_outcomes: BTreeMap::new(),
            #[cfg(test)]
            two_face_points_only: false,
        }
    }
}

/// A face point whose barycentric coordinate in the sub-triangle holding it is below this
/// (it lies close to one of the sub-triangle's edges) makes no face node: splitting there
/// would make a sliver triangle and flat tets on both sides of the face (0.0156° on the
/// 25k liver's deep cut with a 1e−4 margin; 0.484° with this rule, measured in
/// `docs/bench/history/volume.md`, "The worst created tet since the cone re-mesh"). The
/// cone re-mesh falls back to edge splits in that tet, so the opening stops at the tet
/// before it until the blade moves on. Clamping the point off the edge instead was
/// measured and rejected: it moves the cut off the blade. 0.05.
pub const FACE_NODE_MIN_BARY: f32 = 0.05;

/// Smallest crossing parameter kept off a vertex, so no split makes a sliver that f32
/// rest positions cannot hold: 1e-3.
pub const MIN_T: f32 = 1e-3;

/// A validated plan.
pub(crate) struct ReadyPlan {
    state: VolumeCutState,
    base: u32,
    new_nodes: Vec<NewNode>,
    removed: Vec<usize>,
    new_tets: Vec<NewTet>,
    groups: HashMap<u32, PlannedGroup>,
    springs_remove: Vec<usize>,
    springs_add: Vec<([u32; 2], f32)>,
    masses: Vec<(u32, f32)>,
    candidates: Vec<u32>,
    duplicated: usize,
    tets_cut: usize,
    tets_created: usize,
    temporary_created: usize,
    transfers: Vec<(usize, u32)>,
}

pub(crate) fn sorted2(a: u32, b: u32) -> [u32; 2] {
    if a < b { [a, b] } else { [b, a] }
}

pub(crate) fn sorted3(mut t: [u32; 3]) -> [u32; 3] {
    t.sort_unstable();
    t
}

/// Whether a tet at rest positions `p` of rest `volume` is degenerate: a NaN volume, or
/// at most `rel` times its longest edge cubed.
pub(super) fn is_flat(volume: f64, p: &[Vec3; 4], rel: f64) -> bool {
    let l = TET_EDGES
        .iter()
        .map(|e| (p[e[0]] - p[e[1]]).length() as f64)
        .fold(0.0, f64::max);
    volume.is_nan() || volume <= rel * l * l * l
}
