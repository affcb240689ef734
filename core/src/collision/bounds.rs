//! Bounding volumes behind one trait: axis-aligned boxes ([`Aabb`]) and spheres ([`Sphere`]).
//!
//! Every test here is conservative: it may report an overlap that the exact narrow phase
//! then rejects, never the reverse (a small relative slack absorbs f32 rounding).

use std::fmt::Debug;

use glam::{Vec3, Vec3A, Vec4};

use super::narrow::closest_point_on_triangle;

/// Relative slack of the conservative overlap tests.
const SLACK: f32 = 1e-5;

/// A bounding volume of a BVH node.
pub trait BoundingVolume: Copy + Send + Sync + Debug + PartialEq + 'static {
    /// Short name for reports ("aabb", "sphere").
    const NAME: &'static str;
    /// The volume that bounds nothing (the identity of [`Self::merge`]).
    fn empty() -> Self;
    /// Whether this bounds nothing.
    fn is_empty(&self) -> bool;
    /// A volume bounding `points` (empty for no point).
    fn from_points(points: &[Vec3]) -> Self;
    /// A volume bounding both.
    fn merge(&self, other: &Self) -> Self;
    /// `column[n] = column[l].merge(&column[r])` (the refit's inner step; the same value,
    /// a type may compute it on the column's raw floats).
    #[inline(always)]
    fn merge_children(column: &mut [Self], n: usize, l: usize, r: usize) {
        column[n] = column[l].merge(&column[r]);
    }
    /// [`Self::merge_children`] without bounds checks (the refit's inner sweep over a plan
    /// whose nodes are all inside the column): the same value.
    ///
    /// # Safety
    /// `n`, `l` and `r` are less than `column.len()`.
    #[inline(always)]
    #[allow(unsafe_code)]
    unsafe fn merge_children_unchecked(column: &mut [Self], n: usize, l: usize, r: usize) {
        Self::merge_children(column, n, l, r);
    }
    /// Whether [`Self::with_column_scratch`] and [`Self::stream_copy`] are worth a large
    /// refit's while: then it sweeps each subtree into a per-thread scratch column that
    /// stays in cache and streams the result out, so the column is written without being
    /// read first.
    const STREAMS: bool = false;
    /// Runs `f` on a scratch column of `n` entries (the default allocates one).
    fn with_column_scratch(n: usize, f: &mut dyn FnMut(&mut [Self])) {
        f(&mut vec![Self::empty(); n]);
    }
    /// `dst.copy_from_slice(src)` (the same length), with stores that bypass the cache
    /// where a type can.
    fn stream_copy(src: &[Self], dst: &mut [Self]) {
        dst.copy_from_slice(src);
    }
    /// Whether `other` lies inside this, up to an absolute tolerance `tol`.
    fn contains(&self, other: &Self, tol: f32) -> bool;
    /// Whether this may overlap the box `[min, max]` (conservative).
    fn intersects_aabb(&self, min: Vec3, max: Vec3) -> bool;
    /// [`Self::intersects_aabb`] of a box prepared for many tests (the same answer).
    #[inline]
    fn intersects_box(&self, b: &PreparedBox) -> bool {
        self.intersects_aabb(b.min, b.max)
    }
    /// Whether this may overlap triangle `tri` (conservative; degenerate triangles allowed).
    fn intersects_triangle(&self, tri: &[Vec3; 3]) -> bool;
    /// [`Self::intersects_triangle`] of a triangle prepared for many tests (the same
    /// answer, or a more conservative one).
    #[inline]
    fn intersects_prepared(&self, tri: &PreparedTriangle) -> bool {
        self.intersects_triangle(&tri.tri)
    }
    /// Surface area, the measure of the SAH cost.
    fn surface_area(&self) -> f32;
    /// Axis-aligned box around this.
    fn to_aabb(&self) -> Aabb;
    /// Whether the bound of several primitives is the bound of the union of their nodes
    /// (so a leaf may list each of its nodes once); false: merged per primitive.
    const UNION_OF_POINTS: bool = false;
    /// The bound of a BVH leaf from its points, indices into `positions` (all in range):
    /// for [`Self::UNION_OF_POINTS`], one bound of them all; else groups of four, one per
    /// primitive (as [`Self::from_points`] of its nodes), merged. Empty for no point.
    #[inline]
    fn from_leaf_points(points: &[u32], positions: &[Vec3]) -> Self {
        let mut b = Self::empty();
        for q in points.chunks_exact(4) {
            let c = [q[0], q[1], q[2], q[3]].map(|i| positions.get(i as usize).copied().unwrap_or(Vec3::NAN));
            b = b.merge(&Self::from_points(&c));
        }
        b
    }
    /// [`Self::from_leaf_points`] of points that each have another position after them
    /// (so a type may read a point's coordinates and the float that follows with one wide
    /// load, without a bounds check): the same value.
    ///
    /// # Safety
    /// Every entry of `points` is less than `positions.len() - 1`.
    #[inline]
    #[allow(unsafe_code)]
    unsafe fn from_leaf_points_before_last(points: &[u32], positions: &[Vec3]) -> Self {
        Self::from_leaf_points(points, positions)
    }
}

