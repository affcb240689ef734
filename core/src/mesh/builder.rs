//! Builders of deformable objects from plain arrays, with validation.

use glam::{Vec2, Vec3};
use thiserror::Error;

use crate::ids::NodeId;
use crate::mesh::elements::{TetSet, TriangleSet};
use crate::mesh::geometry::{TET_EDGES, tet_volume_f64, triangle_area_f64, triangle_normal};
use crate::mesh::nodes::{NodeFlags, NodeInit, NodeSet};
use crate::mesh::object::{DeformableObject, LayerInfo, ObjectKind};
use crate::mesh::springs::{SpringMaterial, SpringSet};
use crate::mesh::topology::Topology;

/// Why a mesh could not be built; every variant names the offending element or node.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum MeshBuildError {
    /// A coordinate is NaN or infinite.
    #[error("node {node}: coordinate {axis} is not finite ({value})")]
    NonFiniteCoordinate {
        /// Node index.
        node: usize,
        /// Axis name: x, y, z, u or v.
        axis: char,
        /// The value.
        value: f32,
    },
    /// An element references a node index that does not exist.
    #[error("element {element}: node index {index} out of range (there are {node_count} nodes)")]
    IndexOutOfRange {
        /// Element index.
        element: usize,
        /// The bad index.
        index: u32,
        /// Number of nodes.
        node_count: usize,
    },
    /// An element uses one node twice.
    #[error("element {element}: node {node} is repeated")]
    RepeatedNode {
        /// Element index.
        element: usize,
        /// The repeated node.
        node: u32,
    },
    /// A triangle of zero area or a tet of zero volume.
    #[error("element {element}: degenerate (measure {measure:e})")]
    DegenerateElement {
        /// Element index.
        element: usize,
        /// Its area or volume.
        measure: f64,
    },
    /// A tetrahedron with negative volume.
    #[error("tetrahedron {element}: inverted (volume {volume:e}); reorder its nodes or use fix_orientation")]
    InvertedElement {
        /// Element index.
        element: usize,
        /// Its signed volume.
        volume: f64,
    },
    /// The uv array does not have one entry per node.
    #[error("{found} texture coordinates given for {expected} nodes")]
    UvCountMismatch {
        /// Number of nodes.
        expected: usize,
        /// Number of uv entries.
        found: usize,
    },
    /// A parameter is out of its valid range.
    #[error("parameter {name} = {value} is invalid: {why}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The valid range.
        why: &'static str,
    },
}

/// Relative tolerance below which an element counts as degenerate: its area (volume)
/// against the square (cube) of its longest edge.
const DEGENERATE_REL: f64 = 1e-12;

fn check_positions(positions: &[Vec3]) -> Result<(), MeshBuildError> {
    for (i, p) in positions.iter().enumerate() {
        for (axis, v) in ['x', 'y', 'z'].into_iter().zip(p.to_array()) {
            if !v.is_finite() {
                return Err(MeshBuildError::NonFiniteCoordinate {
                    node: i,
                    axis,
                    value: v,
                });
            }
        }
    }
    Ok(())
}

fn check_indices<const N: usize>(elements: &[[u32; N]], node_count: usize) -> Result<(), MeshBuildError> {
    for (e, el) in elements.iter().enumerate() {
        for (k, &n) in el.iter().enumerate() {
            if n as usize >= node_count {
                return Err(MeshBuildError::IndexOutOfRange {
                    element: e,
                    index: n,
                    node_count,
                });
            }
            if el[..k].contains(&n) {
                return Err(MeshBuildError::RepeatedNode { element: e, node: n });
            }
        }
    }
    Ok(())
}

fn check_material(m: &SpringMaterial, density: f32) -> Result<(), MeshBuildError> {
    let bad = |name, value: f32, why| MeshBuildError::InvalidParameter {
        name,
        value: value as f64,
        why,
    };
    if !(m.stiffness.is_finite() && m.stiffness >= 0.0) {
        return Err(bad("stiffness", m.stiffness, "must be finite and >= 0"));
    }
    if !(m.damping.is_finite() && m.damping >= 0.0) {
        return Err(bad("damping", m.damping, "must be finite and >= 0"));
    }
    if !(density.is_finite() && density > 0.0) {
        return Err(bad("density", density, "must be finite and > 0"));
    }
    if !(m.breaking_force.is_finite() && m.breaking_force >= 0.0) {
        return Err(bad("breaking_force", m.breaking_force, "must be finite and >= 0"));
    }
    Ok(())
}

