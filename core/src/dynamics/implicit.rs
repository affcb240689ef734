//! Linearised backward Euler: `(M − dt D − dt² K) Δv = dt (f + dt K v)`, then
//! `v += Δv; x += dt v`.
//!
//! `K` is the spring stiffness with its geometric part clamped to stay negative
//! semi-definite (`K_s = k' n nᵀ + max(T, 0)/l (I − n nᵀ)` per spring), and `D` the
//! damping along springs plus the viscous drag, so the system matrix is symmetric
//! positive definite. Fixed (inverse mass 0) nodes are pinned: `Δv = 0` there. Per
//! spring the system block is `H_s = α n nᵀ + β I` with `α = dt²(k' − g) + dt c`,
//! `β = dt² g`.
//!
//! Two solvers: matrix-free Jacobi-preconditioned conjugate gradients ([`solve_cg`],
//! parallel on the caller's pool, deterministic reductions), and a faer sparse
//! Cholesky on the free degrees of freedom ([`solve_cholesky`]) whose symbolic
//! factorization is cached until the topology epoch or the fixed-node set changes.

use faer::Side;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::dynamics::error::Rejection;
use crate::dynamics::forces::{ForceModel, ForceRun, NODE_CHUNK, State, accumulate_forces, mobile};
use crate::dynamics::integrator::{ForceAccumulation, IntegratorParameters};

/// Per-spring linearisation and the Cholesky cache of one object.
#[derive(Debug, Default)]
pub struct ImplicitWorkspace {
    n: Vec<Vec3>,
    alpha: Vec<f32>,
    beta: Vec<f32>,
    k_alpha: Vec<f32>,
    k_beta: Vec<f32>,
    rhs: Vec<Vec3>,
    dv: Vec<Vec3>,
    r: Vec<Vec3>,
    z: Vec<Vec3>,
    p: Vec<Vec3>,
    q: Vec<Vec3>,
    precond: Vec<Vec3>,
    partials: Vec<f64>,
    cholesky: Option<CholeskyCache>,
    pub(crate) symbolic_builds: u64,
}

/// What an implicit solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveReport {
    /// CG iterations (0 for Cholesky).
    pub iterations: u32,
    /// Final relative residual (CG), or 0.
    pub residual: f32,
    /// Whether CG reached its tolerance (always true for Cholesky).
    pub converged: bool,
    /// Whether the cached Cholesky symbolic factorization was reused.
    pub symbolic_reused: bool,
}

#[derive(Debug)]
struct CholeskyCache {
    key: (u64, usize, usize, u64),
    free_index: Vec<u32>,
    pattern: SymbolicSparseColMat<u32>,
    symbolic: SymbolicLlt<u32>,
    /// Per spring: rank of the higher free endpoint among the lower one's upper
    /// neighbours, or `u32::MAX` when an end is pinned.
    spring_block: Vec<u32>,
    values: Vec<f64>,
    rhs: Vec<f64>,
}

/// Fills the per-spring blocks for the state `(x)` and time step `dt`.
fn linearise(model: &ForceModel<'_>, x: &[Vec3], dt: f32, iw: &mut ImplicitWorkspace) {
    let m = model.endpoints().len();
    for b in [&mut iw.alpha, &mut iw.beta, &mut iw.k_alpha, &mut iw.k_beta] {
        b.resize(m, 0.0);
    }
    iw.n.resize(m, Vec3::ZERO);
    for (s, &[a, b]) in model.endpoints().iter().enumerate() {
        let d = x[b as usize] - x[a as usize];
        let l = d.length();
        let (l0, _, c) = model.material(s);
        let (t, kt) = model.tension_tangent(s, l - l0);
        let (n, g) = if l > 0.0 {
            (d / l, t.max(0.0) / l)
        } else {
            (Vec3::ZERO, kt)
        };
        let dt2 = dt * dt;
        iw.n[s] = n;
        iw.k_alpha[s] = dt2 * (kt - g);
        iw.k_beta[s] = dt2 * g;
        iw.alpha[s] = dt2 * (kt - g) + dt * c;
        iw.beta[s] = dt2 * g;
    }
}

