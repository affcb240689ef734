//! Scratch memory of the dynamics kernels: sized once, reused every step.

use glam::Vec3;

use crate::dynamics::forces::{SpringWindow, signed_incidence};
use crate::dynamics::implicit::ImplicitWorkspace;

/// Scratch buffers of one object's dynamics (stage states, accumulators, per-spring
/// forces, quasi-static queues, implicit-solver caches). Kernels take a
/// `&mut DynamicsWorkspace` so a step allocates nothing once the buffers have grown to
/// the object's size; keep one per object across steps.
#[derive(Debug, Default)]
pub struct DynamicsWorkspace {
    pub(crate) xt: Vec<Vec3>,
    pub(crate) vt: Vec<Vec3>,
    pub(crate) dx: Vec<Vec3>,
    pub(crate) dv: Vec<Vec3>,
    pub(crate) f: Vec<Vec3>,
    pub(crate) spring_forces: crate::dynamics::forces::ForceScratch,
    pub(crate) diag: Vec<f32>,
    pub(crate) queue: Vec<u32>,
    pub(crate) mark: Vec<u32>,
    pub(crate) mark_epoch: u32,
    pub(crate) snapshot_x: Vec<Vec3>,
    pub(crate) snapshot_v: Vec<Vec3>,
    pub(crate) implicit: ImplicitWorkspace,
    /// Signed node→spring incidence (see [`crate::dynamics::signed_incidence`]) and
    /// the (epoch, nodes, springs, incidences) it was built for.
    pub(crate) signed: Vec<u32>,
    pub(crate) signed_key: Option<(u64, usize, usize, usize)>,
    /// The windowed force pass's plan, built with the signed incidence (None when the
    /// springs are not sorted by lower endpoint), and whether to use it: `None` lets
    /// [`crate::dynamics::step_object`] decide by size ([`WINDOW_MIN_SPRINGS`]).
    pub(crate) window: Option<SpringWindow>,
    pub(crate) window_policy: Option<bool>,
}

/// Spring count from which [`crate::dynamics::step_object`] takes the windowed force
/// pass for the semi-implicit step when the workspace leaves it to it: there the
/// per-spring force column (16 B a spring) no longer fits the caches, and computing the
/// springs tile by tile into a ring that stays in cache saves its trip through memory
/// (measured in `docs/bench/dynamics.md`, round 5).
pub const WINDOW_MIN_SPRINGS: usize = 1 << 19;

impl DynamicsWorkspace {
    /// An empty workspace (buffers grow on first use).
    pub fn new() -> Self {
        Self::default()
    }

    /// How many times the Cholesky symbolic factorization was computed (it is reused
    /// while the object's topology epoch and fixed-node set stay the same).
    pub fn symbolic_factorizations(&self) -> u64 {
        self.implicit.symbolic_builds
    }

    /// The same workspace, with the windowed force pass of the semi-implicit step
    /// forced on (`Some(true)`, where the springs allow it), off (`Some(false)`), or
    /// chosen by size (`None`, the default: on from [`WINDOW_MIN_SPRINGS`] springs).
    /// Every choice gives the same bits.
    pub fn with_spring_window(mut self, policy: Option<bool>) -> Self {
        self.window_policy = policy;
        self
    }

    /// Whether the semi-implicit step of an object with `springs` springs takes the
    /// windowed pass (where its plan exists).
    pub(crate) fn use_window(&self, springs: usize) -> bool {
        self.window_policy.unwrap_or(springs >= WINDOW_MIN_SPRINGS)
    }

    /// Rebuilds the cached signed incidence (and the spring window's plan) when `key`
    /// (topology epoch and sizes) differs from the one it was built for; returns
    /// whether the incidence is usable.
    pub(crate) fn refresh_signed(
        &mut self,
        key: (u64, usize, usize, usize),
        node_springs: &crate::mesh::topology::Csr,
        endpoints: &[[u32; 2]],
    ) -> bool {
        if self.signed_key != Some(key) {
            self.signed_key = signed_incidence(node_springs, endpoints, &mut self.signed).then_some(key);
            self.window = SpringWindow::new(endpoints, node_springs.rows());
        }
        self.signed_key.is_some()
    }

    /// Grows the node buffers to `n` entries (no-op once they are big enough).
    pub(crate) fn ensure_nodes(&mut self, n: usize) {
        for b in [
            &mut self.xt,
            &mut self.vt,
            &mut self.dx,
            &mut self.dv,
            &mut self.f,
        ] {
            if b.len() != n {
                b.resize(n, Vec3::ZERO);
            }
        }
    }

    /// Saves `(x, v)` so a multi-object step can be undone.
    pub(crate) fn save(&mut self, x: &[Vec3], v: &[Vec3]) {
        self.snapshot_x.clear();
        self.snapshot_x.extend_from_slice(x);
        self.snapshot_v.clear();
        self.snapshot_v.extend_from_slice(v);
    }

    /// The state saved by the last `save`.
    pub(crate) fn saved(&self) -> (&[Vec3], &[Vec3]) {
        (&self.snapshot_x, &self.snapshot_v)
    }
}