/// Builds a surface or layered-surface object from positions and triangles.
///
/// # Examples
/// ```
/// use incise_core::mesh::SurfaceBuilder;
/// use glam::Vec3;
/// let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
/// let obj = SurfaceBuilder::new(p, vec![[0, 1, 2]]).density(2.0).build().unwrap();
/// assert_eq!(obj.springs().len(), 3);
/// assert!((obj.total_mass() - 2.0 * 0.5).abs() < 1e-6);
/// ```
#[derive(Clone, Debug)]
pub struct SurfaceBuilder {
    positions: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    uv: Option<Vec<Vec2>>,
    material: SpringMaterial,
    density: f32,
    layer_thickness: Option<f32>,
    interlayer: SpringMaterial,
}

impl SurfaceBuilder {
    /// A builder over `positions` (rest = initial) and counter-clockwise `triangles`.
    pub fn new(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Self {
        Self {
            positions,
            triangles,
            uv: None,
            material: SpringMaterial::default(),
            density: 1.0,
            layer_thickness: None,
            interlayer: SpringMaterial::default(),
        }
    }
    /// Texture coordinates, one per node (default: none, and no uv column).
    pub fn uv(mut self, uv: Vec<Vec2>) -> Self {
        self.uv = Some(uv);
        self
    }
    /// Material of every spring (default [`SpringMaterial::default`]).
    pub fn material(mut self, material: SpringMaterial) -> Self {
        self.material = material;
        self
    }
    /// Mass per unit area of each layer (default 1).
    pub fn density(mut self, density: f32) -> Self {
        self.density = density;
        self
    }
    /// Makes a layered surface: a second layer offset by `thickness` against the vertex
    /// normals (inward for an outward-oriented surface), joined by springs of material
    /// `interlayer` (default: none, a single layer).
    pub fn layered(mut self, thickness: f32, interlayer: SpringMaterial) -> Self {
        self.layer_thickness = Some(thickness);
        self.interlayer = interlayer;
        self
    }

    /// Validates the arrays and builds the object.
    pub fn build(self) -> Result<DeformableObject, MeshBuildError> {
        check_positions(&self.positions)?;
        check_indices(&self.triangles, self.positions.len())?;
        check_material(&self.material, self.density)?;
        self.check_uv()?;
        self.check_triangles()?;
        let layout = match self.layer_thickness {
            None => self.single_layer(),
            Some(h) => self.two_layers(h)?,
        };
        let triangles = TriangleSet::from_elements(layout.triangles);
        let springs = self.springs(&layout.nodes, &triangles, layout.layers.as_ref());
        let topology = Topology::build(layout.nodes.len(), &triangles, None, &springs, 0);
        let mut obj = DeformableObject {
            kind: layout.kind,
            nodes: layout.nodes,
            springs,
            triangles,
            tets: None,
            topology,
            layers: layout.layers,
            material: self.material,
            density: self.density,
            epoch: 0,
        };
        obj.recompute_masses();
        Ok(obj)
    }

    /// The texture coordinates, when given: one per node, all finite.
    fn check_uv(&self) -> Result<(), MeshBuildError> {
        let Some(uv) = &self.uv else { return Ok(()) };
        if uv.len() != self.positions.len() {
            return Err(MeshBuildError::UvCountMismatch {
                expected: self.positions.len(),
                found: uv.len(),
            });
        }
        for (i, t) in uv.iter().enumerate() {
            for (axis, v) in ['u', 'v'].into_iter().zip(t.to_array()) {
                if !v.is_finite() {
                    return Err(MeshBuildError::NonFiniteCoordinate {
                        node: i,
                        axis,
                        value: v,
                    });
                }
            }
        }
        Ok(())
    }

    /// No triangle degenerate (area at most [`DEGENERATE_REL`] of its longest edge
    /// squared).
    fn check_triangles(&self) -> Result<(), MeshBuildError> {
        let p = &self.positions;
        for (e, t) in self.triangles.iter().enumerate() {
            let (a, b, c) = (p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]);
            let area = triangle_area_f64(a, b, c);
            let l2 = (b - a)
                .length_squared()
                .max((c - b).length_squared())
                .max((a - c).length_squared()) as f64;
            if area.is_nan() || area <= DEGENERATE_REL * l2 {
                return Err(MeshBuildError::DegenerateElement {
                    element: e,
                    measure: area,
                });
            }
        }
        Ok(())
    }

