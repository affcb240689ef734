//! The planner of one re-mesh: from a record's case to a validated [`Plan`], without
//! touching anything. Its stages: path points become nodes, the original is triangulated
//! along the path, the neighbours across new edge points are re-meshed around their crack
//! tips ([`crate::cut::neighbours`]), the path's nodes are duplicated where the cut
//! separates their fan, then springs and masses are planned and the whole plan checked.

use glam::Vec3;

use crate::cut::crack_tip::Tip;
use crate::cut::mass::plan_masses;
use crate::cut::neighbours::plan_neighbours;
use crate::cut::plan_types::{CutError, CutState, NewSource, Plan};
use crate::cut::record::RecordKey;
use crate::cut::springs::{Split, plan_springs};
use crate::cut::triangle_cases::{PathPoint, TriangleCase};
use crate::cut::triangulate::{TriangleFrame, cross2};
use crate::cut::workspace::{PlanWorkspace, PolyVert, TIP_SNAP, boundary_loop, fan_components, resolve};
use crate::mesh::elements::ElementFlags;
use crate::mesh::nodes::NodeFlags;
use crate::mesh::object::DeformableObject;

/// Edge parameter within which a new edge point is the edge's end vertex: a point closer
/// would leave a sliver in the triangle across, which the crack-tip re-mesh cannot
/// triangulate (seen with the oblique loop on the polyp).
const VERTEX_SNAP: f32 = 0.01;

/// The vertex a path point is, after [`VERTEX_SNAP`].
pub(crate) fn snapped_vertex(p: PathPoint) -> Option<u8> {
    match p {
        PathPoint::Vertex(v) => Some(v),
        PathPoint::Edge { edge, t } if t < VERTEX_SNAP => Some(edge),
        PathPoint::Edge { edge, t } if t > 1.0 - VERTEX_SNAP => Some((edge + 1) % 3),
        PathPoint::Edge { .. } => None,
    }
}

/// Plans the re-mesh of `key` for `case`, without touching anything.
pub(crate) fn plan_remesh(
    obj: &DeformableObject,
    state: &CutState,
    key: RecordKey,
    case: TriangleCase,
) -> Result<Plan, CutError> {
    let orig = resolve(obj, state, key)?;
    let plan = Plan::new(obj.nodes().len() as u32, orig.removed.clone(), key.group());
    let mut pl = PlanWorkspace::new(obj, state, plan);
    let rest = obj.nodes().rest_positions();
    let frame = TriangleFrame::new(orig.corners.map(|c| rest[c as usize])).ok_or(CutError::Topology {
        key,
        why: "the original triangle is degenerate at rest",
    })?;

    // 1. Path points → nodes; new edge points join the boundary loop.
    let mut points = BoundaryPoints {
        corners: orig.corners,
        tips: orig.tips.clone(),
        new_edge_points: Vec::new(),
    };
    let shape = plan_shape(&mut pl, &mut points, key, case)?;
    let outline = Outline {
        key,
        frame,
        lp: boundary_loop(orig.corners, &points.tips),
    };

    // 2. Triangulate the original along the path.
    let out_tris = outline.triangulate_along(&mut pl, &shape)?;
    push_permanent(&mut pl, orig.flags, out_tris);

    // 3. Neighbours across new edge points: re-mesh them temporarily to contain them.
    plan_neighbours(&mut pl, key, &outline.lp, &points.new_edge_points)?;

    // 4. Duplicate the path's boundary nodes where the cut separates their fan.
    let splits = duplicate_path_nodes(&mut pl, &shape.path_nodes());

    // 5. Springs.
    plan_springs(&mut pl, &splits);

    // 6. Masses.
    plan_masses(&mut pl, key)?;

    // 7. Validate.
    validate(&pl, key)?;
    Ok(pl.plan)
}