/// An axis-aligned box `[min, max]`; empty when `min > max` on some axis.
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl Aabb {
    /// The box `[min, max]`.
    pub fn new(min: Vec3, max: Vec3) -> Self {
        Self { min, max }
    }
    /// Centre of the box.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
    /// Grows the box to hold `p`.
    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    /// Whether the box holds `p` (closed).
    pub fn contains_point(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

impl BoundingVolume for Aabb {
    const NAME: &'static str = "aabb";

    fn empty() -> Self {
        Self::new(Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY))
    }
    fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }
    fn from_points(points: &[Vec3]) -> Self {
        let mut b = Self::empty();
        for &p in points {
            b.grow(p);
        }
        b
    }
    #[inline]
    fn merge(&self, other: &Self) -> Self {
        Self::new(self.min.min(other.min), self.max.max(other.max))
    }
    /// On the column as floats (`[min, max]`, six a box), through
    /// [`Self::merge_children_unchecked`] once the three indices are checked: one
    /// arithmetic for both.
    #[inline(always)]
    fn merge_children(column: &mut [Self], n: usize, l: usize, r: usize) {
        let len = column.len();
        assert!(
            n < len && l < len && r < len,
            "merge of {l} and {r} into {n} in a column of {len}"
        );
        // SAFETY: the three indices were just checked against the column's length.
        #[allow(unsafe_code)]
        unsafe {
            Self::merge_children_unchecked(column, n, l, r)
        };
    }
    /// Each child read as a 16-byte and an 8-byte load, one `minps` and one `maxps`, two
    /// stores (where the `Vec3` fields cost a load and a shuffle each). `minps`/`maxps`
    /// pick as `Vec3::min`/`max` do lane by lane (`a < b ? a : b`, NaN included), so the
    /// bits are those of [`Self::merge`].
    #[inline(always)]
    #[allow(unsafe_code)]
    unsafe fn merge_children_unchecked(column: &mut [Self], n: usize, l: usize, r: usize) {
        let c = column.as_mut_ptr().cast::<f32>();
        // Each box is read as floats 0..4 and 4..6, the two pieces it is written in, so a
        // parent merged right after its child reads the child's stores back whole (a load
        // spanning two stores waits for them to reach the cache).
        // SAFETY: the caller guarantees `n`, `l`, `r` < `column.len()`; an `Aabb` is six
        // `f32`s (`#[repr(C)]`, `Pod`), so floats `6 i .. 6 i + 6` lie in the column.
        let load = |i: usize| unsafe {
            let p = c.add(6 * i);
            let q = Vec4::from_array(p.cast::<[f32; 4]>().read_unaligned());
            let t = p.add(4).cast::<[f32; 2]>().read_unaligned();
            // `hi`: max x, y, z in lanes 1..4 (lane 0 not used).
            (q, Vec4::new(q.w, q.w, t[0], t[1]))
        };
        let ((la, ha), (lb, hb)) = (load(l), load(r));
        let (lo, hi) = (la.min(lb), ha.max(hb));
        // SAFETY: as above.
        unsafe {
            let p = c.add(6 * n);
            p.cast::<[f32; 4]>().write_unaligned([lo.x, lo.y, lo.z, hi.y]);
            p.add(4).cast::<[f32; 2]>().write_unaligned([hi.z, hi.w]);
        }
    }
    const STREAMS: bool = true;
    fn with_column_scratch(n: usize, f: &mut dyn FnMut(&mut [Self])) {
        thread_local! {
            /// Each thread's scratch column (kept: a subtree's fits the core's cache).
            static SCRATCH: std::cell::RefCell<Vec<Aabb>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        SCRATCH.with_borrow_mut(|v| {
            if v.len() < n {
                v.resize(n, Aabb::empty());
            }
            f(&mut v[..n]);
        });
    }
    /// Non-temporal 16-byte stores (`movntps`) for the 16-byte-aligned body, plain stores
    /// for the ends, then a store fence so that the boxes are visible to any thread that
    /// synchronises with this one afterwards. The bits are copied unchanged.
    fn stream_copy(src: &[Self], dst: &mut [Self]) {
        let (src, dst): (&[f32], &mut [f32]) = (bytemuck::cast_slice(src), bytemuck::cast_slice_mut(dst));
        let n = src.len().min(dst.len());
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_loadu_ps, _mm_sfence, _mm_stream_ps};
            let head = ((16 - (dst.as_ptr() as usize) % 16) % 16 / 4).min(n);
            dst[..head].copy_from_slice(&src[..head]);
            let body = (n - head) / 4 * 4;
            let (s, d) = (
                src[head..head + body].as_ptr(),
                dst[head..head + body].as_mut_ptr(),
            );
            for i in (0..body).step_by(4) {
                // SAFETY: `i + 4 <= body`, so both four-float ranges lie in the slices
                // just taken; `d + i` is 16-byte aligned (`head` floats past `dst`'s start
                // align it, and `i` is a multiple of 4 floats), as `_mm_stream_ps` needs.
                #[allow(unsafe_code)]
                unsafe {
                    _mm_stream_ps(d.add(i), _mm_loadu_ps(s.add(i)));
                }
            }
            // Non-temporal stores are weakly ordered: fence them before anything after.
            // SAFETY: SSE is part of the x86_64 baseline.
            #[allow(unsafe_code)]
            unsafe {
                _mm_sfence()
            };
            dst[head + body..n].copy_from_slice(&src[head + body..n]);
        }
        #[cfg(not(target_arch = "x86_64"))]
        dst[..n].copy_from_slice(&src[..n]);
    }
    fn contains(&self, other: &Self, tol: f32) -> bool {
        other.is_empty() || (other.min.cmpge(self.min - tol).all() && other.max.cmple(self.max + tol).all())
    }
    #[inline]
    fn intersects_aabb(&self, min: Vec3, max: Vec3) -> bool {
        self.min.cmple(max).all() && self.max.cmpge(min).all()
    }
    /// On the box as six floats: two overlapping 16-byte loads, `(min, max.x)` against
    /// `(b.max, +∞)` and `(min.z, max)` against `(−∞, b.min)`, one mask. The two extra
    /// lanes compare `max.x ≤ +∞` and `min.z ≥ −∞`, false only for a NaN that the lanes
    /// of [`Self::intersects_aabb`] (`max.x ≥ b.min.x`, `min.z ≤ b.max.z`) already reject,
    /// so the answer is its answer.
    #[inline(always)]
    fn intersects_box(&self, b: &PreparedBox) -> bool {
        let f: &[f32; 6] = bytemuck::cast_ref(self);
        let lo = Vec4::new(f[0], f[1], f[2], f[3]);
        let hi = Vec4::new(f[2], f[3], f[4], f[5]);
        (lo.cmple(b.upper) & hi.cmpge(b.lower)).all()
    }
    #[inline]
    fn intersects_triangle(&self, tri: &[Vec3; 3]) -> bool {
        let tmin = tri[0].min(tri[1]).min(tri[2]);
        let tmax = tri[0].max(tri[1]).max(tri[2]);
        if !self.intersects_aabb(tmin, tmax) {
            return false;
        }
        // Separating axis along the triangle normal (the box axes were tested above).
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        let c = self.center();
        let h = (self.max - self.min) * 0.5;
        let r = n.abs().dot(h);
        let dist = n.dot(c - tri[0]);
        let slack = SLACK * (r + n.length() * (c - tri[0]).length()) + f32::MIN_POSITIVE;
        dist.abs() <= r + slack
    }
    #[inline]
    fn intersects_prepared(&self, t: &PreparedTriangle) -> bool {
        if !self.intersects_box(&t.bounds) {
            return false;
        }
        // The triangle's normal (the box axes were tested above); the slack bounds the
        // rounding of the products compared, far beyond f32's. The nine box × edge axes
        // of a full separating-axis test culled no node on the benchmark sweeps (nodes
        // visited unchanged) and cost more than they saved, so they are not tested.
        //
        // In lanes: the centre `c = (min + max)·0.5`, the half extent `h = (max − min)·0.5`,
        // and the three dot products `n_abs·h`, `n·c`, `n_abs·|c|` side by side, each
        // summed `(x + y) + z` as `Vec3::dot` sums: the values of the scalar expressions,
        // bit for bit.
        let f: &[f32; 6] = bytemuck::cast_ref(self);
        // `min` and `max` in lanes 0–2 (the box test's loads; lane 3 is not summed).
        let (min, hi) = (
            Vec4::new(f[0], f[1], f[2], f[3]),
            Vec4::new(f[2], f[3], f[4], f[5]),
        );
        let max = Vec4::new(hi.y, hi.z, hi.w, hi.x);
        let c = (min + max) * 0.5;
        let h = (max - min) * 0.5;
        let (p1, p2, p3) = (t.n_abs * h, t.n * c, t.n_abs * c.abs());
        let sum = Vec4::new(p1.x, p2.x, p3.x, 0.0)
            + Vec4::new(p1.y, p2.y, p3.y, 0.0)
            + Vec4::new(p1.z, p2.z, p3.z, 0.0);
        let (r, dist) = (sum.x, sum.y - t.n_dot);
        // Rejected only beyond the bound (a NaN passes, as before).
        if dist.abs() > r + SLACK * (r + sum.z + t.n_mag) + f32::MIN_POSITIVE {
            return false;
        }
        true
    }
    fn surface_area(&self) -> f32 {
        if self.is_empty() {
            return 0.0;
        }
        let e = self.max - self.min;
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }
    fn to_aabb(&self) -> Aabb {
        *self
    }
    const UNION_OF_POINTS: bool = true;
    #[inline]
    fn from_leaf_points(points: &[u32], positions: &[Vec3]) -> Self {
        // One 16-byte load per point where a fourth float follows it (its lane is ignored:
        // `Vec3A` arithmetic never lets it reach x, y or z), the 12-byte load for the last
        // position.
        let flat: &[f32] = bytemuck::cast_slice(positions);
        let (lo, hi) = leaf_lanes(points, |i| {
            let i = i as usize;
            match flat.get(3 * i..3 * i + 4) {
                Some(q) => Vec3A::from_vec4(Vec4::from_slice(q)),
                None => positions.get(i).map_or(Vec3A::NAN, |&p| Vec3A::from(p)),
            }
        });
        Self::new(lo.into(), hi.into())
    }
    /// Every point with one unchecked 16-byte load (the refit's sweep over a plan whose
    /// points all precede the last position: no bounds check, no branch per point).
    #[inline]
    #[allow(unsafe_code)]
    unsafe fn from_leaf_points_before_last(points: &[u32], positions: &[Vec3]) -> Self {
        let flat: *const f32 = positions.as_ptr().cast();
        let (lo, hi) = leaf_lanes(points, |i| {
            // SAFETY: the caller guarantees `i + 1 < positions.len()`, so the four floats
            // from `3 i` (the point and the x of the next one) lie inside `positions`.
            let q = unsafe { flat.add(3 * i as usize).cast::<[f32; 4]>().read_unaligned() };
            Vec3A::from_vec4(Vec4::from_array(q))
        });
        Self::new(lo.into(), hi.into())
    }
}