    /// The node of input node `i` at `pos`, with its texture coordinates.
    fn node_init(&self, i: usize, pos: Vec3) -> NodeInit {
        let mut init = NodeInit::at(pos);
        init.uv = self.uv.as_ref().map(|u| u[i]);
        init
    }

    /// A single-layer surface: the input nodes and triangles.
    fn single_layer(&self) -> SurfaceLayout {
        let mut nodes = NodeSet::new(self.uv.is_some());
        nodes.reserve(self.positions.len());
        for (i, &x) in self.positions.iter().enumerate() {
            nodes.push(self.node_init(i, x));
        }
        SurfaceLayout {
            kind: ObjectKind::Surface,
            nodes,
            triangles: self.triangles.clone(),
            layers: None,
        }
    }

    /// A layered surface of thickness `h`: the input nodes, then a second layer offset
    /// by `h` against the vertex normals, whose triangles have reversed winding.
    fn two_layers(&self, h: f32) -> Result<SurfaceLayout, MeshBuildError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(MeshBuildError::InvalidParameter {
                name: "layer thickness",
                value: h as f64,
                why: "must be finite and > 0",
            });
        }
        check_material(&self.interlayer, self.density)?;
        let n0 = self.positions.len();
        let normals = vertex_normals(&self.positions, &self.triangles);
        let mut nodes = NodeSet::new(self.uv.is_some());
        nodes.reserve(2 * n0);
        for layer in 0..2 {
            for (i, &x) in self.positions.iter().enumerate() {
                let pos = if layer == 0 { x } else { x - h * normals[i] };
                let mut init = self.node_init(i, pos);
                if layer == 1 {
                    init.flags = NodeFlags::SECOND_LAYER;
                }
                nodes.push(init);
            }
        }
        let off = n0 as u32;
        let mut triangles = self.triangles.clone();
        // Second layer with reversed winding, so the slab's faces point outward.
        triangles.extend(
            self.triangles
                .iter()
                .map(|t| [t[0] + off, t[2] + off, t[1] + off]),
        );
        let layers = Some(LayerInfo {
            thickness: h,
            first_layer_nodes: off,
        });
        Ok(SurfaceLayout {
            kind: ObjectKind::Layered,
            nodes,
            triangles,
            layers,
        })
    }

    /// One spring per mesh edge at its rest length, then, for a layered surface, one
    /// interlayer spring per input node.
    fn springs(&self, nodes: &NodeSet, triangles: &TriangleSet, layers: Option<&LayerInfo>) -> SpringSet {
        let mut springs = SpringSet::new();
        let topo0 = Topology::build(nodes.len(), triangles, None, &springs, 0);
        let rest = nodes.rest_positions().to_vec();
        push_edge_springs(&mut springs, &topo0, &rest, &self.material);
        if let Some(info) = layers {
            for i in 0..self.positions.len() as u32 {
                let j = i + info.first_layer_nodes;
                let l = (rest[i as usize] - rest[j as usize]).length();
                springs.push(NodeId(i), NodeId(j), l, &self.interlayer);
            }
        }
        springs
    }
}

/// The nodes and triangles of a surface being built, one or two layers.
struct SurfaceLayout {
    kind: ObjectKind,
    nodes: NodeSet,
    triangles: Vec<[u32; 3]>,
    layers: Option<LayerInfo>,
}

/// One spring of `material` per edge of `topo`, at its length in `rest`.
fn push_edge_springs(springs: &mut SpringSet, topo: &Topology, rest: &[Vec3], material: &SpringMaterial) {
    for e in topo.edges() {
        let l = (rest[e[0] as usize] - rest[e[1] as usize]).length();
        springs.push(NodeId(e[0]), NodeId(e[1]), l, material);
    }
}

/// Area-weighted vertex normals (unit; zero for isolated vertices).
pub fn vertex_normals(p: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut n = vec![Vec3::ZERO; p.len()];
    for t in triangles {
        let nn = triangle_normal(p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]);
        for &k in t {
            n[k as usize] += nn;
        }
    }
    n.iter().map(|v| v.normalize_or_zero()).collect()
}

