//! Cut records: what the swept surface of an active edge did to one primitive while the
//! tool was in it.
//!
//! Records exist only for primitives in contact (a small map in the cutter, keyed by
//! [`RecordKey`]), never as a column over the whole mesh. Hits come from any source (the
//! brute-force [`crate::cut::scalpel`] loop, or a BVH query) as a slice of [`CutHit`] per
//! step.

use glam::Vec3;

/// One collision hit of an active edge with a triangle during one step.
///
/// Local numbering follows [`crate::mesh::geometry::TRI_EDGES`]: edge `k` runs from
/// vertex `k` to vertex `(k + 1) % 3`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CutHit {
    /// The swept surface (active edge from t−1 to t) crossed local edge `local_edge` of
    /// `triangle` at parameter `t` along it, at fraction `s ∈ [0, 1]` of the step.
    Edge {
        /// Triangle slot.
        triangle: usize,
        /// Local edge 0..=2.
        local_edge: u8,
        /// Parameter along the edge, from vertex `local_edge` towards the next.
        t: f32,
        /// Time within the step (0 at t−1, 1 at t).
        s: f32,
    },
    /// The active edge at time t pierces the face of `triangle` at barycentric `bary`.
    Face {
        /// Triangle slot.
        triangle: usize,
        /// Barycentric coordinates of the pierce point (sum 1).
        bary: [f32; 3],
    },
    /// The swept surface began or ended inside the face of `triangle` at `bary`, at time
    /// `s` of the step, where the active edge at t does not pierce it: where an end node's
    /// path pierced it, or where the active edge at t−1 of an edge that starts cutting
    /// this step pierced it (`s = 0`). A face point at that time that, unlike
    /// [`CutHit::Face`], does not hold the record open (see
    /// [`crate::collision::node_path`]).
    FaceAt {
        /// Triangle slot.
        triangle: usize,
        /// Barycentric coordinates of the point (sum 1).
        bary: [f32; 3],
        /// Time within the step (0 at t−1, 1 at t).
        s: f32,
    },
}

impl From<&crate::collision::node_path::SweepEndPierce> for CutHit {
    /// Where a sweep began or ended inside a triangle, as a cut hit.
    fn from(h: &crate::collision::node_path::SweepEndPierce) -> Self {
        CutHit::FaceAt {
            triangle: h.triangle as usize,
            bary: h.bary,
            s: h.s,
        }
    }
}

impl From<&crate::collision::SweptHit> for CutHit {
    /// A collision hit of a triangle as a cut hit (the local numbering is the same).
    fn from(h: &crate::collision::SweptHit) -> Self {
        match *h {
            crate::collision::SweptHit::Edge {
                primitive,
                local_edge,
                crossing,
            } => CutHit::Edge {
                triangle: primitive as usize,
                local_edge,
                t: crossing.t,
                s: crossing.s,
            },
            crate::collision::SweptHit::Face {
                primitive, pierce, ..
            } => CutHit::Face {
                triangle: primitive as usize,
                bary: pierce.bary,
            },
        }
    }
}

impl CutHit {
    /// The triangle slot the hit concerns.
    pub fn triangle(&self) -> usize {
        match *self {
            CutHit::Edge { triangle, .. }
            | CutHit::Face { triangle, .. }
            | CutHit::FaceAt { triangle, .. } => triangle,
        }
    }
}

/// What a record is kept for: a live triangle, or a temporarily re-meshed original
/// (a crack-tip group, see [`crate::cut::crack_tip`]) whose pieces map their hits back.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RecordKey {
    /// A plain live triangle slot.
    Triangle(usize),
    /// A crack-tip group id.
    Group(u32),
}

impl RecordKey {
    /// The group id, for a group.
    pub(crate) fn group(self) -> Option<u32> {
        match self {
            RecordKey::Group(g) => Some(g),
            RecordKey::Triangle(_) => None,
        }
    }

    /// The triangle slot, for a plain triangle.
    pub(crate) fn triangle(self) -> Option<usize> {
        match self {
            RecordKey::Triangle(s) => Some(s),
            RecordKey::Group(_) => None,
        }
    }
}

/// A crossing of one local edge: parameter along the edge and global time
/// (`step + s`, used to order entry and exit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeCrossing {
    /// Parameter along the local edge.
    pub t: f32,
    /// Global time of the crossing.
    pub time: f64,
}

/// A face point: barycentric coordinates in the (original) triangle, and global time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FacePoint {
    /// Barycentric coordinates.
    pub bary: Vec3,
    /// Global time of the sample.
    pub time: f64,
}

/// The cut record of one primitive in contact.
///
/// Latest values win for edge crossings and the latest face point; the first face point
/// is kept too, because a tool that stabs into a face and leaves through an edge starts
/// its crack at the stab point.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CutRecord {
    /// Latest crossing of each local edge.
    pub edges: [Option<EdgeCrossing>; 3],
    /// First face point.
    pub first_face: Option<FacePoint>,
    /// Latest face point.
    pub latest_face: Option<FacePoint>,
    /// Whether an active edge touched the primitive during the current step.
    pub touched: bool,
    /// Whether the active edge pierced the face at the end of the current step.
    pub pierced: bool,
    /// Sum of the swept-surface normals seen while in the primitive (the averaged swept
    /// plane of the change-of-direction test).
    pub normal_sum: Vec3,
    /// A point of the swept plane: the first sample (current configuration).
    pub plane_point: Option<Vec3>,
    /// Global time the record was opened (orders re-meshes within a step).
    pub opened: f64,
    /// A crack-tip vertex (local 0..=2) the cut is known to continue from, if any.
    pub entry_vertex: Option<u8>,
}

impl CutRecord {
    /// A fresh record opened at global time `opened`.
    pub fn new(opened: f64) -> Self {
        Self {
            opened,
            ..Default::default()
        }
    }

    /// Number of local edges crossed.
    pub fn edges_cut(&self) -> usize {
        self.edges.iter().filter(|e| e.is_some()).count()
    }

    /// Records an edge crossing (latest wins).
    pub fn add_edge(&mut self, edge: usize, t: f32, time: f64) {
        self.edges[edge] = Some(EdgeCrossing { t, time });
        self.touched = true;
    }

    /// Records a face point (first kept, latest wins).
    pub fn add_face(&mut self, bary: Vec3, time: f64) {
        let f = FacePoint { bary, time };
        if self.first_face.is_none() {
            self.first_face = Some(f);
        }
        self.latest_face = Some(f);
        self.touched = true;
        self.pierced = true;
    }

    /// Records a face point where the tool pierces the face ([`Self::add_face`]), and the
    /// swept plane there: `point` (current configuration) if it has none yet, and the
    /// swept-surface `normal` added to the sum, turned to agree with it.
    pub(crate) fn add_pierce(&mut self, bary: Vec3, time: f64, point: Vec3, normal: Vec3) {
        self.add_face(bary, time);
        if self.plane_point.is_none() {
            self.plane_point = Some(point);
        }
        let n = if self.normal_sum.dot(normal) < 0.0 {
            -normal
        } else {
            normal
        };
        self.normal_sum += n.normalize_or_zero();
    }

    /// Records a face point at global `time` where the swept surface began or ended
    /// ([`CutHit::FaceAt`]): first and latest by time, the record not held open.
    pub fn add_face_at(&mut self, bary: Vec3, time: f64) {
        let f = FacePoint { bary, time };
        if self.first_face.is_none_or(|g| time < g.time) {
            self.first_face = Some(f);
        }
        if self.latest_face.is_none_or(|g| time > g.time) {
            self.latest_face = Some(f);
        }
        self.touched = true;
    }
}