/// `Σ_s (a_s (n_s·u) n_s + b_s u)` over node `i`'s springs, `u = y_i − mob_j y_j`.
#[inline(always)]
fn spring_sum(
    model: &ForceModel<'_>,
    iw: &ImplicitWorkspace,
    y: &[Vec3],
    w: &[f32],
    i: usize,
    use_k: bool,
) -> Vec3 {
    let (aa, bb) = if use_k {
        (&iw.k_alpha, &iw.k_beta)
    } else {
        (&iw.alpha, &iw.beta)
    };
    let mut acc = Vec3::ZERO;
    let iu = i as u32;
    for &s in model.row(i) {
        let s = s as usize;
        let [a, b] = model.endpoints()[s];
        let j = (a ^ b ^ iu) as usize;
        let u = y[i] - y[j] * mobile(w[j]);
        let n = iw.n[s];
        acc += n * (aa[s] * n.dot(u)) + u * bb[s];
    }
    acc
}

/// Right-hand side `dt f − dt² K v` (zero at pinned nodes) into `iw.rhs`.
fn build_rhs(
    model: &ForceModel<'_>,
    f: &[Vec3],
    v: &[Vec3],
    w: &[f32],
    dt: f32,
    iw: &mut ImplicitWorkspace,
    pool: &rayon::ThreadPool,
) {
    let mut rhs = std::mem::take(&mut iw.rhs);
    rhs.resize(f.len(), Vec3::ZERO);
    let iwr = &*iw;
    pool.install(|| {
        rhs.par_chunks_mut(NODE_CHUNK).enumerate().for_each(|(c, rc)| {
            for (k, r) in rc.iter_mut().enumerate() {
                let i = c * NODE_CHUNK + k;
                *r = (f[i] * dt - spring_sum(model, iwr, v, w, i, true)) * mobile(w[i]);
            }
        })
    });
    iw.rhs = rhs;
}

/// Diagonal coefficient of node `i`: `m_i (1 + dt drag)`.
#[inline(always)]
fn mass_term(model: &ForceModel<'_>, i: usize, dt: f32) -> f32 {
    model.masses()[i] * (1.0 + dt * model.drag())
}

/// Deterministic parallel dot product (fixed chunks, partial sums added in order).
fn dot(a: &[Vec3], b: &[Vec3], partials: &mut Vec<f64>, pool: &rayon::ThreadPool) -> f64 {
    pool.install(|| {
        a.par_chunks(NODE_CHUNK)
            .zip(b.par_chunks(NODE_CHUNK))
            .map(|(x, y)| {
                x.iter()
                    .zip(y)
                    .map(|(p, q)| p.as_dvec3().dot(q.as_dvec3()))
                    .sum::<f64>()
            })
            .collect_into_vec(partials)
    });
    partials.iter().sum()
}

/// Computes forces at the state, then `Δv` by preconditioned CG, and commits.
pub fn solve_cg(
    model: &ForceModel<'_>,
    method: ForceAccumulation,
    mut s: State<'_>,
    p: &IntegratorParameters,
    iw: &mut ImplicitWorkspace,
    scratch: &mut crate::dynamics::forces::ForceScratch,
    pool: &rayon::ThreadPool,
) -> Result<SolveReport, Rejection> {
    linearise_at(model, ForceRun { method, pool }, &mut s, p.dt, iw, scratch)?;
    let cg = CgContext {
        model,
        w: s.w,
        dt: p.dt,
        pool,
    };
    cg.set_up(iw, s.x.len());
    let report = cg.iterate(iw, p);
    commit_velocity_change(s, &iw.dv, p.dt).map(|()| report)
}

/// The set-up both solvers share: forces at the state into `s.f` (rejected where not
/// finite), the per-spring linearisation and the right-hand side.
fn linearise_at(
    model: &ForceModel<'_>,
    run: ForceRun<'_>,
    s: &mut State<'_>,
    dt: f32,
    iw: &mut ImplicitWorkspace,
    scratch: &mut crate::dynamics::forces::ForceScratch,
) -> Result<(), Rejection> {
    if let Some(i) = accumulate_forces(model, run, s.x, s.v, s.f, scratch, |_, f, _, _| f.is_finite()) {
        return Err(Rejection::at(i, "force"));
    }
    linearise(model, s.x, dt, iw);
    build_rhs(model, s.f, s.v, s.w, dt, iw, run.pool);
    Ok(())
}