/// Builds a volume object from positions and positively oriented tetrahedra.
///
/// # Examples
/// ```
/// use incise_core::mesh::VolumeBuilder;
/// use glam::Vec3;
/// let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
/// let obj = VolumeBuilder::new(p, vec![[0, 1, 2, 3]]).density(6.0).build().unwrap();
/// assert_eq!(obj.springs().len(), 6);
/// assert_eq!(obj.triangles().len(), 4); // the boundary surface
/// assert!((obj.total_mass() - 1.0).abs() < 1e-6);
/// ```
#[derive(Clone, Debug)]
pub struct VolumeBuilder {
    positions: Vec<Vec3>,
    tets: Vec<[u32; 4]>,
    material: SpringMaterial,
    density: f32,
    fix_orientation: bool,
}

impl VolumeBuilder {
    /// A builder over `positions` (rest = initial) and `tets`.
    pub fn new(positions: Vec<Vec3>, tets: Vec<[u32; 4]>) -> Self {
        Self {
            positions,
            tets,
            material: SpringMaterial::default(),
            density: 1.0,
            fix_orientation: false,
        }
    }
    /// Material of every spring (default [`SpringMaterial::default`]).
    pub fn material(mut self, material: SpringMaterial) -> Self {
        self.material = material;
        self
    }
    /// Mass per unit volume (default 1).
    pub fn density(mut self, density: f32) -> Self {
        self.density = density;
        self
    }
    /// Reorders the nodes of inverted tets instead of rejecting them (default false).
    pub fn fix_orientation(mut self, yes: bool) -> Self {
        self.fix_orientation = yes;
        self
    }

    /// Validates the arrays and builds the object.
    pub fn build(mut self) -> Result<DeformableObject, MeshBuildError> {
        check_positions(&self.positions)?;
        check_indices(&self.tets, self.positions.len())?;
        check_material(&self.material, self.density)?;
        self.check_tets()?;
        let p = &self.positions;
        let mut nodes = NodeSet::new(false);
        nodes.reserve(p.len());
        for &x in p {
            nodes.push(NodeInit::at(x));
        }
        let tets = TetSet::from_elements(self.tets);
        let mut springs = SpringSet::new();
        let topo0 = Topology::build(nodes.len(), &TriangleSet::new(), Some(&tets), &springs, 0);
        push_edge_springs(&mut springs, &topo0, p, &self.material);
        let topology = Topology::build(nodes.len(), &TriangleSet::new(), Some(&tets), &springs, 0);
        let boundary = topology.boundary_faces(&tets);
        let mut obj = DeformableObject {
            kind: ObjectKind::Volume,
            nodes,
            springs,
            triangles: TriangleSet::from_elements(boundary),
            tets: Some(tets),
            topology,
            layers: None,
            material: self.material,
            density: self.density,
            epoch: 0,
        };
        obj.recompute_masses();
        Ok(obj)
    }

    /// No tet degenerate (volume at most [`DEGENERATE_REL`] of its longest edge cubed);
    /// an inverted tet is reordered with `fix_orientation`, else rejected.
    fn check_tets(&mut self) -> Result<(), MeshBuildError> {
        let p = &self.positions;
        for (e, t) in self.tets.iter_mut().enumerate() {
            let (a, b, c, d) = (
                p[t[0] as usize],
                p[t[1] as usize],
                p[t[2] as usize],
                p[t[3] as usize],
            );
            let v = tet_volume_f64(a, b, c, d);
            let l = TET_EDGES
                .iter()
                .map(|e| (p[t[e[0]] as usize] - p[t[e[1]] as usize]).length() as f64)
                .fold(0.0, f64::max);
            if v.is_nan() || v.abs() <= DEGENERATE_REL * l * l * l {
                return Err(MeshBuildError::DegenerateElement {
                    element: e,
                    measure: v,
                });
            }
            if v < 0.0 {
                if self.fix_orientation {
                    t.swap(2, 3);
                } else {
                    return Err(MeshBuildError::InvertedElement {
                        element: e,
                        volume: v,
                    });
                }
            }
        }
        Ok(())
    }
}