impl Aabb {
    /// [`BoundingVolume::intersects_prepared`] in scalars, as it was written before the
    /// lanes (its reference: the same answers).
    #[cfg(test)]
    pub(crate) fn intersects_prepared_reference(&self, t: &PreparedTriangle) -> bool {
        if !self.intersects_aabb(t.bounds.min, t.bounds.max) {
            return false;
        }
        let (n, n_abs) = (t.n.truncate(), t.n_abs.truncate());
        let c = self.center();
        let h = (self.max - self.min) * 0.5;
        let r = n_abs.dot(h);
        let dist = n.dot(c) - t.n_dot;
        if dist.abs() > r + SLACK * (r + n_abs.dot(c.abs()) + t.n_mag) + f32::MIN_POSITIVE {
            return false;
        }
        true
    }
}

/// The lower and upper corners of the box of `points`, each read by `at` (`Vec3A` lanes
/// whose fourth is not used).
#[inline(always)]
fn leaf_lanes(points: &[u32], at: impl Fn(u32) -> Vec3A) -> (Vec3A, Vec3A) {
    // Min/max are exact, so the box is the same for any point order. Two accumulator
    // pairs halve the min/max dependency chains.
    let (mut lo, mut hi) = ([Vec3A::INFINITY; 2], [Vec3A::NEG_INFINITY; 2]);
    let pairs = points.chunks_exact(2);
    let rest = pairs.remainder();
    for q in pairs {
        let (p0, p1) = (at(q[0]), at(q[1]));
        lo = [lo[0].min(p0), lo[1].min(p1)];
        hi = [hi[0].max(p0), hi[1].max(p1)];
    }
    for &i in rest {
        let p = at(i);
        lo[0] = lo[0].min(p);
        hi[0] = hi[0].max(p);
    }
    (lo[0].min(lo[1]), hi[0].max(hi[1]))
}