/// What the CG iterations read besides the workspace: the model, the inverse masses,
/// the time step and the pool.
#[derive(Clone, Copy)]
struct CgContext<'a> {
    model: &'a ForceModel<'a>,
    w: &'a [f32],
    dt: f32,
    pool: &'a rayon::ThreadPool,
}

impl CgContext<'_> {
    /// Sizes the CG columns for `n` nodes, fills the Jacobi preconditioner and starts
    /// from `Δv = 0`, `r = rhs`.
    fn set_up(&self, iw: &mut ImplicitWorkspace, n: usize) {
        for b in [
            &mut iw.dv,
            &mut iw.r,
            &mut iw.z,
            &mut iw.p,
            &mut iw.q,
            &mut iw.precond,
        ] {
            b.resize(n, Vec3::ZERO);
        }
        self.precondition(iw, n);
        iw.dv.iter_mut().for_each(|d| *d = Vec3::ZERO);
        iw.r.copy_from_slice(&iw.rhs);
    }

    /// Jacobi preconditioner (inverse of the diagonal, 1 at pinned nodes).
    fn precondition(&self, iw: &mut ImplicitWorkspace, n: usize) {
        let (model, w) = (self.model, self.w);
        for i in 0..n {
            let mut d = Vec3::splat(mass_term(model, i, self.dt));
            for &sp in model.row(i) {
                let sp = sp as usize;
                let nn = iw.n[sp];
                d += nn * nn * iw.alpha[sp] + Vec3::splat(iw.beta[sp]);
            }
            iw.precond[i] = if w[i] > 0.0 && d.min_element() > 0.0 {
                d.recip()
            } else {
                Vec3::ONE
            };
        }
    }

    /// The CG iterations, until the residual is below `p.cg_tolerance` of the
    /// right-hand side's norm, `p.cg_max_iterations`, or a direction of no positive
    /// curvature; a zero or non-finite right-hand side leaves `Δv = 0`.
    fn iterate(&self, iw: &mut ImplicitWorkspace, p: &IntegratorParameters) -> SolveReport {
        let pool = self.pool;
        let b_norm = dot(&iw.rhs, &iw.rhs, &mut iw.partials, pool).sqrt();
        let mut report = SolveReport {
            converged: true,
            ..Default::default()
        };
        if !(b_norm > 0.0 && b_norm.is_finite()) {
            return report;
        }
        let mut rz = self.first_direction(iw);
        let tol = p.cg_tolerance as f64 * b_norm;
        let mut res = b_norm;
        report.converged = false;
        for it in 0..p.cg_max_iterations {
            let Some(alpha) = self.step_length(iw, rz) else {
                break;
            };
            self.advance(iw, alpha);
            res = dot(&iw.r, &iw.r, &mut iw.partials, pool).sqrt();
            report.iterations = it + 1;
            if res <= tol {
                report.converged = true;
                break;
            }
            rz = self.next_direction(iw, rz);
        }
        report.residual = (res / b_norm) as f32;
        report
    }

    /// `z = M⁻¹ r`, `p = z`; returns `r·z`.
    fn first_direction(&self, iw: &mut ImplicitWorkspace) -> f64 {
        for i in 0..iw.r.len() {
            iw.z[i] = iw.r[i] * iw.precond[i];
        }
        iw.p.copy_from_slice(&iw.z);
        dot(&iw.r, &iw.z, &mut iw.partials, self.pool)
    }

    /// `q = A p` and the step length `r·z / p·q`, or `None` where `p·q` is not
    /// positive.
    fn step_length(&self, iw: &mut ImplicitWorkspace, rz: f64) -> Option<f32> {
        apply(self.model, iw, self.w, self.dt, self.pool);
        let pq = dot(&iw.p, &iw.q, &mut iw.partials, self.pool);
        if pq.is_nan() || pq <= 0.0 {
            return None;
        }
        Some((rz / pq) as f32)
    }

    /// `Δv += α p`, `r −= α q`, `z = M⁻¹ r`.
    fn advance(&self, iw: &mut ImplicitWorkspace, alpha: f32) {
        for i in 0..iw.dv.len() {
            iw.dv[i] += iw.p[i] * alpha;
            iw.r[i] -= iw.q[i] * alpha;
            iw.z[i] = iw.r[i] * iw.precond[i];
        }
    }

    /// `p = z + β p` with `β = r·z / rz` (the previous `r·z`); returns the new `r·z`.
    fn next_direction(&self, iw: &mut ImplicitWorkspace, rz: f64) -> f64 {
        let rz_new = dot(&iw.r, &iw.z, &mut iw.partials, self.pool);
        let beta = (rz_new / rz) as f32;
        for i in 0..iw.p.len() {
            iw.p[i] = iw.z[i] + iw.p[i] * beta;
        }
        rz_new
    }
}

