//! The reference problems: a sheet hanging to static equilibrium, a block oscillating
//! after release, and a stiff sheet whose springs differ in stiffness by 1e4.

use glam::Vec3;
use incise_core::mesh::{DeformableObject, SpringMaterial, SurfaceBuilder, VolumeBuilder};
use incise_core::scene::procedural::{sheet, tet_block};

/// One reference problem: an object, its load and how long it runs.
#[derive(Clone, Debug)]
pub struct Problem {
    /// Short name (`hanging_sheet`, `oscillating_block`, `stiff_sheet`).
    pub name: &'static str,
    /// One sentence saying what the problem is.
    pub description: &'static str,
    /// The object at its initial state.
    pub object: DeformableObject,
    /// Gravity (mesh units / s²).
    pub gravity: Vec3,
    /// Viscous drag (1/s).
    pub drag: f32,
    /// Simulated time (s).
    pub duration: f64,
    /// Largest spring stiffness over the smallest.
    pub stiffness_ratio: f64,
    /// Whether the end state is a static equilibrium (quasi-static methods apply).
    pub equilibrium: bool,
}

impl Problem {
    /// A time step scale: `2 / ω` with `ω²` a Gershgorin bound of `M⁻¹K`.
    pub fn dt_scale(&self) -> f32 {
        let n = self.object.nodes();
        let s = self.object.springs();
        let mut sum = vec![0.0f64; n.len()];
        for (i, &[a, b]) in s.endpoints().iter().enumerate() {
            sum[a as usize] += s.stiffnesses()[i] as f64;
            sum[b as usize] += s.stiffnesses()[i] as f64;
        }
        let w2 = (0..n.len())
            .filter(|&i| n.inv_masses()[i] > 0.0)
            .map(|i| 2.0 * sum[i] * n.inv_masses()[i] as f64)
            .fold(0.0, f64::max);
        (2.0 / w2.sqrt()) as f32
    }
}

fn hanging_sheet(cells: usize, stiffness: impl Fn(Vec3) -> f32) -> DeformableObject {
    let m = sheet(cells, cells, 1.0, 1.0);
    let mut obj = SurfaceBuilder::new(m.positions, m.triangles)
        .material(SpringMaterial {
            stiffness: 1e3,
            damping: 0.05,
            ..Default::default()
        })
        .density(1.0)
        .build()
        .expect("procedural sheet is valid");
    let x = obj.nodes().positions().to_vec();
    let ends = obj.springs().endpoints().to_vec();
    for (k, e) in obj.springs_mut().stiffnesses_mut().iter_mut().zip(ends) {
        *k = stiffness((x[e[0] as usize] + x[e[1] as usize]) * 0.5);
    }
    obj.fix_nodes_where(|p| p.y > 1.0 - 1e-6);
    obj
}

/// The three reference problems, in report order (smaller and shorter with `quick`).
pub fn problems(quick: bool) -> Vec<Problem> {
    let cells = if quick { 4 } else { 8 };
    vec![
        hanging_sheet_problem(cells),
        oscillating_block(quick),
        stiff_sheet(cells, quick),
    ]
}

/// `hanging_sheet`: a sheet of `cells`² cells with k = 1e3 settling under gravity.
fn hanging_sheet_problem(cells: usize) -> Problem {
    Problem {
        name: "hanging_sheet",
        description: "1x1 sheet fixed along its top edge, hanging under gravity (in its plane) to static equilibrium",
        object: hanging_sheet(cells, |_| 1e3),
        gravity: Vec3::new(0.0, -9.81, 0.0),
        drag: 20.0,
        duration: 1.0,
        stiffness_ratio: 1.0,
        equilibrium: true,
    }
}

/// `oscillating_block`: a free tet block (2³ cells with `quick`, else 3³), stretched and
/// sheared, released.
fn oscillating_block(quick: bool) -> Problem {
    let n = if quick { 2 } else { 3 };
    let m = tet_block(n, 1.0);
    let mut block = VolumeBuilder::new(m.positions, m.tets)
        .material(SpringMaterial {
            stiffness: 1e3,
            damping: 0.0,
            ..Default::default()
        })
        .density(1e3)
        .build()
        .expect("procedural block is valid");
    for p in block.nodes_mut().positions_mut() {
        p.z *= 1.1;
        p.x += 0.05 * p.z;
    }
    Problem {
        name: "oscillating_block",
        description: "free tet block stretched 10 % and sheared, released with no gravity and no damping",
        object: block,
        gravity: Vec3::ZERO,
        drag: 0.0,
        duration: if quick { 0.5 } else { 1.0 },
        stiffness_ratio: 1.0,
        equilibrium: false,
    }
}

/// `stiff_sheet`: the hanging sheet with springs 1e4 times stiffer on its right half.
fn stiff_sheet(cells: usize, quick: bool) -> Problem {
    Problem {
        name: "stiff_sheet",
        description: "hanging sheet whose left half has springs of k = 1e2 and right half k = 1e6 (ratio 1e4)",
        object: hanging_sheet(cells, |c| if c.x < 0.5 { 1e2 } else { 1e6 }),
        gravity: Vec3::new(0.0, -9.81, 0.0),
        drag: 20.0,
        duration: if quick { 0.1 } else { 0.2 },
        stiffness_ratio: 1e4,
        equilibrium: false,
    }
}
