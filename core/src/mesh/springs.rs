//! The spring set and the spring laws.

use serde::{Deserialize, Serialize};

use crate::ids::{NodeId, SpringId};

/// How a spring's tension grows with its extension `d = l - l0`.
///
/// With stiffness `k` and rest length `l0`, the tension (positive when stretched) is:
/// - `Linear`: `k d`;
/// - `PiecewiseLinear { knee, ratio }`: `k d` while `|d| <= knee l0`, beyond it the
///   slope becomes `ratio k` (tissue stiffening past a strain `knee`);
/// - `Nonlinear { c }`: `k d (1 + c (d / l0)^2)` (cubic stiffening).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "law", rename_all = "snake_case")]
pub enum SpringLaw {
    /// Hooke's law. The default.
    #[default]
    Linear,
    /// Two slopes: `k` up to a strain `knee`, `ratio k` beyond.
    PiecewiseLinear {
        /// Strain at which the slope changes (default 0.1).
        knee: f32,
        /// Slope ratio beyond the knee (default 10).
        ratio: f32,
    },
    /// Cubic stiffening with coefficient `c` (default 1).
    Nonlinear {
        /// Coefficient of the cubic term.
        c: f32,
    },
}

impl SpringLaw {
    /// Whether this is [`SpringLaw::Linear`].
    #[inline]
    pub fn is_linear(self) -> bool {
        matches!(self, SpringLaw::Linear)
    }

    /// Tension for extension `d` of a spring with stiffness `k` and rest length `l0`.
    #[inline]
    pub fn tension(self, k: f32, l0: f32, d: f32) -> f32 {
        match self {
            SpringLaw::Linear => k * d,
            SpringLaw::PiecewiseLinear { knee, ratio } => {
                let lim = knee * l0;
                if d.abs() <= lim {
                    k * d
                } else {
                    let s = d.signum();
                    k * s * (lim + ratio * (d.abs() - lim))
                }
            }
            SpringLaw::Nonlinear { c } => {
                let e = if l0 > 0.0 { d / l0 } else { 0.0 };
                k * d * (1.0 + c * e * e)
            }
        }
    }

    /// Derivative of the tension with respect to the extension, `dT/dd`.
    #[inline]
    pub fn tangent(self, k: f32, l0: f32, d: f32) -> f32 {
        match self {
            SpringLaw::Linear => k,
            SpringLaw::PiecewiseLinear { knee, ratio } => {
                if d.abs() <= knee * l0 {
                    k
                } else {
                    ratio * k
                }
            }
            SpringLaw::Nonlinear { c } => {
                let e = if l0 > 0.0 { d / l0 } else { 0.0 };
                k * (1.0 + 3.0 * c * e * e)
            }
        }
    }
}

/// Material of a spring: stiffness, damping, law, and the breaking threshold a tool
/// must exceed to cut it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpringMaterial {
    /// Stiffness (N/m, or force per mesh unit); default 100.
    pub stiffness: f32,
    /// Damping along the spring (N s/m); default 0.5.
    pub damping: f32,
    /// Tension law; default linear.
    pub law: SpringLaw,
    /// Contact force above which a cutting edge cuts instead of pushing (N); default 1.
    pub breaking_force: f32,
}

impl Default for SpringMaterial {
    fn default() -> Self {
        Self {
            stiffness: 100.0,
            damping: 0.5,
            law: SpringLaw::Linear,
            breaking_force: 1.0,
        }
    }
}

/// The springs of one deformable object, stored as parallel columns.
///
/// # Invariants
/// Every column has `len()` entries; endpoints are distinct, valid node indices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SpringSet {
    endpoints: Vec<[u32; 2]>,
    rest_length: Vec<f32>,
    stiffness: Vec<f32>,
    damping: Vec<f32>,
    law: Vec<SpringLaw>,
    /// Springs whose law is not [`SpringLaw::Linear`] (kept by every mutation, so
    /// [`SpringSet::all_linear`] is O(1) and not a scan of the law column per step).
    nonlinear: usize,
}

