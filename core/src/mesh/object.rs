//! A deformable object: nodes, springs, elements, topology, and what kind it is.

use glam::Vec3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::ids::NodeId;
use crate::mesh::elements::{ElementFlags, TetSet, TriangleSet};
use crate::mesh::geometry::{mixed_voronoi_areas, tet_volume_f64, triangle_area_f64};
use crate::mesh::nodes::{NodeFlags, NodeSet};
use crate::mesh::springs::{SpringMaterial, SpringSet};
use crate::mesh::topology::{BoundaryChange, Topology, TopologyError, VolumePatch};

/// What an object is made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectKind {
    /// Triangles with springs on their edges.
    Surface,
    /// A surface and a copy offset along its normals, joined by springs.
    Layered,
    /// Tetrahedra with springs on their edges; triangles hold the boundary surface.
    Volume,
}

/// How the two layers of a layered surface relate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LayerInfo {
    /// Distance between the layers at rest.
    pub thickness: f32,
    /// Number of nodes of the first layer when the object was built; node `i` of the
    /// first layer was paired with node `i + first_layer_nodes`.
    pub first_layer_nodes: u32,
}

/// Why a whole-object invariant does not hold.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum WellFormedError {
    /// Derived connectivity is inconsistent.
    #[error(transparent)]
    Topology(#[from] TopologyError),
    /// A node holds a non-finite value.
    #[error("node {node} has a non-finite {field}")]
    NonFinite {
        /// The node.
        node: u32,
        /// Which column.
        field: &'static str,
    },
    /// A node has a negative mass.
    #[error("node {node} has negative mass {mass}")]
    NegativeMass {
        /// The node.
        node: u32,
        /// Its mass.
        mass: f32,
    },
    /// A tet has non-positive rest volume.
    #[error("tetrahedron {tet} has non-positive rest volume {volume}")]
    InvertedTet {
        /// Tet slot.
        tet: usize,
        /// Its rest volume.
        volume: f64,
    },
    /// A spring's rest length is negative or non-finite.
    #[error("spring {spring} has invalid rest length {rest}")]
    BadRestLength {
        /// Spring index.
        spring: usize,
        /// Rest length.
        rest: f32,
    },
    /// A triangle references nodes that are repeated.
    #[error("element {element} repeats a node: {nodes:?}")]
    RepeatedNode {
        /// Element slot.
        element: usize,
        /// Its nodes.
        nodes: Vec<u32>,
    },
}

/// A deformable object of a scene.
///
/// # Invariants
/// `topology.epoch() == epoch()`; every element and spring references existing nodes;
/// a volume's tets are positively oriented in the rest configuration;
/// `check_well_formed()` tests all of them.
#[derive(Clone, Debug)]
pub struct DeformableObject {
    pub(crate) kind: ObjectKind,
    pub(crate) nodes: NodeSet,
    pub(crate) springs: SpringSet,
    pub(crate) triangles: TriangleSet,
    pub(crate) tets: Option<TetSet>,
    pub(crate) topology: Topology,
    pub(crate) layers: Option<LayerInfo>,
    pub(crate) material: SpringMaterial,
    pub(crate) density: f32,
    pub(crate) epoch: u64,
}

/// Mutable access to every part of an object at once (for cutting and I/O code that
/// must update several sets in one transaction). Call
/// [`DeformableObject::rebuild_topology`] after changing elements or springs.
#[derive(Debug)]
pub struct ObjectPartsMut<'a> {
    /// Nodes.
    pub nodes: &'a mut NodeSet,
    /// Springs.
    pub springs: &'a mut SpringSet,
    /// Triangles (surface, layers, or a volume's boundary).
    pub triangles: &'a mut TriangleSet,
    /// Tetrahedra of a volume.
    pub tets: Option<&'a mut TetSet>,
}

