//! The prefilter of a swept query: a sweep prepared for many primitives, with the
//! conservative plane tests (and the per-node codes the batched narrow phase shares) that
//! let the exact tests skip features lying strictly on one side of the swept surface.

use glam::{DVec3, Vec3, Vec4};

use super::narrow::{SweepPairs, SweptEdge, d};

/// Relative margin of the f32 prefilter: far above f32 rounding of the plane tests.
pub(super) const MARGIN: f32 = 1e-4;

/// The bits of [`SweepTest::node_code`]: the positive sides of the first three planes of
/// [`SweepTest::node_code`]'s lanes in bits 0–2, their negative sides in bits 3–5 (the
/// order of its two lane masks), then the end caps.
pub(crate) mod code {
    /// Strictly on the positive side of T0's plane (`SweepTest::sides_fast` +1).
    pub(crate) const T0_POS: u8 = 1;
    /// Strictly on the positive side of T1's plane.
    pub(crate) const T1_POS: u8 = 2;
    /// Strictly on the positive side of the plane through the active line.
    pub(crate) const LINE_POS: u8 = 4;
    /// Strictly on the negative side of T0's plane.
    pub(crate) const T0_NEG: u8 = 8;
    /// Strictly on the negative side of T1's plane.
    pub(crate) const T1_NEG: u8 = 16;
    /// Strictly on the negative side of the plane through the active line.
    pub(crate) const LINE_NEG: u8 = 32;
    /// Strictly before `a1` along the active edge.
    pub(crate) const BEFORE: u8 = 64;
    /// Strictly beyond `b1` along the active edge.
    pub(crate) const BEYOND: u8 = 128;
    /// The bits of the active-edge filter (see [`super::SweepTest::codes_apart`]).
    pub(crate) const ACTIVE_EDGE: u8 = LINE_POS | LINE_NEG | BEFORE | BEYOND;
}

/// A sweep prepared for many primitives: the planes of its two triangles, used to skip
/// the exact tests of features that lie strictly on one side (with a margin), so the
/// prefilter never drops a hit the exact test would report.
#[derive(Clone, Copy, Debug)]
pub struct SweepTest {
    /// The sweep.
    pub sweep: SweptEdge,
    origin: [Vec3; 2],
    normal: [Vec3; 2],
    scale: [f32; 2],
    /// The sweep's quad edges prepared for the exact edge tests.
    pub(crate) pairs: SweepPairs,
    /// The active edge at t, in f64.
    pub(crate) a1: DVec3,
    pub(crate) b1: DVec3,
    /// Planes bounding the active edge at t (see [`Self::codes_apart`]): one
    /// through its line (normal `w × e_k`, `w = b1 − a1`, `e_k` the axis most along T1's
    /// normal, so the plane stands across T1's), and the end caps (normal `w`, at `a1` and
    /// at `b1`).
    segment_normal: [Vec3; 2],
    /// The prefilter margin of each of `segment_normal` (at least `MARGIN·|normal|`).
    segment_scale: [f32; 2],
    /// Four of [`Self::node_code`]'s planes side by side, one a lane: T0's, T1's, the one
    /// through the active line and the start cap (at `a1`, normal `w`): their origins'
    /// and normals' x, y and z, and their margin scales.
    lane_origin: [Vec4; 3],
    lane_normal: [Vec4; 3],
    lane_scale: Vec4,
}