/// A ball of centre `center` and radius `radius`; empty when the radius is negative.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    /// Centre.
    pub center: Vec3,
    /// Radius (negative for the empty sphere).
    pub radius: f32,
}

impl BoundingVolume for Sphere {
    const NAME: &'static str = "sphere";

    fn empty() -> Self {
        Self {
            center: Vec3::ZERO,
            radius: -1.0,
        }
    }
    fn is_empty(&self) -> bool {
        // NaN radii count as non-empty so that the tests below stay conservative.
        self.radius < 0.0
    }
    fn from_points(points: &[Vec3]) -> Self {
        if points.is_empty() {
            return Self::empty();
        }
        let center = Aabb::from_points(points).center();
        let r2 = points
            .iter()
            .map(|p| p.distance_squared(center))
            .fold(0.0, f32::max);
        Self {
            center,
            radius: r2.sqrt() * (1.0 + SLACK),
        }
    }
    fn merge(&self, other: &Self) -> Self {
        if self.is_empty() {
            return *other;
        }
        if other.is_empty() {
            return *self;
        }
        let d = other.center - self.center;
        let dist = d.length();
        if dist + other.radius <= self.radius {
            return *self;
        }
        if dist + self.radius <= other.radius {
            return *other;
        }
        let radius = (dist + self.radius + other.radius) * 0.5;
        let center = self.center + d * ((radius - self.radius) / dist);
        Self {
            center,
            radius: radius * (1.0 + SLACK),
        }
    }
    fn contains(&self, other: &Self, tol: f32) -> bool {
        other.is_empty() || self.center.distance(other.center) + other.radius <= self.radius + tol
    }
    #[inline]
    fn intersects_aabb(&self, min: Vec3, max: Vec3) -> bool {
        if self.is_empty() {
            return false;
        }
        let q = self.center.clamp(min, max);
        q.distance_squared(self.center) <= self.radius * self.radius
    }
    #[inline]
    fn intersects_triangle(&self, tri: &[Vec3; 3]) -> bool {
        if self.is_empty() {
            return false;
        }
        let (q, _) = closest_point_on_triangle(self.center, tri);
        let r = self.radius * (1.0 + SLACK) + SLACK * self.center.abs().max_element();
        q.distance_squared(self.center) <= r * r
    }
    fn surface_area(&self) -> f32 {
        if self.is_empty() {
            0.0
        } else {
            4.0 * std::f32::consts::PI * self.radius * self.radius
        }
    }
    fn to_aabb(&self) -> Aabb {
        Aabb::new(self.center - self.radius, self.center + self.radius)
    }
}

