//! The rasteriser: orthographic projection fitted to the mesh, z-buffer, flat shading.

use glam::Vec3;

use super::{RenderOptions, RgbImage, View};

/// What to draw: triangles over positions, and which of them to highlight.
#[derive(Clone, Copy, Debug)]
pub struct Scene<'a> {
    /// Node positions.
    pub positions: &'a [Vec3],
    /// Triangles (any winding; both sides are lit).
    pub triangles: &'a [[u32; 3]],
    /// One entry per triangle: draw it in the cut colour.
    pub highlighted: &'a [bool],
}

/// Camera basis: forward (into the scene), right, up.
fn basis(view: View) -> (Vec3, Vec3, Vec3) {
    let (forward, up) = match view {
        View::Iso => (Vec3::new(-1.0, 1.0, -1.0).normalize(), Vec3::Z),
        View::Top => (Vec3::NEG_Z, Vec3::Y),
        View::Front => (Vec3::Y, Vec3::Z),
        View::Side => (Vec3::NEG_X, Vec3::Z),
    };
    let right = forward.cross(up).normalize();
    let up = right.cross(forward);
    (forward, right, up)
}

/// `color` scaled by `intensity` (clamped at 255).
fn shade(color: [u8; 3], intensity: f32) -> [f32; 3] {
    color.map(|c| (c as f32 * intensity).min(255.0))
}

/// Renders `scene` with `opts`.
pub fn render_scene(scene: &Scene<'_>, opts: &RenderOptions) -> RgbImage {
    let ss = opts.supersample.clamp(1, 4);
    let (w, h) = (opts.width.max(1) * ss, opts.height.max(1) * ss);
    let mut out = RgbImage::new(opts.width.max(1), opts.height.max(1), opts.background);
    let Some(camera) = Camera::fit(scene, opts.view, w, h) else {
        return out;
    };
    // Light from the camera's upper left; ambient + Lambert, two-sided.
    let light = (-camera.fwd + 0.6 * camera.up - 0.4 * camera.right).normalize();
    let (ambient, diffuse) = (0.28f32, 0.72f32);
    let mut frame = Frame {
        w,
        h,
        depth: vec![f32::INFINITY; (w * h) as usize],
        color: vec![opts.background.map(|c| c as f32); (w * h) as usize],
    };
    for (k, t) in scene.triangles.iter().enumerate() {
        let [a, b, c] = t.map(|i| scene.positions[i as usize]);
        let n = (b - a).cross(c - a).normalize_or_zero();
        let intensity = ambient + diffuse * n.dot(light).abs();
        let base = if scene.highlighted.get(k).copied().unwrap_or(false) {
            opts.cut_color
        } else {
            opts.base_color
        };
        let rgb = shade(base, intensity);
        frame.fill([camera.project(a), camera.project(b), camera.project(c)], rgb);
    }
    frame.downsample(ss, &mut out);
    out
}

/// The orthographic camera fitted to the drawn nodes of a `w` × `h` frame.
struct Camera {
    fwd: Vec3,
    right: Vec3,
    up: Vec3,
    /// Centre of the drawn nodes' box, in camera coordinates.
    centre: Vec3,
    /// Pixels per mesh unit.
    scale: f32,
    w: u32,
    h: u32,
}

impl Camera {
    /// The camera of `view` fitting the nodes the triangles use (92 % of the frame);
    /// `None` when no triangle is drawn.
    fn fit(scene: &Scene<'_>, view: View, w: u32, h: u32) -> Option<Self> {
        let (fwd, right, up) = basis(view);
        let used: Vec<Vec3> = scene
            .triangles
            .iter()
            .flat_map(|t| t.iter().map(|&i| scene.positions[i as usize]))
            .collect();
        if used.is_empty() {
            return None;
        }
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for &p in &used {
            let q = Vec3::new(p.dot(right), p.dot(up), p.dot(fwd));
            lo = lo.min(q);
            hi = hi.max(q);
        }
        let centre = (lo + hi) * 0.5;
        let extent = (hi - lo).max(Vec3::splat(1e-12));
        let scale = 0.92 * (w as f32 / extent.x).min(h as f32 / extent.y);
        Some(Self {
            fwd,
            right,
            up,
            centre,
            scale,
            w,
            h,
        })
    }

    /// `p` in pixels (x right, y down) and depth.
    #[inline]
    fn project(&self, p: Vec3) -> Vec3 {
        let q = Vec3::new(p.dot(self.right), p.dot(self.up), p.dot(self.fwd)) - self.centre;
        Vec3::new(
            self.w as f32 * 0.5 + q.x * self.scale,
            self.h as f32 * 0.5 - q.y * self.scale,
            q.z,
        )
    }
}

/// The supersampled frame: a z-buffer and the colour of each pixel.
struct Frame {
    w: u32,
    h: u32,
    depth: Vec<f32>,
    color: Vec<[f32; 3]>,
}

impl Frame {
    /// Fills the projected triangle `[pa, pb, pc]` with `rgb` where it is nearest (the
    /// scan loop is kept whole: it is the rasteriser's inner loop).
    fn fill(&mut self, [pa, pb, pc]: [Vec3; 3], rgb: [f32; 3]) {
        let (w, h) = (self.w, self.h);
        let area = (pb.x - pa.x) * (pc.y - pa.y) - (pb.y - pa.y) * (pc.x - pa.x);
        if area.abs() < 1e-12 || !area.is_finite() {
            return;
        }
        let x0 = pa.x.min(pb.x).min(pc.x).floor().max(0.0) as u32;
        let x1 = (pa.x.max(pb.x).max(pc.x).ceil().min(w as f32 - 1.0)).max(0.0) as u32;
        let y0 = pa.y.min(pb.y).min(pc.y).floor().max(0.0) as u32;
        let y1 = (pa.y.max(pb.y).max(pc.y).ceil().min(h as f32 - 1.0)).max(0.0) as u32;
        for y in y0..=y1 {
            let py = y as f32 + 0.5;
            for x in x0..=x1 {
                let px = x as f32 + 0.5;
                let w0 = ((pb.x - px) * (pc.y - py) - (pb.y - py) * (pc.x - px)) / area;
                let w1 = ((pc.x - px) * (pa.y - py) - (pc.y - py) * (pa.x - px)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * pa.z + w1 * pb.z + w2 * pc.z;
                let i = (y * w + x) as usize;
                if z < self.depth[i] {
                    self.depth[i] = z;
                    self.color[i] = rgb;
                }
            }
        }
    }

    /// Box-filters the frame down by `ss` into `out`.
    fn downsample(&self, ss: u32, out: &mut RgbImage) {
        let inv = 1.0 / (ss * ss) as f32;
        for oy in 0..out.height {
            for ox in 0..out.width {
                let mut acc = [0f32; 3];
                for sy in 0..ss {
                    for sx in 0..ss {
                        let c = self.color[((oy * ss + sy) * self.w + ox * ss + sx) as usize];
                        for k in 0..3 {
                            acc[k] += c[k];
                        }
                    }
                }
                out.pixels[(oy * out.width + ox) as usize] =
                    acc.map(|v| (v * inv).round().clamp(0.0, 255.0) as u8);
            }
        }
    }
}