/// The cut through the original, as the nodes along it.
enum Shape {
    /// Through the triangle, boundary to boundary (with a mid node if asked).
    Complete { path: Vec<u32> },
    /// From the boundary to a face node, where the cut stops (a crack tip).
    Partial { boundary: u32, face: u32 },
    /// Along an existing edge: nothing is re-meshed.
    AlongEdge { path: Vec<u32> },
}

impl Shape {
    /// The nodes of the path, in order.
    fn path_nodes(&self) -> Vec<u32> {
        match self {
            Shape::Complete { path } | Shape::AlongEdge { path } => path.clone(),
            Shape::Partial { boundary, face } => vec![*boundary, *face],
        }
    }
}

/// The points on the original's boundary as the path places them: the tips it had, and
/// the new edge points among them (which the neighbours across must then contain).
struct BoundaryPoints {
    corners: [u32; 3],
    tips: Vec<Tip>,
    new_edge_points: Vec<Tip>,
}

impl BoundaryPoints {
    /// The node of boundary path point `p`: a corner (after [`VERTEX_SNAP`]), an existing
    /// tip within [`TIP_SNAP`] on its edge, or a new edge point.
    fn node(&mut self, pl: &mut PlanWorkspace<'_>, p: PathPoint) -> u32 {
        match p {
            PathPoint::Vertex(v) => self.corners[v as usize],
            PathPoint::Edge { .. } if let Some(v) = snapped_vertex(p) => self.corners[v as usize],
            PathPoint::Edge { edge, t } => {
                let near = self
                    .tips
                    .iter()
                    .filter(|q| q.edge == edge)
                    .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()));
                if let Some(q) = near
                    && (q.t - t).abs() < TIP_SNAP
                {
                    return q.node;
                }
                let node = pl.new_node(interp(self.corners, p.bary()), NodeFlags::CUT_CREATED);
                let tip = Tip { edge, t, node };
                self.tips.push(tip);
                self.new_edge_points.push(tip);
                node
            }
        }
    }
}

/// A node interpolated in the original with corners `corners`.
fn interp(corners: [u32; 3], bary: Vec3) -> NewSource {
    NewSource::Interp { corners, bary }
}

/// Stage 1: the path of `case` as nodes (boundary points through [`BoundaryPoints`],
/// mid and face nodes new).
fn plan_shape(
    pl: &mut PlanWorkspace<'_>,
    points: &mut BoundaryPoints,
    key: RecordKey,
    case: TriangleCase,
) -> Result<Shape, CutError> {
    let corners = points.corners;
    match case {
        TriangleCase::AlongEdge { edge } => {
            let (u, v) = (corners[edge as usize], corners[(edge as usize + 1) % 3]);
            if pl.obj.topology().edge_id(u, v).is_none() {
                return Err(CutError::NotARemesh { key, case });
            }
            // Nothing is re-meshed: the edge joins the cut and its ends may open.
            pl.plan.removed.clear();
            Ok(Shape::AlongEdge { path: vec![u, v] })
        }
        TriangleCase::Complete { entry, exit, mid } => {
            let a = points.node(pl, entry);
            let b = points.node(pl, exit);
            let mut path = vec![a];
            if let Some(m) = mid {
                path.push(pl.new_node(interp(corners, m), NodeFlags::CUT_CREATED));
            }
            path.push(b);
            Ok(Shape::Complete { path })
        }
        TriangleCase::Partial { boundary, face, .. } => {
            let b = points.node(pl, boundary);
            let f = pl.new_node(interp(corners, face), NodeFlags::CUT_CREATED);
            pl.plan.tip_node = Some(f);
            Ok(Shape::Partial { boundary: b, face: f })
        }
        _ => Err(CutError::NotARemesh { key, case }),
    }
}

/// The original as stage 2 triangulates it: its key, rest frame and boundary loop
/// (corners and edge points, counter-clockwise).
struct Outline {
    key: RecordKey,
    frame: TriangleFrame,
    lp: Vec<PolyVert>,
}