/// A triangle prepared for many box tests ([`BoundingVolume::intersects_prepared`]): its
/// box and its normal, computed once per query instead of once per node (no square root
/// per node).
#[derive(Clone, Copy, Debug)]
pub struct PreparedTriangle {
    /// The triangle.
    pub tri: [Vec3; 3],
    bounds: PreparedBox,
    /// The normal `(t[1] − t[0]) × (t[2] − t[0])` and its absolute value (fourth lane 0).
    n: Vec4,
    n_abs: Vec4,
    n_dot: f32,
    n_mag: f32,
}

impl PreparedTriangle {
    /// Prepares `tri` (degenerate triangles allowed: their normal vanishes and separates
    /// nothing).
    pub fn new(tri: [Vec3; 3]) -> Self {
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        let n_abs = n.abs();
        Self {
            tri,
            bounds: PreparedBox::new(tri[0].min(tri[1]).min(tri[2]), tri[0].max(tri[1]).max(tri[2])),
            n: n.extend(0.0),
            n_abs: n_abs.extend(0.0),
            n_dot: n.dot(tri[0]),
            n_mag: n_abs.dot(tri[0].abs()),
        }
    }
}

/// A box `[min, max]` prepared for many overlap tests ([`BoundingVolume::intersects_box`]):
/// its corners, and the lanes [`Aabb`]'s test compares a box's six floats with.
#[derive(Clone, Copy, Debug)]
pub struct PreparedBox {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
    /// `(max.x, max.y, max.z, +∞)`: bounds of a box's `(min.x, min.y, min.z, max.x)`.
    upper: Vec4,
    /// `(−∞, min.x, min.y, min.z)`: bounds of a box's `(min.z, max.x, max.y, max.z)`.
    lower: Vec4,
}

impl PreparedBox {
    /// Prepares the box `[min, max]`.
    pub fn new(min: Vec3, max: Vec3) -> Self {
        Self {
            min,
            max,
            upper: max.extend(f32::INFINITY),
            lower: Vec4::new(f32::NEG_INFINITY, min.x, min.y, min.z),
        }
    }
}