/// `q = A p` (matrix-free, gathered per node on the pool).
fn apply(model: &ForceModel<'_>, iw: &mut ImplicitWorkspace, w: &[f32], dt: f32, pool: &rayon::ThreadPool) {
    let mut q = std::mem::take(&mut iw.q);
    let iwr = &*iw;
    pool.install(|| {
        q.par_chunks_mut(NODE_CHUNK).enumerate().for_each(|(c, qc)| {
            for (k, out) in qc.iter_mut().enumerate() {
                let i = c * NODE_CHUNK + k;
                *out = if w[i] > 0.0 {
                    iwr.p[i] * mass_term(model, i, dt) + spring_sum(model, iwr, &iwr.p, w, i, false)
                } else {
                    iwr.p[i]
                };
            }
        })
    });
    iw.q = q;
}

/// `v += Δv; x += dt v` at mobile nodes, after checking the result is finite.
fn commit_velocity_change(s: State<'_>, dv: &[Vec3], dt: f32) -> Result<(), Rejection> {
    for i in 0..s.x.len() {
        let m = mobile(s.w[i]);
        let vn = s.v[i] + dv[i] * m;
        if !vn.is_finite() {
            return Err(Rejection::at(i, "velocity"));
        }
        if !(s.x[i] + vn * (dt * m)).is_finite() {
            return Err(Rejection::at(i, "position"));
        }
    }
    for i in 0..s.x.len() {
        let m = mobile(s.w[i]);
        s.v[i] += dv[i] * m;
        s.x[i] += s.v[i] * (dt * m);
    }
    Ok(())
}