impl SweepTest {
    /// Prepares `sweep`.
    pub fn new(sweep: &SweptEdge) -> Self {
        let [t0, t1] = sweep.triangles();
        let plane = |t: [Vec3; 3]| {
            let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
            (t[0], e1.cross(e2), MARGIN * e1.length() * e2.length())
        };
        let (o0, n0, s0) = plane(t0);
        let (o1, n1, s1) = plane(t1);
        // `w × e_k` is computed exactly (its components are ± those of `w`, or 0), so the
        // plane holds the line `a1 + t·w` exactly, whatever `e_k` is (a degenerate T1 only
        // makes it a weaker filter). A zero `w` gives zero normals: nothing is filtered.
        let w = sweep.b1 - sweep.a1;
        let m = w.cross(Vec3::AXES[n1.abs().max_position()]);
        let lw = w.length();
        let (a1, sl) = (sweep.a1, MARGIN * lw);
        let lanes = |f: fn(Vec3) -> f32, p: [Vec3; 4]| Vec4::new(f(p[0]), f(p[1]), f(p[2]), f(p[3]));
        let axes: [fn(Vec3) -> f32; 3] = [|v| v.x, |v| v.y, |v| v.z];
        Self {
            lane_origin: axes.map(|f| lanes(f, [o0, o1, a1, a1])),
            lane_normal: axes.map(|f| lanes(f, [n0, n1, m, w])),
            lane_scale: Vec4::new(s0, s1, sl, sl),
            sweep: *sweep,
            origin: [o0, o1],
            normal: [n0, n1],
            scale: [s0, s1],
            pairs: SweepPairs::new(sweep),
            a1: d(sweep.a1),
            b1: d(sweep.b1),
            segment_normal: [m, w],
            segment_scale: [sl, sl],
        }
    }

    /// Side of `x` against both triangle planes: +1 / −1 when strictly beyond the margin,
    /// 0 when close (must be tested exactly).
    #[inline]
    pub(crate) fn sides(&self, x: Vec3) -> [i8; 2] {
        let mut out = [0; 2];
        for k in 0..2 {
            let r = x - self.origin[k];
            let d = self.normal[k].dot(r);
            let m = self.scale[k] * r.length() + f32::MIN_POSITIVE;
            out[k] = if d > m {
                1
            } else if d < -m {
                -1
            } else {
                0
            };
        }
        out
    }

    /// [`Self::sides`] without a square root: the margin uses `|r|₁ ≥ |r|₂`, so it is at
    /// least as wide (as conservative), and a point strictly beyond it is strictly beyond
    /// the other.
    #[cfg(test)]
    pub(crate) fn sides_fast(&self, x: Vec3) -> [i8; 2] {
        let mut out = [0; 2];
        for k in 0..2 {
            let r = x - self.origin[k];
            let d = self.normal[k].dot(r);
            let m = self.scale[k] * r.abs().element_sum() + f32::MIN_POSITIVE;
            out[k] = (d > m) as i8 - (d < -m) as i8;
        }
        out
    }

    /// The active-edge filter's bits of one point: [`code::LINE_POS`] /
    /// [`code::LINE_NEG`] when strictly on one side (beyond the margin, as
    /// [`Self::sides_fast`]) of the plane through the active edge's line, [`code::BEFORE`]
    /// when strictly before `a1` along `w`, [`code::BEYOND`] when strictly beyond `b1`.
    #[cfg(test)]
    fn active_edge_code(&self, x: Vec3) -> u8 {
        let (a1, b1) = (self.sweep.a1, self.sweep.b1);
        let ([n, w], [sn, sw]) = (self.segment_normal, self.segment_scale);
        let (r, rb) = (x - a1, x - b1);
        let (l, lb) = (r.abs().element_sum(), rb.abs().element_sum());
        let (dn, mn) = (n.dot(r), sn * l + f32::MIN_POSITIVE);
        let pos = dn > mn;
        let neg = dn < -mn;
        let before = w.dot(r) < -(sw * l + f32::MIN_POSITIVE);
        let beyond = w.dot(rb) > sw * lb + f32::MIN_POSITIVE;
        (pos as u8 * code::LINE_POS)
            | (neg as u8 * code::LINE_NEG)
            | (before as u8 * code::BEFORE)
            | (beyond as u8 * code::BEYOND)
    }