impl Outline {
    /// Stage 2: the triangles replacing the original along `shape` (none along an
    /// edge); the path's edges join the cut.
    fn triangulate_along(
        &self,
        pl: &mut PlanWorkspace<'_>,
        shape: &Shape,
    ) -> Result<Vec<[u32; 3]>, CutError> {
        match shape {
            Shape::Complete { path } => self.cut_sides(pl, path),
            Shape::Partial { boundary, face } => self.fan_around_face(pl, *boundary, *face),
            Shape::AlongEdge { path } => {
                pl.add_cut_edge(path[0], path[1]);
                Ok(Vec::new())
            }
        }
    }

    /// A complete cut: each side of `path` (boundary loop one way, then the path's
    /// interior back) triangulated.
    fn cut_sides(&self, pl: &mut PlanWorkspace<'_>, path: &[u32]) -> Result<Vec<[u32; 3]>, CutError> {
        let (ia, ib) = self.path_ends(path[0], *path.last().unwrap())?;
        let interior: Vec<PolyVert> = path[1..path.len() - 1]
            .iter()
            .map(|&n| PolyVert {
                bary: planned_bary(pl, n),
                node: n,
            })
            .collect();
        let mut out_tris: Vec<[u32; 3]> = Vec::new();
        for (from, to, fwd) in [(ia, ib, false), (ib, ia, true)] {
            let poly = self.side_polygon(from, to, &interior, fwd);
            if poly.len() < 3 {
                // The cut runs along this part of the boundary: nothing on this side.
                continue;
            }
            out_tris.extend(pl.triangulate(self.key, &self.frame, &poly, "cut sides")?);
        }
        for w in path.windows(2) {
            pl.add_cut_edge(w[0], w[1]);
        }
        Ok(out_tris)
    }

    /// The positions on the boundary loop of a complete cut's ends `a` and `b`.
    fn path_ends(&self, a: u32, b: u32) -> Result<(usize, usize), CutError> {
        let key = self.key;
        let ia = self.lp.iter().position(|v| v.node == a);
        let ib = self.lp.iter().position(|v| v.node == b);
        let (Some(ia), Some(ib)) = (ia, ib) else {
            return Err(CutError::Topology {
                key,
                why: "a cut end is not on the boundary loop",
            });
        };
        if ia == ib {
            return Err(CutError::Topology {
                key,
                why: "the cut enters and leaves at one point",
            });
        }
        Ok((ia, ib))
    }

    /// One side of a complete cut: the boundary loop from `from` to `to`, then the path's
    /// `interior` nodes back (reversed unless `fwd`).
    fn side_polygon(&self, from: usize, to: usize, interior: &[PolyVert], fwd: bool) -> Vec<PolyVert> {
        let (lp, m) = (&self.lp, self.lp.len());
        let mut poly = Vec::new();
        let mut i = from;
        loop {
            poly.push(lp[i]);
            if i == to {
                break;
            }
            i = (i + 1) % m;
        }
        if fwd {
            poly.extend(interior.iter().copied());
        } else {
            poly.extend(interior.iter().rev().copied());
        }
        poly
    }

    /// A partial cut: a fan from the face node `face` to every boundary edge, each of
    /// positive area.
    fn fan_around_face(
        &self,
        pl: &mut PlanWorkspace<'_>,
        boundary: u32,
        face: u32,
    ) -> Result<Vec<[u32; 3]>, CutError> {
        let (lp, frame) = (&self.lp, &self.frame);
        let f2 = frame.local(planned_bary(pl, face));
        let m = lp.len();
        let mut out_tris: Vec<[u32; 3]> = Vec::new();
        for i in 0..m {
            let (u, v) = (lp[i], lp[(i + 1) % m]);
            if cross2(f2, frame.local(u.bary), frame.local(v.bary)) <= 0.0 {
                return Err(CutError::Triangulation {
                    key: self.key,
                    what: "fan around the face point",
                });
            }
            out_tris.push([face, u.node, v.node]);
        }
        pl.add_cut_edge(boundary, face);
        Ok(out_tris)
    }
}