impl DeformableObject {
    /// What the object is made of.
    #[inline]
    pub fn kind(&self) -> ObjectKind {
        self.kind
    }
    /// Nodes.
    #[inline]
    pub fn nodes(&self) -> &NodeSet {
        &self.nodes
    }
    /// Nodes, mutable.
    #[inline]
    pub fn nodes_mut(&mut self) -> &mut NodeSet {
        &mut self.nodes
    }
    /// Springs.
    #[inline]
    pub fn springs(&self) -> &SpringSet {
        &self.springs
    }
    /// Springs, mutable (changing endpoints requires [`Self::rebuild_topology`]).
    #[inline]
    pub fn springs_mut(&mut self) -> &mut SpringSet {
        &mut self.springs
    }
    /// Triangles: the surface, both layers, or a volume's boundary.
    #[inline]
    pub fn triangles(&self) -> &TriangleSet {
        &self.triangles
    }
    /// Tetrahedra of a volume; `None` for surfaces (no volume structure is allocated).
    #[inline]
    pub fn tets(&self) -> Option<&TetSet> {
        self.tets.as_ref()
    }
    /// Derived connectivity.
    #[inline]
    pub fn topology(&self) -> &Topology {
        &self.topology
    }
    /// Layer pairing of a layered surface.
    #[inline]
    pub fn layers(&self) -> Option<&LayerInfo> {
        self.layers.as_ref()
    }
    /// Default material of the object's springs.
    #[inline]
    pub fn material(&self) -> &SpringMaterial {
        &self.material
    }
    /// Density: per area for surfaces (per layer), per volume for volumes.
    #[inline]
    pub fn density(&self) -> f32 {
        self.density
    }
    /// Topology epoch: bumped by every change of elements or springs.
    #[inline]
    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    /// Every part at once, mutable.
    pub fn parts_mut(&mut self) -> ObjectPartsMut<'_> {
        ObjectPartsMut {
            nodes: &mut self.nodes,
            springs: &mut self.springs,
            triangles: &mut self.triangles,
            tets: self.tets.as_mut(),
        }
    }

    /// Bumps the epoch and derives the topology anew from the current sets.
    pub fn rebuild_topology(&mut self) {
        self.epoch += 1;
        self.topology.rebuild(
            self.nodes.len(),
            &self.triangles,
            self.tets.as_ref(),
            &self.springs,
            self.epoch,
        );
    }

    /// Bumps the epoch and patches the topology after a re-mesh of a surface removed
    /// triangles `removed` (slot and the nodes it had) and inserted `inserted`; springs may
    /// have changed arbitrarily. Volumes re-derive everything ([`Self::rebuild_topology`]).
    pub fn patch_topology(&mut self, removed: &[(usize, [u32; 3])], inserted: &[(usize, [u32; 3])]) {
        self.epoch += 1;
        if self.tets.is_some() {
            self.topology.rebuild(
                self.nodes.len(),
                &self.triangles,
                self.tets.as_ref(),
                &self.springs,
                self.epoch,
            );
        } else {
            self.topology.patch_surface(
                self.nodes.len(),
                &self.triangles,
                &self.springs,
                removed,
                inserted,
                self.epoch,
            );
        }
    }

    /// Bumps the epoch and patches a volume's topology and boundary triangles after a
    /// re-mesh, locally ([`Topology::patch_volume`], [`Topology::patch_boundary`]):
    /// `patch` lists the removed and inserted tets and the springs removed, moved and
    /// added; `cut_flags` gives the flags of a boundary face on the cut (others keep
    /// theirs; new ones have none). Returns the boundary slots removed and inserted, or
    /// `None` when the boundary had to be re-derived ([`Self::rebuild_boundary`], then
    /// `cut_flags` applied to every triangle). A surface re-derives its topology.
    pub fn patch_volume(
        &mut self,
        patch: &VolumePatch<'_>,
        cut_flags: impl Fn([u32; 3]) -> Option<ElementFlags>,
    ) -> Option<BoundaryChange> {
        let Some(tets) = &self.tets else {
            self.rebuild_topology();
            return None;
        };
        self.epoch += 1;
        self.topology
            .patch_volume(self.nodes.len(), tets, &self.springs, patch, self.epoch);
        let touched = patch.touched_faces();
        if let Some(change) = self
            .topology
            .patch_boundary(tets, &mut self.triangles, &touched, &cut_flags)
        {
            return Some(change);
        }
        self.rebuild_boundary();
        for s in 0..self.triangles.slot_count() {
            if self.triangles.is_alive(s)
                && let Some(f) = cut_flags(sorted(self.triangles.get(s)))
            {
                self.triangles.set_flags(s, f);
            }
        }
        None
    }

    /// Replaces the triangles with the boundary faces of the tets (volumes only).
    pub fn rebuild_boundary(&mut self) {
        self.topology.forget_boundary();
        if let Some(tets) = &self.tets {
            let faces = self.topology.boundary_faces(tets);
            let old = std::mem::take(&mut self.triangles);
            let mut tris = TriangleSet::from_elements(faces);
            // Keep the flags (cut surface, created by cut) of faces that survive.
            let kept: std::collections::HashMap<[u32; 3], _> = old
                .iter()
                .filter(|(i, _)| !old.flags(*i).is_empty())
                .map(|(i, t)| (sorted(t), old.flags(i)))
                .collect();
            for i in 0..tris.slot_count() {
                if let Some(&f) = kept.get(&sorted(tris.get(i))) {
                    tris.set_flags(i, f);
                }
            }
            self.triangles = tris;
        }
    }

    /// Marks the nodes for which `inside(rest_position)` holds as fixed; returns how many.
    pub fn fix_nodes_where(&mut self, inside: impl Fn(Vec3) -> bool) -> usize {
        let mut n = 0;
        for i in 0..self.nodes.len() {
            if inside(self.nodes.rest_positions()[i]) {
                self.nodes.set_flags(NodeId::new(i), NodeFlags::FIXED, true);
                n += 1;
            }
        }
        n
    }

    /// Total mass, in f64.
    pub fn total_mass(&self) -> f64 {
        self.nodes.total_mass()
    }

    /// Measure in the rest configuration: area of the triangles (both layers) for
    /// surfaces, volume of the tets for volumes.
    pub fn rest_measure(&self) -> f64 {
        self.measure_of(self.nodes.rest_positions())
    }

    /// Measure in the current configuration.
    pub fn current_measure(&self) -> f64 {
        self.measure_of(self.nodes.positions())
    }

    fn measure_of(&self, p: &[Vec3]) -> f64 {
        match &self.tets {
            Some(tets) => tets
                .iter()
                .map(|(_, t)| {
                    tet_volume_f64(
                        p[t[0] as usize],
                        p[t[1] as usize],
                        p[t[2] as usize],
                        p[t[3] as usize],
                    )
                })
                .sum(),
            None => self
                .triangles
                .iter()
                .map(|(_, t)| triangle_area_f64(p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]))
                .sum(),
        }
    }

    /// Per-node measure in the rest configuration: mixed Voronoi area for surfaces,
    /// barycentric dual volume (a quarter of each incident tet) for volumes.
    pub fn nodal_measures(&self) -> Vec<f64> {
        nodal_measures(self.nodes.rest_positions(), &self.triangles, self.tets.as_ref())
    }

    /// Sets every mass to `density × nodal measure` (fixed flags are kept).
    pub fn recompute_masses(&mut self) {
        let m: Vec<f32> = self
            .nodal_measures()
            .iter()
            .map(|&a| (a * self.density as f64) as f32)
            .collect();
        self.nodes.set_masses(&m);
    }

    /// Checks every invariant of the object; `Ok` when all hold.
    pub fn check_well_formed(&self) -> Result<(), WellFormedError> {
        for i in 0..self.nodes.len() {
            self.check_node(i)?;
        }
        self.topology.check_well_formed(
            self.nodes.len(),
            &self.triangles,
            self.tets.as_ref(),
            &self.springs,
            self.epoch,
        )?;
        self.check_elements()?;
        for (s, &l) in self.springs.rest_lengths().iter().enumerate() {
            if !(l >= 0.0 && l.is_finite()) {
                return Err(WellFormedError::BadRestLength { spring: s, rest: l });
            }
        }
        Ok(())
    }

    /// Node `i`'s state finite and its mass finite and non-negative.
    fn check_node(&self, i: usize) -> Result<(), WellFormedError> {
        let n = &self.nodes;
        let fields = [
            (n.positions()[i], "position"),
            (n.velocities()[i], "velocity"),
            (n.rest_positions()[i], "rest position"),
        ];
        if let Some(&(_, field)) = fields.iter().find(|(v, _)| !v.is_finite()) {
            return Err(WellFormedError::NonFinite {
                node: i as u32,
                field,
            });
        }
        let mass = n.masses()[i];
        if !mass.is_finite() {
            return Err(WellFormedError::NonFinite {
                node: i as u32,
                field: "mass",
            });
        }
        if mass < 0.0 {
            return Err(WellFormedError::NegativeMass { node: i as u32, mass });
        }
        Ok(())
    }

    /// No triangle repeating a node, and no tet inverted or flat at rest.
    fn check_elements(&self) -> Result<(), WellFormedError> {
        for (i, t) in self.triangles.iter() {
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                return Err(WellFormedError::RepeatedNode {
                    element: i,
                    nodes: t.to_vec(),
                });
            }
        }
        let Some(tets) = &self.tets else { return Ok(()) };
        let r = self.nodes.rest_positions();
        for (i, t) in tets.iter() {
            let v = tet_volume_f64(
                r[t[0] as usize],
                r[t[1] as usize],
                r[t[2] as usize],
                r[t[3] as usize],
            );
            if v <= 0.0 || !v.is_finite() {
                return Err(WellFormedError::InvertedTet { tet: i, volume: v });
            }
        }
        Ok(())
    }

    /// Panics with the violated invariant unless [`Self::check_well_formed`] holds.
    #[track_caller]
    pub fn assert_well_formed(&self) {
        if let Err(e) = self.check_well_formed() {
            panic!("object is not well formed: {e}");
        }
    }

    /// Approximate heap bytes held by every column and table of the object.
    pub fn heap_bytes(&self) -> usize {
        self.nodes.heap_bytes()
            + self.springs.heap_bytes()
            + self.triangles.heap_bytes()
            + self.tets.as_ref().map_or(0, |t| t.heap_bytes())
            + self.topology.heap_bytes()
    }
}

fn sorted(mut t: [u32; 3]) -> [u32; 3] {
    t.sort_unstable();
    t
}

/// Per-node measure of a mesh in configuration `p` (see [`DeformableObject::nodal_measures`]).
pub fn nodal_measures(p: &[Vec3], triangles: &TriangleSet, tets: Option<&TetSet>) -> Vec<f64> {
    let mut m = vec![0.0f64; p.len()];
    match tets {
        Some(tets) => {
            for (_, t) in tets.iter() {
                let v = tet_volume_f64(
                    p[t[0] as usize],
                    p[t[1] as usize],
                    p[t[2] as usize],
                    p[t[3] as usize],
                );
                for &n in &t {
                    m[n as usize] += 0.25 * v;
                }
            }
        }
        None => {
            for (_, t) in triangles.iter() {
                let a = mixed_voronoi_areas(p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]);
                for k in 0..3 {
                    m[t[k] as usize] += a[k];
                }
            }
        }
    }
    m
}
