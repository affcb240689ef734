//! Embedding Incise: a simulator's own loop drives `incise-core` alone (no CLI, no IPC).
//!
//! It builds a scene in code (a 100 mm sheet held along two borders and one scalpel),
//! then, as a host application would once per frame: sets the tool's pose, steps, and
//! reads the force model a haptic device would render. The blade is lowered through the
//! sheet and drawn across it, so it first pushes, then cuts.
//!
//! ```sh
//! cargo run --release -p incise-core --example embed
//! ```
//!
//! `cargo test` runs it too (`[[example]] test = true` in `core/Cargo.toml`): the test
//! checks what the loop printed it did.

use glam::{Quat, Vec3};
use incise_core::cut::CutParameters;
use incise_core::dynamics::{Fallback, Integrator, IntegratorParameters};
use incise_core::mesh::{SpringMaterial, SurfaceBuilder};
use incise_core::scene::{Scene, procedural};
use incise_core::sim::{LoadedScene, Needs, Pose, Simulation, ToolSpec};

/// What the host's loop saw.
#[derive(Debug, Default)]
struct Summary {
    steps: u64,
    primitives_cut: usize,
    steps_touching: u64,
    steps_cutting: u64,
    max_force: f32,
    mass_before: f64,
    mass_after: f64,
}

fn build() -> Simulation {
    let mut parameters = IntegratorParameters::with_dt(1e-3);
    parameters.viscous_drag = 20.0;
    let mut scene = Scene::new(Integrator::SemiImplicitEuler, parameters);
    scene.set_gravity(Vec3::ZERO);
    scene.set_fallback(Fallback::RECOMMENDED);
    let mesh = procedural::sheet(40, 40, 100.0, 100.0);
    let material = SpringMaterial {
        stiffness: 2.0,
        damping: 0.002,
        breaking_force: 0.3,
        ..SpringMaterial::default()
    };
    let mut sheet = SurfaceBuilder::new(mesh.positions, mesh.triangles)
        .density(1e-4)
        .material(material)
        .build()
        .expect("a generated sheet is well formed");
    sheet.fix_nodes_where(|x| x.y < 0.5 || x.y > 99.5);
    scene.add_object(sheet);
    let loaded = LoadedScene {
        scene,
        names: vec!["sheet".into()],
        tools: vec![ToolSpec::new("scalpel", 20.0)],
        threads: 1,
        needs: Needs::default(),
    };
    Simulation::new(loaded, CutParameters::default()).expect("one scalpel, one thread")
}

/// The host's loop: lower the blade at (10, 50), then draw it along +x to x = 90.
fn run() -> Summary {
    let mut sim = build();
    let mass = |sim: &Simulation| -> f64 {
        sim.scene().objects()[0]
            .nodes()
            .masses()
            .iter()
            .map(|&m| f64::from(m))
            .sum()
    };
    let mut s = Summary {
        mass_before: mass(&sim),
        ..Summary::default()
    };
    let (lower, draw) = (100, 800);
    for k in 0..lower + draw {
        let z = if k < lower {
            25.0 - 15.0 * k as f32 / lower as f32
        } else {
            10.0
        };
        let x = if k < lower {
            10.0
        } else {
            10.0 + 80.0 * (k - lower) as f32 / draw as f32
        };
        let pose = Pose {
            position: Vec3::new(x, 50.0, z),
            orientation: Quat::IDENTITY,
        };
        sim.set_tool_pose(0, pose).expect("a finite unit pose");
        if let Err(e) = sim.step() {
            eprintln!("step {k} rejected: {e}");
            break;
        }
        let f = sim.force(0).expect("tool 0 exists");
        s.steps_touching += u64::from(f.touching);
        s.steps_cutting += u64::from(f.cutting);
        s.max_force = s.max_force.max(Vec3::from_array(f.f0).length());
    }
    // The tool is withdrawn: the cut records still open are re-meshed.
    sim.finish();
    s.steps = sim.totals().steps;
    s.primitives_cut = sim.totals().primitives_cut;
    s.mass_after = mass(&sim);
    let t = &sim.totals().stage_seconds;
    println!(
        "{} steps: {} primitives cut, {} steps touching, {} cutting, max |F| {:.3} N, mass {:.6} -> {:.6}",
        s.steps,
        s.primitives_cut,
        s.steps_touching,
        s.steps_cutting,
        s.max_force,
        s.mass_before,
        s.mass_after
    );
    println!(
        "stage seconds: collision {:.4} (refit {:.4}), cut {:.4}, dynamics {:.4}, force model {:.4}",
        t.collision, t.refit, t.cut, t.dynamics, t.force_model
    );
    s
}

fn main() {
    run();
}

#[test]
fn the_embedded_loop_pushes_then_cuts_and_conserves_mass() {
    let s = run();
    assert_eq!(s.steps, 900);
    assert!(s.steps_touching > 0, "{s:?}");
    assert!(s.steps_cutting > 0, "{s:?}");
    assert!(s.primitives_cut > 20, "{s:?}");
    assert!(s.max_force > 0.0 && s.max_force <= 0.3 * 1.01, "{s:?}");
    assert!(
        (s.mass_after - s.mass_before).abs() <= 1e-9 * s.mass_before,
        "{s:?}"
    );
}