/// The barycentric coordinates (in the original) of planned node `n` (zero for a copy).
fn planned_bary(pl: &PlanWorkspace<'_>, n: u32) -> Vec3 {
    match pl.plan.new_nodes[(n - pl.plan.base) as usize].source {
        NewSource::Interp { bary, .. } => bary,
        NewSource::Copy(_) => Vec3::ZERO,
    }
}

/// Inserts the original's permanent replacement `tris`: cut-created, keeping only the
/// original's cut-surface flag (not temporary, no excluded edges).
fn push_permanent(pl: &mut PlanWorkspace<'_>, orig_flags: ElementFlags, tris: Vec<[u32; 3]>) {
    let tri_flags = ElementFlags::from_bits_retain(
        orig_flags.bits() & !ElementFlags::TEMPORARY.bits() & 0b1000_0011 | ElementFlags::CUT_CREATED.bits(),
    );
    for t in tris {
        pl.plan.inserted.push((t, tri_flags));
        pl.plan.permanent_created += 1;
    }
}

/// Stage 4: each path node whose fan the cut separates gets a copy per further
/// component (relabelling that component's triangles); the others become crack tips.
fn duplicate_path_nodes(pl: &mut PlanWorkspace<'_>, path_nodes: &[u32]) -> Vec<Split> {
    let mut splits: Vec<Split> = Vec::new();
    for &p in path_nodes {
        let fan = pl.post_fan(p);
        let comps = fan_components(pl, p, &fan);
        if comps.len() > 1 {
            let mut copies = vec![p];
            for comp in &comps[1..] {
                let c = pl.new_node(NewSource::Copy(p), NodeFlags::CUT_CREATED);
                copies.push(c);
                for &t in comp {
                    let n = pl.nodes_of(t).map(|x| if x == p { c } else { x });
                    pl.set_nodes(t, n);
                }
            }
            pl.plan.flags_off.push((p, NodeFlags::CRACK_TIP));
            splits.push((p, comps, copies));
        } else {
            pl.plan.flags_on.push((p, NodeFlags::CRACK_TIP));
        }
    }
    for (_, _, copies) in &splits {
        for &c in &copies[1..] {
            pl.plan.flags_off.push((c, NodeFlags::CRACK_TIP));
        }
    }
    splits
}

/// Checks a plan: every planned triangle non-degenerate, indices in range, masses finite.
fn validate(pl: &PlanWorkspace<'_>, key: RecordKey) -> Result<(), CutError> {
    let limit = pl.plan.base + pl.plan.new_nodes.len() as u32;
    let check = |t: [u32; 3]| -> Result<(), CutError> {
        let (a, b, c) = (pl.rest(t[0]), pl.rest(t[1]), pl.rest(t[2]));
        let area = 0.5 * (b - a).as_dvec3().cross((c - a).as_dvec3()).length();
        let l2 = (b - a)
            .length_squared()
            .max((c - b).length_squared())
            .max((a - c).length_squared()) as f64;
        let repeated = t[0] == t[1] || t[1] == t[2] || t[0] == t[2];
        if repeated || t.iter().any(|&n| n >= limit) || area.is_nan() || area <= 1e-12 * l2 {
            return Err(CutError::DegenerateTriangle { key, nodes: t, area });
        }
        Ok(())
    };
    for (t, _) in &pl.plan.inserted {
        check(*t)?;
    }
    for t in pl.plan.modified.values() {
        check(*t)?;
    }
    if pl.plan.masses.iter().any(|(_, m)| !(m.is_finite() && *m >= 0.0)) {
        return Err(CutError::Mass { key });
    }
    Ok(())
}