    /// Everything the batched narrow phase's filters need to know of one point, in one byte
    /// (see [`code`]): its sides against both triangle planes (`sides_fast`) and the
    /// bits of `active_edge_code`. A function of the point alone, so a mesh node's
    /// code is computed once per query and shared by every primitive around it.
    ///
    /// Four planes are tested side by side, one a lane (`lane_*`: T0's, T1's, the active
    /// line's, the start cap's), each lane with the float operations of the scalar tests in
    /// their order (`(rx·nx + ry·ny) + rz·nz`, `(|rx| + |ry|) + |rz|`, no fused products),
    /// so the bits are those of `node_code_reference` (a test-only reference); the end cap
    /// at `b1` is the scalar test of `active_edge_code`.
    #[inline]
    pub(crate) fn node_code(&self, x: Vec3) -> u8 {
        let [ox, oy, oz] = self.lane_origin;
        let [nx, ny, nz] = self.lane_normal;
        let (rx, ry, rz) = (
            Vec4::splat(x.x) - ox,
            Vec4::splat(x.y) - oy,
            Vec4::splat(x.z) - oz,
        );
        let d = rx * nx + ry * ny + rz * nz;
        let m = self.lane_scale * (rx.abs() + ry.abs() + rz.abs()) + Vec4::splat(f32::MIN_POSITIVE);
        // Lanes 0–2 positive (the start cap's positive side means nothing), lanes 0–3
        // negative (the start cap's negative side: before `a1`).
        let pos = d.cmpgt(m).bitmask() & 7;
        let neg = d.cmplt(-m).bitmask();
        let (w, sw) = (self.segment_normal[1], self.segment_scale[1]);
        let rb = x - self.sweep.b1;
        let beyond = w.dot(rb) > sw * rb.abs().element_sum() + f32::MIN_POSITIVE;
        (pos | (neg << 3)) as u8 | (beyond as u8 * code::BEYOND)
    }

    /// [`Self::node_code`] one plane at a time (its reference: the same bits).
    #[cfg(test)]
    pub(crate) fn node_code_reference(&self, x: Vec3) -> u8 {
        let [s0, s1] = self.sides_fast(x);
        let side = |s: i8, pos: u8, neg: u8| ((s > 0) as u8 * pos) | ((s < 0) as u8 * neg);
        side(s0, code::T0_POS, code::T0_NEG) | side(s1, code::T1_POS, code::T1_NEG) | self.active_edge_code(x)
    }

    /// Whether the active edge at t surely meets none of the convex hull of `points`: all of
    /// them lie strictly on one side (beyond the margin, as [`Self::sides_fast`]) of a plane
    /// through its line, before `a1` or beyond `b1`. Conservative: `false` whenever the
    /// exact face tests could report a pierce. (The batched narrow phase reads the same
    /// bits from the corners' [`Self::node_code`]s, see [`Self::codes_apart`].)
    #[cfg(test)]
    pub(crate) fn misses_active_edge(&self, points: &[Vec3]) -> bool {
        points
            .iter()
            .fold(code::ACTIVE_EDGE, |all, &x| all & self.active_edge_code(x))
            != 0
    }

    /// [`Self::edge_may_cross`] on two [`Self::node_code`]s: false only when both ends lie
    /// strictly on one side of both triangle planes.
    #[inline]
    pub(crate) fn codes_may_cross(a: u8, b: u8) -> bool {
        let both = a & b;
        both & (code::T0_POS | code::T0_NEG) == 0 || both & (code::T1_POS | code::T1_NEG) == 0
    }

    /// Whether a primitive whose corners have the [`Self::node_code`]s ANDed into `all`
    /// surely keeps apart from the active edge at t: all corners strictly on one side of
    /// T1's plane (which holds the active edge), all strictly on one side of the plane through
    /// the active line, all before `a1` or all beyond `b1` (see `active_edge_code`).
    #[inline]
    pub(crate) fn codes_apart(all: u8) -> bool {
        all & (code::T1_POS | code::T1_NEG | code::ACTIVE_EDGE) != 0
    }

    /// Whether an edge with endpoint sides `a`, `b` may cross the swept surface.
    #[inline]
    pub(crate) fn edge_may_cross(a: [i8; 2], b: [i8; 2]) -> bool {
        !(a[0] != 0 && a[0] == b[0] && a[1] != 0 && a[1] == b[1])
    }
}
