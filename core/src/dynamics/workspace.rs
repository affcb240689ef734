//! Scratch memory of the dynamics kernels: sized once, reused every step.

use glam::Vec3;

use crate::dynamics::forces::{SignedIncidence, SpringWindow, signed_incidence};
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
    pub(crate) signed: SignedIncidence,
    pub(crate) signed_key: Option<(u64, usize, usize, usize)>,
    /// The windowed force pass's plan, built with the signed incidence (None when the
    /// springs are not sorted by lower endpoint), and whether the semi-implicit step
    /// uses it (off by default: measured no faster on the development VM).
    pub(crate) window: Option<SpringWindow>,
    pub(crate) window_on: bool,
}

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

    /// The same workspace, with the windowed force pass of the semi-implicit step on
    /// (where the springs are sorted by lower endpoint) or off (the default). Both give
    /// the same bits; see `docs/bench/history/dynamics.md` ("The windowed force pass", and
    /// the windowed step beside the fused one under "a transposed 4-lane spring kernel") for
    /// when it pays.
    pub fn with_spring_window(mut self, on: bool) -> Self {
        self.window_on = on;
        self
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
