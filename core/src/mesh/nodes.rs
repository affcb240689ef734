//! The node set: one column per field, whole-row mutations.

use glam::{Vec2, Vec3};

use crate::ids::NodeId;

bitflags::bitflags! {
    /// Per-node flag bits (`contains`, `set`, `|` and the rest from `bitflags`).
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
    #[repr(transparent)]
    pub struct NodeFlags: u8 {
        /// The node is held in place (inverse mass 0 for the integrators).
        const FIXED = 1;
        /// The node was created by a cut.
        const CUT_CREATED = 2;
        /// The node belongs to the second (offset) layer of a layered surface.
        const SECOND_LAYER = 4;
        /// The node is a crack tip (a single node where a cut leaves a primitive).
        const CRACK_TIP = 8;
    }
}

impl NodeFlags {
    /// No flag set.
    pub const NONE: Self = Self::empty();
}

/// The fields of one new node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeInit {
    /// Current position.
    pub position: Vec3,
    /// Current velocity.
    pub velocity: Vec3,
    /// Material (rest) position.
    pub rest: Vec3,
    /// Mass (kg); 0 gives an immobile node.
    pub mass: f32,
    /// Texture coordinate; required when the set has a uv column, ignored otherwise.
    pub uv: Option<Vec2>,
    /// Flags.
    pub flags: NodeFlags,
}

impl NodeInit {
    /// A node at rest at `position` (material position = position), mass 0, no uv.
    pub fn at(position: Vec3) -> Self {
        Self {
            position,
            velocity: Vec3::ZERO,
            rest: position,
            mass: 0.0,
            uv: None,
            flags: NodeFlags::NONE,
        }
    }

    /// A copy of node `i` of `nodes` (a duplicate across a cut): its position, velocity,
    /// rest position and uv, its flags with `extra` added, mass 0 (the cut's mass
    /// redistribution sets it).
    pub fn copy_of(nodes: &NodeSet, i: usize, extra: NodeFlags) -> Self {
        Self {
            position: nodes.positions()[i],
            velocity: nodes.velocities()[i],
            rest: nodes.rest_positions()[i],
            mass: 0.0,
            uv: nodes.uvs().map(|uv| uv[i]),
            flags: nodes.flags()[i] | extra,
        }
    }
}

/// The nodes of one deformable object, stored as parallel columns.
///
/// # Invariants
/// Every column has `len()` entries (the uv column only when present);
/// `inv_mass[i] == 0` when node `i` is fixed or has zero mass, `1 / mass[i]` otherwise.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NodeSet {
    position: Vec<Vec3>,
    velocity: Vec<Vec3>,
    force: Vec<Vec3>,
    mass: Vec<f32>,
    inv_mass: Vec<f32>,
    rest: Vec<Vec3>,
    uv: Option<Vec<Vec2>>,
    flags: Vec<NodeFlags>,
}

fn inverse_mass(mass: f32, flags: NodeFlags) -> f32 {
    if flags.contains(NodeFlags::FIXED) || mass <= 0.0 {
        0.0
    } else {
        1.0 / mass
    }
}

impl NodeSet {
    /// An empty set; `with_uv` decides whether a uv column exists at all.
    pub fn new(with_uv: bool) -> Self {
        Self {
            uv: with_uv.then(Vec::new),
            ..Default::default()
        }
    }

    /// Number of nodes.
    #[inline]
    pub fn len(&self) -> usize {
        self.position.len()
    }
    /// Whether there is no node.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
    /// Whether the set has a uv column.
    #[inline]
    pub fn has_uv(&self) -> bool {
        self.uv.is_some()
    }

    /// Appends a node to every column and returns its id.
    pub fn push(&mut self, init: NodeInit) -> NodeId {
        let id = NodeId::new(self.len());
        self.position.push(init.position);
        self.velocity.push(init.velocity);
        self.force.push(Vec3::ZERO);
        self.mass.push(init.mass);
        self.inv_mass.push(inverse_mass(init.mass, init.flags));
        self.rest.push(init.rest);
        if let Some(uv) = &mut self.uv {
            uv.push(init.uv.unwrap_or(Vec2::ZERO));
        }
        self.flags.push(init.flags);
        id
    }

    /// Removes the nodes at index `len` and above from every column.
    pub fn truncate(&mut self, len: usize) {
        self.position.truncate(len);
        self.velocity.truncate(len);
        self.force.truncate(len);
        self.mass.truncate(len);
        self.inv_mass.truncate(len);
        self.rest.truncate(len);
        if let Some(uv) = &mut self.uv {
            uv.truncate(len);
        }
        self.flags.truncate(len);
    }

    /// Reserves room for `additional` more nodes in every column.
    pub fn reserve(&mut self, additional: usize) {
        self.position.reserve(additional);
        self.velocity.reserve(additional);
        self.force.reserve(additional);
        self.mass.reserve(additional);
        self.inv_mass.reserve(additional);
        self.rest.reserve(additional);
        if let Some(uv) = &mut self.uv {
            uv.reserve(additional);
        }
        self.flags.reserve(additional);
    }