fn mobility_hash(w: &[f32]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for (i, &wi) in w.iter().enumerate() {
        if wi <= 0.0 {
            h = (h ^ i as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// Builds the lower-triangular CSC pattern over the free DOFs and its symbolic
/// Cholesky factorization.
fn build_cache(
    model: &ForceModel<'_>,
    w: &[f32],
    key: (u64, usize, usize, u64),
) -> Result<CholeskyCache, String> {
    let (free_index, nf) = free_indices(w);
    let upper = upper_neighbours(model, &free_index, nf);
    let dofs = 3 * nf as usize;
    let (col_ptr, row_idx) = lower_pattern(&upper, dofs);
    let spring_block = spring_blocks(model, &free_index, &upper);
    let nnz = row_idx.len();
    let pattern = SymbolicSparseColMat::new_checked(dofs, dofs, col_ptr, None, row_idx);
    let symbolic = SymbolicLlt::try_new(pattern.as_ref(), Side::Lower).map_err(|e| format!("{e:?}"))?;
    Ok(CholeskyCache {
        key,
        free_index,
        pattern,
        symbolic,
        spring_block,
        values: vec![0.0; nnz],
        rhs: vec![0.0; dofs],
    })
}

/// Per node, its rank among the free (positive inverse mass) nodes, or `u32::MAX`
/// when pinned; and the number of free nodes.
fn free_indices(w: &[f32]) -> (Vec<u32>, u32) {
    let n = w.len();
    let mut free_index = vec![u32::MAX; n];
    let mut nf = 0u32;
    for i in 0..n {
        if w[i] > 0.0 {
            free_index[i] = nf;
            nf += 1;
        }
    }
    (free_index, nf)
}

/// Upper neighbours (higher free index) of every free node, sorted, unique.
fn upper_neighbours(model: &ForceModel<'_>, free_index: &[u32], nf: u32) -> Vec<Vec<u32>> {
    let mut upper: Vec<Vec<u32>> = vec![Vec::new(); nf as usize];
    for &[a, b] in model.endpoints() {
        let (fa, fb) = (free_index[a as usize], free_index[b as usize]);
        if fa != u32::MAX && fb != u32::MAX {
            let (lo, hi) = if fa < fb { (fa, fb) } else { (fb, fa) };
            upper[lo as usize].push(hi);
        }
    }
    for u in &mut upper {
        u.sort_unstable();
        u.dedup();
    }
    upper
}

/// The lower-triangular CSC pattern `(col_ptr, row_idx)` over `dofs` DOFs: per free
/// node's three columns, its diagonal block's lower part, then its upper neighbours'
/// blocks.
fn lower_pattern(upper: &[Vec<u32>], dofs: usize) -> (Vec<u32>, Vec<u32>) {
    let mut col_ptr: Vec<u32> = Vec::with_capacity(dofs + 1);
    let mut row_idx: Vec<u32> = Vec::new();
    col_ptr.push(0);
    for (fi, up) in upper.iter().enumerate() {
        for a in 0..3u32 {
            for b in a..3 {
                row_idx.push(3 * fi as u32 + b);
            }
            for &j in up {
                row_idx.extend([3 * j, 3 * j + 1, 3 * j + 2]);
            }
            col_ptr.push(row_idx.len() as u32);
        }
    }
    (col_ptr, row_idx)
}

/// Per spring, the rank of the higher free endpoint among the lower one's upper
/// neighbours, or `u32::MAX` when an end is pinned.
fn spring_blocks(model: &ForceModel<'_>, free_index: &[u32], upper: &[Vec<u32>]) -> Vec<u32> {
    model
        .endpoints()
        .iter()
        .map(|&[a, b]| {
            let (fa, fb) = (free_index[a as usize], free_index[b as usize]);
            if fa == u32::MAX || fb == u32::MAX || fa == fb {
                return u32::MAX;
            }
            let (lo, hi) = if fa < fb { (fa, fb) } else { (fb, fa) };
            upper[lo as usize]
                .binary_search(&hi)
                .map_or(u32::MAX, |r| r as u32)
        })
        .collect()
}

/// Computes forces at the state, assembles the free-DOF system, factors it with the
/// cached symbolic Cholesky (rebuilt when `epoch` or the fixed set changes), solves
/// and commits.
pub fn solve_cholesky(
    model: &ForceModel<'_>,
    run: ForceRun<'_>,
    mut s: State<'_>,
    p: &IntegratorParameters,
    epoch: u64,
    iw: &mut ImplicitWorkspace,
    scratch: &mut crate::dynamics::forces::ForceScratch,
) -> Result<SolveReport, Rejection> {
    let (pool, dt, n) = (run.pool, p.dt, s.x.len());
    linearise_at(model, run, &mut s, dt, iw, scratch)?;
    let key = (epoch, n, model.endpoints().len(), mobility_hash(s.w));
    let reused = ensure_cache(model, s.w, key, iw, pool)?;
    cholesky_dv(model, s.w, dt, n, iw, pool)?;
    commit_velocity_change(s, &iw.dv, dt).map(|()| SolveReport {
        iterations: 0,
        residual: 0.0,
        converged: true,
        symbolic_reused: reused,
    })
}

/// Keeps the cached pattern and symbolic factorization when `key` matches, else
/// rebuilds them (on the pool); returns whether it was reused.
fn ensure_cache(
    model: &ForceModel<'_>,
    w: &[f32],
    key: (u64, usize, usize, u64),
    iw: &mut ImplicitWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<bool, Rejection> {
    let reused = iw.cholesky.as_ref().is_some_and(|c| c.key == key);
    if !reused {
        iw.cholesky = None;
        let cache = pool
            .install(|| build_cache(model, w, key))
            .map_err(|e| Rejection::solver("symbolic", e))?;
        iw.cholesky = Some(cache);
        iw.symbolic_builds += 1;
    }
    Ok(reused)
}

/// Assembles the free-DOF system into the cache, factors and solves it, and scatters
/// the solution over the `n` nodes into `iw.dv` (0 at pinned nodes).
fn cholesky_dv(
    model: &ForceModel<'_>,
    w: &[f32],
    dt: f32,
    n: usize,
    iw: &mut ImplicitWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<(), Rejection> {
    let ImplicitWorkspace {
        n: dirs,
        alpha,
        beta,
        rhs,
        dv,
        cholesky,
        ..
    } = iw;
    let cache = cholesky.as_mut().expect("cache was just built");
    assemble(model, w, dt, dirs, alpha, beta, cache);
    cache.gather_rhs(&rhs[..n]);
    cache.factor_solve(pool)?;
    cache.scatter(dv, n);
    Ok(())
}

impl CholeskyCache {
    /// The right-hand side of the free nodes, in f64, into `self.rhs`.
    fn gather_rhs(&mut self, rhs: &[Vec3]) {
        for (i, r) in rhs.iter().enumerate() {
            let fi = self.free_index[i];
            if fi != u32::MAX {
                let r = r.as_dvec3();
                self.rhs[3 * fi as usize..3 * fi as usize + 3].copy_from_slice(&r.to_array());
            }
        }
    }

    /// Factors the assembled values with the cached symbolic factorization and solves
    /// in place of `self.rhs` (on the pool).
    fn factor_solve(&mut self, pool: &rayon::ThreadPool) -> Result<(), Rejection> {
        let mat = SparseColMatRef::new(self.pattern.as_ref(), &self.values);
        let llt = pool
            .install(|| Llt::try_new_with_symbolic(self.symbolic.clone(), mat, Side::Lower))
            .map_err(|e| Rejection::solver("numeric", format!("{e:?}")))?;
        let len = self.rhs.len();
        use faer::linalg::solvers::Solve;
        let rhs_mat = faer::MatMut::from_column_major_slice_mut(&mut self.rhs, len, 1);
        pool.install(|| llt.solve_in_place(rhs_mat));
        Ok(())
    }

    /// The solution over `n` nodes into `dv` (0 at pinned nodes).
    fn scatter(&self, dv: &mut Vec<Vec3>, n: usize) {
        dv.resize(n, Vec3::ZERO);
        for i in 0..n {
            let fi = self.free_index[i];
            dv[i] = if fi == u32::MAX {
                Vec3::ZERO
            } else {
                let o = 3 * fi as usize;
                DVec3::new(self.rhs[o], self.rhs[o + 1], self.rhs[o + 2]).as_vec3()
            };
        }
    }

    /// Index in `values` of entry (row `3 fi + b`, column `3 fi + a`), `b >= a`, of
    /// free node `fi`'s diagonal block.
    #[inline]
    fn diag_at(&self, fi: usize, a: usize, b: usize) -> usize {
        self.pattern.col_ptr()[3 * fi + a] as usize + (b - a)
    }
}

/// Fills the numeric values of the cached pattern: the mass diagonal, then each
/// spring's blocks.
fn assemble(
    model: &ForceModel<'_>,
    w: &[f32],
    dt: f32,
    dirs: &[Vec3],
    alpha: &[f32],
    beta: &[f32],
    cache: &mut CholeskyCache,
) {
    cache.values.iter_mut().for_each(|v| *v = 0.0);
    for i in 0..w.len() {
        let fi = cache.free_index[i];
        if fi != u32::MAX {
            let m = mass_term(model, i, dt) as f64;
            for a in 0..3 {
                let at = cache.diag_at(fi as usize, a, a);
                cache.values[at] += m;
            }
        }
    }
    for (s, &ends) in model.endpoints().iter().enumerate() {
        let n = dirs[s].as_dvec3();
        let (al, be) = (alpha[s] as f64, beta[s] as f64);
        let h = |r: usize, c: usize| al * n[r] * n[c] + if r == c { be } else { 0.0 };
        cache.add_spring(s, ends, h);
    }
}

impl CholeskyCache {
    /// Adds spring `s` (endpoints `[a, b]`, block entries `h(r, c)`) to the values: `H`
    /// on the diagonal blocks of its free ends, `−H` on the off-diagonal block.
    fn add_spring(&mut self, s: usize, [a, b]: [u32; 2], h: impl Fn(usize, usize) -> f64) {
        let (fa, fb) = (self.free_index[a as usize], self.free_index[b as usize]);
        for f in [fa, fb] {
            if f != u32::MAX {
                for c in 0..3 {
                    for r in c..3 {
                        let at = self.diag_at(f as usize, c, r);
                        self.values[at] += h(r, c);
                    }
                }
            }
        }
        let rank = self.spring_block[s];
        if rank != u32::MAX {
            let lo = fa.min(fb) as usize;
            for c in 0..3 {
                let base = self.pattern.col_ptr()[3 * lo + c] as usize + (3 - c) + 3 * rank as usize;
                for r in 0..3 {
                    self.values[base + r] -= h(r, c);
                }
            }
        }
    }
}
