//! Steady-state simulation steps do not allocate: a counting global allocator over N
//! steps of `incise_core::sim::Simulation` on scenes where no cut happens (a surface and
//! a volume, a tool posed beside them and one resting on the surface, pushing), on one
//! and on two threads.
//!
//! This binary is the one place the workspace's `unsafe_code = "deny"` is lifted: a
//! `GlobalAlloc` must be an `unsafe impl`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use glam::{Quat, Vec3};
use incise_core::cut::CutParameters;
use incise_core::dynamics::{Integrator, IntegratorParameters};
use incise_core::mesh::{SpringMaterial, SurfaceBuilder, VolumeBuilder};
use incise_core::scene::{Scene, procedural};
use incise_core::sim::{LoadedScene, Needs, Pose, Simulation, ToolSpec};

/// Counts allocations (and reallocations) while `COUNTING` is on, from any thread.
struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is forwarded unchanged to `System`, which upholds `GlobalAlloc`'s
// contract; the counter is an atomic and never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded with the caller's layout (same contract).
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout (forwarded above).
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded with the caller's layout (same contract).
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: `ptr` came from this allocator with `layout` (the caller's contract).
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made while `f` runs.
fn allocations_in(f: impl FnOnce()) -> u64 {
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.store(true, Ordering::SeqCst);
    f();
    COUNTING.store(false, Ordering::SeqCst);
    ALLOCATIONS.load(Ordering::SeqCst) - before
}

fn material() -> SpringMaterial {
    SpringMaterial {
        stiffness: 2.0,
        damping: 0.002,
        breaking_force: 1e6,
        ..SpringMaterial::default()
    }
}

/// A 100 mm sheet held along two borders and a 10 mm tet block beside it, one scalpel.
fn simulation(threads: usize) -> Simulation {
    let mut scene = Scene::new(Integrator::SemiImplicitEuler, IntegratorParameters::with_dt(1e-3));
    let m = procedural::sheet(30, 30, 100.0, 100.0);
    let mut sheet = SurfaceBuilder::new(m.positions, m.triangles)
        .density(1e-4)
        .material(material())
        .build()
        .unwrap();
    sheet.fix_nodes_where(|x| x.y < 0.5 || x.y > 99.5);
    scene.add_object(sheet);
    let b = procedural::tet_block(6, 10.0);
    let positions = b
        .positions
        .iter()
        .map(|p| *p + Vec3::new(200.0, 0.0, 0.0))
        .collect();
    let mut block = VolumeBuilder::new(positions, b.tets)
        .density(1e-3)
        .material(material())
        .build()
        .unwrap();
    block.fix_nodes_where(|x| x.z < 0.5);
    scene.add_object(block);
    let loaded = LoadedScene {
        scene,
        names: vec!["sheet".into(), "block".into()],
        tools: vec![ToolSpec::new("scalpel", 20.0)],
        threads,
        needs: Needs::default(),
    };
    Simulation::new(loaded, CutParameters::default()).unwrap()
}

fn pose(x: f32, y: f32, z: f32) -> Pose {
    Pose {
        position: Vec3::new(x, y, z),
        orientation: Quat::IDENTITY,
    }
}

/// Warms `sim` up with the tool at `at` (buffers grow to size), then counts the
/// allocations of `steps` more steps with the tool held there, the loop running on the
/// simulation's pool (`Simulation::run`; a step handed over from another thread costs
/// rayon's injector one block per 63 steps).
fn steady_allocations(sim: &mut Simulation, at: impl Fn(usize) -> Pose + Sync, steps: usize) -> u64 {
    sim.run(|sim| {
        for k in 0..50 {
            sim.set_tool_pose(0, at(k)).unwrap();
            sim.step().unwrap();
        }
        allocations_in(|| {
            for k in 50..50 + steps {
                sim.set_tool_pose(0, at(k)).unwrap();
                sim.step().unwrap();
            }
        })
    })
}

#[test]
fn steady_state_simulation_steps_do_not_allocate() {
    for threads in [1, 2] {
        // The tool beside both objects: collision finds nothing.
        let mut sim = simulation(threads);
        let away = steady_allocations(&mut sim, |_| pose(50.0, 50.0, 200.0), 500);
        assert_eq!(
            away, 0,
            "{threads} thread(s), tool away: {away} allocations in 500 steps"
        );

        // The blade through the sheet, rocking 1 mm back and forth along its cutting
        // direction: it pushes (the breaking force is out of reach).
        let mut sim = simulation(threads);
        let rock = |k: usize| pose(50.0 + (k as f32 * 0.0628).sin(), 50.0, 5.0);
        let pushing = steady_allocations(&mut sim, rock, 500);
        let t = sim.totals();
        assert_eq!(t.primitives_cut, 0, "{t:?}");
        assert!(
            sim.tool_stats(0).unwrap().push_steps > 0,
            "the blade never touched the sheet"
        );
        assert_eq!(
            pushing, 0,
            "{threads} thread(s), tool pushing: {pushing} allocations in 500 steps"
        );
    }
}