impl SpringSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }
    /// Number of springs.
    #[inline]
    pub fn len(&self) -> usize {
        self.endpoints.len()
    }
    /// Whether there is no spring.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.endpoints.is_empty()
    }

    /// Appends a spring between `a` and `b` to every column.
    pub fn push(&mut self, a: NodeId, b: NodeId, rest_length: f32, material: &SpringMaterial) -> SpringId {
        let id = SpringId::new(self.len());
        self.endpoints.push([a.0, b.0]);
        self.rest_length.push(rest_length);
        self.stiffness.push(material.stiffness);
        self.damping.push(material.damping);
        self.law.push(material.law);
        self.nonlinear += usize::from(!material.law.is_linear());
        id
    }

    /// Removes spring `id` by moving the last spring into its slot (ids of the last
    /// spring change: callers rebuild the node→spring incidence).
    pub fn swap_remove(&mut self, id: SpringId) {
        let i = id.index();
        self.nonlinear -= usize::from(!self.law[i].is_linear());
        self.endpoints.swap_remove(i);
        self.rest_length.swap_remove(i);
        self.stiffness.swap_remove(i);
        self.damping.swap_remove(i);
        self.law.swap_remove(i);
    }

    /// Keeps only the springs for which `keep(id)` is true, preserving order (one pass
    /// over every column, in place).
    pub fn retain(&mut self, mut keep: impl FnMut(SpringId) -> bool) {
        let n = self.len();
        let mut w = 0;
        for r in 0..n {
            if keep(SpringId::new(r)) {
                if w != r {
                    self.endpoints[w] = self.endpoints[r];
                    self.rest_length[w] = self.rest_length[r];
                    self.stiffness[w] = self.stiffness[r];
                    self.damping[w] = self.damping[r];
                    self.law[w] = self.law[r];
                }
                w += 1;
            }
        }
        self.truncate(w);
        // Dropped laws were overwritten in place: count the kept ones afresh.
        self.nonlinear = self.law.iter().filter(|l| !l.is_linear()).count();
    }

    /// Removes the springs at index `len` and above.
    pub fn truncate(&mut self, len: usize) {
        let cut = self.law.get(len..).unwrap_or(&[]);
        self.nonlinear -= cut.iter().filter(|l| !l.is_linear()).count();
        self.endpoints.truncate(len);
        self.rest_length.truncate(len);
        self.stiffness.truncate(len);
        self.damping.truncate(len);
        self.law.truncate(len);
    }

    /// Endpoint node indices.
    #[inline]
    pub fn endpoints(&self) -> &[[u32; 2]] {
        &self.endpoints
    }
    /// Endpoints, mutable (a cut re-attaches springs to duplicated nodes).
    #[inline]
    pub fn endpoints_mut(&mut self) -> &mut [[u32; 2]] {
        &mut self.endpoints
    }
    /// Rest lengths.
    #[inline]
    pub fn rest_lengths(&self) -> &[f32] {
        &self.rest_length
    }
    /// Rest lengths, mutable.
    #[inline]
    pub fn rest_lengths_mut(&mut self) -> &mut [f32] {
        &mut self.rest_length
    }
    /// Stiffnesses.
    #[inline]
    pub fn stiffnesses(&self) -> &[f32] {
        &self.stiffness
    }
    /// Stiffnesses, mutable.
    #[inline]
    pub fn stiffnesses_mut(&mut self) -> &mut [f32] {
        &mut self.stiffness
    }
    /// Damping coefficients.
    #[inline]
    pub fn dampings(&self) -> &[f32] {
        &self.damping
    }
    /// Damping coefficients, mutable.
    #[inline]
    pub fn dampings_mut(&mut self) -> &mut [f32] {
        &mut self.damping
    }
    /// Laws.
    #[inline]
    pub fn laws(&self) -> &[SpringLaw] {
        &self.law
    }
    /// Sets the law of spring `id` (ignored when `id` is out of range).
    pub fn set_law(&mut self, id: SpringId, law: SpringLaw) {
        if let Some(l) = self.law.get_mut(id.index()) {
            self.nonlinear = self.nonlinear - usize::from(!l.is_linear()) + usize::from(!law.is_linear());
            *l = law;
        }
    }
    /// Whether every spring uses the linear law (lets kernels take a fast path). O(1):
    /// the count of non-linear springs is kept by every mutation.
    #[inline]
    pub fn all_linear(&self) -> bool {
        self.nonlinear == 0
    }

    /// Approximate heap bytes held by the columns.
    pub fn heap_bytes(&self) -> usize {
        self.endpoints.capacity() * 8
            + self.rest_length.capacity() * 12
            + self.law.capacity() * std::mem::size_of::<SpringLaw>()
    }
}