    /// Current positions.
    #[inline]
    pub fn positions(&self) -> &[Vec3] {
        &self.position
    }
    /// Current positions, mutable.
    #[inline]
    pub fn positions_mut(&mut self) -> &mut [Vec3] {
        &mut self.position
    }
    /// Velocities.
    #[inline]
    pub fn velocities(&self) -> &[Vec3] {
        &self.velocity
    }
    /// Velocities, mutable.
    #[inline]
    pub fn velocities_mut(&mut self) -> &mut [Vec3] {
        &mut self.velocity
    }
    /// Accumulated forces of the last force pass.
    #[inline]
    pub fn forces(&self) -> &[Vec3] {
        &self.force
    }
    /// Forces, mutable.
    #[inline]
    pub fn forces_mut(&mut self) -> &mut [Vec3] {
        &mut self.force
    }
    /// Masses.
    #[inline]
    pub fn masses(&self) -> &[f32] {
        &self.mass
    }
    /// Inverse masses (0 for fixed or massless nodes).
    #[inline]
    pub fn inv_masses(&self) -> &[f32] {
        &self.inv_mass
    }
    /// Material (rest) positions.
    #[inline]
    pub fn rest_positions(&self) -> &[Vec3] {
        &self.rest
    }
    /// Material positions, mutable.
    #[inline]
    pub fn rest_positions_mut(&mut self) -> &mut [Vec3] {
        &mut self.rest
    }
    /// Texture coordinates, when the set has them.
    #[inline]
    pub fn uvs(&self) -> Option<&[Vec2]> {
        self.uv.as_deref()
    }
    /// Texture coordinates, mutable.
    #[inline]
    pub fn uvs_mut(&mut self) -> Option<&mut [Vec2]> {
        self.uv.as_deref_mut()
    }
    /// Flags.
    #[inline]
    pub fn flags(&self) -> &[NodeFlags] {
        &self.flags
    }

    /// The columns a time integrator writes, split borrows: (positions, velocities,
    /// forces, inverse masses).
    #[inline]
    pub fn integration_columns_mut(&mut self) -> (&mut [Vec3], &mut [Vec3], &[Vec3], &[f32]) {
        (
            &mut self.position,
            &mut self.velocity,
            &self.force,
            &self.inv_mass,
        )
    }

    /// The columns a force pass uses: (positions, velocities, forces out).
    #[inline]
    pub fn force_columns_mut(&mut self) -> (&[Vec3], &[Vec3], &mut [Vec3]) {
        (&self.position, &self.velocity, &mut self.force)
    }

    /// The columns the dynamics kernels use, split borrows: (positions, velocities,
    /// forces, masses, inverse masses).
    #[inline]
    #[allow(clippy::type_complexity)]
    pub fn dynamics_columns_mut(&mut self) -> (&mut [Vec3], &mut [Vec3], &mut [Vec3], &[f32], &[f32]) {
        (
            &mut self.position,
            &mut self.velocity,
            &mut self.force,
            &self.mass,
            &self.inv_mass,
        )
    }

    /// Sets the mass of node `id`, keeping the inverse mass consistent.
    pub fn set_mass(&mut self, id: NodeId, mass: f32) {
        let i = id.index();
        self.mass[i] = mass;
        self.inv_mass[i] = inverse_mass(mass, self.flags[i]);
    }

    /// Replaces every mass at once (`masses.len() == len()`).
    pub fn set_masses(&mut self, masses: &[f32]) {
        assert_eq!(masses.len(), self.len(), "one mass per node");
        self.mass.copy_from_slice(masses);
        for i in 0..self.len() {
            self.inv_mass[i] = inverse_mass(self.mass[i], self.flags[i]);
        }
    }

    /// Sets or clears flag bits of node `id`, keeping the inverse mass consistent.
    pub fn set_flags(&mut self, id: NodeId, flags: NodeFlags, on: bool) {
        let i = id.index();
        self.flags[i].set(flags, on);
        self.inv_mass[i] = inverse_mass(self.mass[i], self.flags[i]);
    }

    /// Whether node `id` is fixed.
    #[inline]
    pub fn is_fixed(&self, id: NodeId) -> bool {
        self.flags[id.index()].contains(NodeFlags::FIXED)
    }

    /// Sum of all masses, accumulated in f64.
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().map(|&m| m as f64).sum()
    }

    /// Drops the uv column (a scene without textures has none).
    pub fn drop_uv(&mut self) {
        self.uv = None;
    }

    /// Approximate heap bytes held by the columns.
    pub fn heap_bytes(&self) -> usize {
        let v3 = std::mem::size_of::<Vec3>();
        self.position.capacity() * v3 * 4
            + self.mass.capacity() * 8
            + self.uv.as_ref().map_or(0, |u| u.capacity() * 8)
            + self.flags.capacity()
    }
}
