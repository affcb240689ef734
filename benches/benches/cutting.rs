//! Cutting benches: the trade ε controls (element quality against path accuracy), the
//! primitives created per primitive cut (beside the paper's Tables 6 and 8), and the time
//! per re-mesh.
//!
//! `cargo bench -p incise-benches --bench cutting -- --warm-up-time 1 --measurement-time 3`
//! prints the tables first (sheet strokes, then the real liver surface when
//! `../shared/data` or `data/` has it), then times one stroke with criterion.

use std::path::PathBuf;
use std::time::Duration;

use criterion::{BatchSize, Criterion, criterion_group};
use glam::{Quat, Vec3};
use incise_core::cut::volume::{VolumeCutter, created_tet_quality, sweep_hits_volume, volume_components};
use incise_core::cut::{CutParameters, Scalpel, SurfaceCutter, components};
use incise_core::mesh::VolumeBuilder;
use incise_core::mesh::{DeformableObject, ElementFlags, NodeFlags, SurfaceBuilder};
use incise_core::scene::procedural::{sheet, tet_block};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const EPSILONS: [f32; 4] = [0.0, 0.01, 0.05, 0.10];

fn sheet_object(n: usize) -> DeformableObject {
    let m = sheet(n, n, 1.0, 1.0);
    SurfaceBuilder::new(m.positions, m.triangles).build().unwrap()
}

fn mean_edge(obj: &DeformableObject) -> f32 {
    let r = obj.nodes().rest_positions();
    let e = obj.topology().edges();
    e.iter()
        .map(|e| (r[e[0] as usize] - r[e[1] as usize]).length())
        .sum::<f32>()
        / e.len() as f32
}

/// Plays a straight stroke of a vertical blade (origin `z`) from `a` to `b`.
fn stroke(
    obj: &mut DeformableObject,
    cutter: &mut SurfaceCutter,
    a: Vec3,
    b: Vec3,
    blade: Scalpel,
    step: f32,
) {
    let n = ((b - a).length() / step).ceil() as usize;
    let q = Quat::IDENTITY;
    for i in 0..n {
        let (p0, p1) = (
            a.lerp(b, i as f32 / n as f32),
            a.lerp(b, (i + 1) as f32 / n as f32),
        );
        let hits = blade.sweep_hits(obj, blade.active_edge(p0, q), blade.active_edge(p1, q));
        cutter.step(obj, &hits, blade.sweep_normal((p0, q), (p1, q)));
    }
    cutter.finish(obj);
}

#[derive(Default)]
struct Row {
    min_angle: f64,
    mean_min_angle: f64,
    max_dist: f64,
    cut: usize,
    created: usize,
    temporary: usize,
    skipped: usize,
    split_ok: usize,
    runs: usize,
    remesh_us: f64,
}

/// Smallest angle (degrees) of the created permanent triangles, and the largest
/// distance of a created node from the vertical plane through `a → b`.
fn measure(obj: &DeformableObject, a: Vec3, b: Vec3) -> (f64, f64) {
    let r = obj.nodes().rest_positions();
    let mut ang = 180.0f64;
    for (s, t) in obj.triangles().iter() {
        let f = obj.triangles().flags(s);
        if !f.contains(ElementFlags::CUT_CREATED) || f.contains(ElementFlags::TEMPORARY) {
            continue;
        }
        let p = t.map(|i| r[i as usize].as_dvec3());
        for k in 0..3 {
            let (u, v) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
            ang = ang.min(u.angle_between(v).to_degrees());
        }
    }
    let d = (b - a).truncate().normalize();
    let mut dist = 0.0f64;
    for (i, f) in obj.nodes().flags().iter().enumerate() {
        if f.contains(NodeFlags::CUT_CREATED) {
            dist = dist.max((r[i].truncate() - a.truncate()).perp_dot(d).abs() as f64);
        }
    }
    (ang, dist)
}

fn sheet_tradeoff() {
    println!("\n## ε trade on a 40×40 sheet (3,200 triangles, edge 0.025), 12 seeded straight strokes\n");
    println!(
        "| ε (of edge) | min angle (°) | mean per-stroke min angle (°) | max distance from path (edge lengths) | cut | created | created per 100 cut | temporary | skipped | split in two | time per re-mesh (µs) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for eps in EPSILONS {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let mut row = Row {
            min_angle: 180.0,
            ..Default::default()
        };
        let mut remesh_time = Duration::ZERO;
        let mut remeshes = 0;
        let mut edge = 0.0;
        for _ in 0..12 {
            let mut obj = sheet_object(40);
            edge = mean_edge(&obj);
            let th: f32 = rng.random_range(0.0..std::f32::consts::PI);
            let c = Vec3::new(rng.random_range(0.4..0.6), rng.random_range(0.4..0.6), 0.2);
            let d = Vec3::new(th.cos(), th.sin(), 0.0) * 0.8;
            let mut cutter = SurfaceCutter::new(CutParameters {
                snap_epsilon: eps,
                ..Default::default()
            });
            stroke(
                &mut obj,
                &mut cutter,
                c - d,
                c + d,
                Scalpel { length: 0.4 },
                edge / 3.0,
            );
            let (ang, dist) = measure(&obj, c - d, c + d);
            let k = cutter.counters();
            row.min_angle = row.min_angle.min(ang);
            row.mean_min_angle += ang;
            row.max_dist = row.max_dist.max(dist / edge as f64);
            row.cut += k.primitives_cut;
            row.created += k.primitives_created;
            row.temporary += k.temporary_created;
            row.skipped += k.skipped_cases();
            row.split_ok += usize::from(components(&obj) == 2);
            row.runs += 1;
            remesh_time += k.remesh_time;
            remeshes += k.remeshes;
        }
        let _ = edge;
        row.remesh_us = remesh_time.as_secs_f64() * 1e6 / remeshes.max(1) as f64;
        print_row(eps, &row);
    }
}

fn print_row(eps: f32, r: &Row) {
    println!(
        "| {:.0} % | {:.2} | {:.2} | {:.4} | {} | {} | {:.0} | {} | {} | {}/{} | {:.0} |",
        eps * 100.0,
        r.min_angle,
        r.mean_min_angle / r.runs as f64,
        r.max_dist,
        r.cut,
        r.created,
        100.0 * r.created as f64 / r.cut.max(1) as f64,
        r.temporary,
        r.skipped,
        r.split_ok,
        r.runs,
        r.remesh_us
    );
}

fn read_obj(path: &PathBuf) -> Option<(Vec<Vec3>, Vec<[u32; 3]>)> {
    let text = std::fs::read_to_string(path).ok()?;
    let (mut v, mut f) = (Vec::new(), Vec::new());
    for l in text.lines() {
        let mut it = l.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).filter_map(|s| s.parse().ok()).collect();
                v.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let c: Vec<u32> = it.filter_map(|s| s.split('/').next()?.parse().ok()).collect();
                for k in 1..c.len() - 1 {
                    f.push([c[0] - 1, c[k] - 1, c[k + 1] - 1]);
                }
            }
            _ => {}
        }
    }
    Some((v, f))
}

fn liver_tradeoff() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let Some(path) = [
        root.join("data/liver_cgal_surface.obj"),
        root.join("../shared/data/liver_cgal_surface.obj"),
        PathBuf::from("/work/shared/data/liver_cgal_surface.obj"),
    ]
    .into_iter()
    .find(|p| p.exists()) else {
        println!("\n(liver surface not found; liver table skipped)");
        return;
    };
    let Some((v, f)) = read_obj(&path) else { return };
    let base = SurfaceBuilder::new(v, f).build().unwrap();
    let edge = mean_edge(&base);
    println!(
        "\n## ε trade on the liver surface ({} triangles, mean edge {:.2} mm), stroke data/strokes/liver_scalpel.csv (x 30 → 175 at y 110.3, blade 76.5 mm from z 205)\n",
        base.triangles().len(),
        edge
    );
    println!(
        "| ε (of edge) | min angle (°) | mean per-stroke min angle (°) | max distance from path (edge lengths) | cut | created | created per 100 cut | temporary | skipped | split in two | time per re-mesh (µs) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let (a, b) = (Vec3::new(30.0, 110.3, 205.0), Vec3::new(175.0, 110.3, 205.0));
    for eps in EPSILONS {
        let mut obj = base.clone();
        let mut cutter = SurfaceCutter::new(CutParameters {
            snap_epsilon: eps,
            ..Default::default()
        });
        stroke(&mut obj, &mut cutter, a, b, Scalpel { length: 76.5 }, edge / 3.0);
        let (ang, dist) = measure(&obj, a, b);
        let k = cutter.counters();
        let row = Row {
            min_angle: ang,
            mean_min_angle: ang,
            max_dist: dist / edge as f64,
            cut: k.primitives_cut,
            created: k.primitives_created,
            temporary: k.temporary_created,
            skipped: k.skipped_cases(),
            split_ok: usize::from(components(&obj) == 2),
            runs: 1,
            remesh_us: k.remesh_time.as_secs_f64() * 1e6 / k.remeshes.max(1) as f64,
        };
        print_row(eps, &row);
    }
}

fn bench_stroke(c: &mut Criterion) {
    let mut g = c.benchmark_group("cutting");
    g.sample_size(10);
    for n in [20usize, 80] {
        let base = sheet_object(n);
        let edge = mean_edge(&base);
        g.bench_function(format!("stroke_across_sheet_{n}x{n}"), |bch| {
            bch.iter_batched(
                || base.clone(),
                |mut obj| {
                    let mut cutter = SurfaceCutter::new(CutParameters::default());
                    stroke(
                        &mut obj,
                        &mut cutter,
                        Vec3::new(-0.05, 0.537, 0.2),
                        Vec3::new(1.05, 0.537, 0.2),
                        Scalpel { length: 0.4 },
                        edge / 3.0,
                    );
                    obj
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

/// Plays a vertical blade (z from 1.3 to −0.3) along x at `y` through a tet block.
fn volume_stroke(obj: &mut DeformableObject, cutter: &mut VolumeCutter, y: f32, steps: usize) {
    let edge = |x: f32| (Vec3::new(x, y, 1.3), Vec3::new(x, y, -0.3));
    for i in 0..steps {
        let x0 = -0.1 + 1.2 * i as f32 / steps as f32;
        let x1 = -0.1 + 1.2 * (i + 1) as f32 / steps as f32;
        let hits = sweep_hits_volume(obj, cutter.excluded(), edge(x0), edge(x1));
        cutter.step(obj, &hits, Vec3::Y);
    }
    cutter.finish(obj);
}

fn tet_block_object(n: usize) -> DeformableObject {
    let m = tet_block(n, 1.0);
    VolumeBuilder::new(m.positions, m.tets).build().unwrap()
}

/// The volume ε trade: a planar cut through a 10³-cube block (6,000 tets) at y = 0.503
/// (close to a layer of vertices), for each ε: min dihedral and radius ratio of the
/// created tets against the largest distance of a cut-face node from the plane (in mean
/// edge lengths); tets created per tet cut; µs per tet created (permanent and
/// temporary) in re-mesh transactions.
fn volume_tradeoff() {
    println!("volume ε trade (tet_block(10), planar cut at y = 0.503)");
    println!(
        "eps     min_dihedral  min_radius_ratio  max_dev/edge  cut  created  temp  created/cut  components  us/tet"
    );
    for eps in [0.0f32, 0.01, 0.05, 0.1, 0.2] {
        let mut obj = tet_block_object(10);
        let edge = mean_edge(&obj);
        let mut c = VolumeCutter::new(CutParameters {
            snap_epsilon: eps,
            ..Default::default()
        });
        volume_stroke(&mut obj, &mut c, 0.503, 60);
        let q = created_tet_quality(&obj);
        let r = obj.nodes().rest_positions();
        let mut dev = 0.0f32;
        for (s, t) in obj.triangles().iter() {
            if obj.triangles().flags(s).contains(ElementFlags::CUT_SURFACE) {
                for &i in &t {
                    dev = dev.max((r[i as usize].y - 0.503).abs());
                }
            }
        }
        let k = c.counters();
        let created = k.primitives_created + k.temporary_created;
        println!(
            "{eps:<7} {:<13.2} {:<17.4} {:<13.4} {:<4} {:<8} {:<5} {:<12.2} {:<11} {:.1}",
            q.min_dihedral_deg,
            q.min_radius_ratio,
            dev / edge,
            k.primitives_cut,
            k.primitives_created,
            k.temporary_created,
            k.primitives_created as f64 / k.primitives_cut.max(1) as f64,
            volume_components(&obj),
            k.remesh_time.as_secs_f64() * 1e6 / created.max(1) as f64,
        );
    }
}

fn bench_volume(c: &mut Criterion) {
    let mut g = c.benchmark_group("cutting_volume");
    g.sample_size(10);
    for n in [6usize, 10] {
        let base = tet_block_object(n);
        g.bench_function(format!("planar_cut_through_tet_block_{n}"), |bch| {
            bch.iter_batched(
                || base.clone(),
                |mut obj| {
                    let mut cutter = VolumeCutter::new(CutParameters::default());
                    volume_stroke(&mut obj, &mut cutter, 0.503, 6 * n);
                    obj
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

/// One deep liver cut (the `incise cut --kind volume` stroke of BENCHMARKS.md, "Volume cutting":
/// a vertical blade from z = 230 to 110 along y = 110.3, x from 20 to 250, sub-steps of
/// a third of the mean edge, hits from the BVH, the BVH patched after each step).
/// Returns the cutter and the BVH patch time.
fn deep_liver_cut(obj: &mut DeformableObject, full_rebuild: bool) -> (VolumeCutter, Duration) {
    deep_liver_cut_with(obj, full_rebuild, 0.0, false)
}

fn deep_liver_cut_with(
    obj: &mut DeformableObject,
    full_rebuild: bool,
    eps: f32,
    clamp_only: bool,
) -> (VolumeCutter, Duration) {
    use incise_core::collision::{Aabb, Bvh, SweptEdge, SweptQueryWorkspace, swept_hits};
    let mut bvh: Bvh<Aabb> = Bvh::build_tets(obj.nodes().positions(), obj.tets().unwrap());
    let mut c = VolumeCutter::new(CutParameters {
        snap_epsilon: eps,
        ..Default::default()
    });
    c.set_full_rebuild(full_rebuild);
    c.set_clamp_only(clamp_only);
    let steps = (230.0 / (0.33 * mean_edge(obj))).ceil() as usize;
    let edge = |x: f32| (Vec3::new(x, 110.3, 230.0), Vec3::new(x, 110.3, 110.0));
    let (mut ws, mut hits, mut bvh_time) = (SweptQueryWorkspace::new(), Vec::new(), Duration::ZERO);
    for i in 0..=steps {
        let out = if i < steps {
            let (x0, x1) = (
                20.0 + 230.0 * i as f32 / steps as f32,
                20.0 + 230.0 * (i + 1) as f32 / steps as f32,
            );
            let (e0, e1) = (edge(x0), edge(x1));
            let sweep = SweptEdge::new(e0.0, e0.1, e1.0, e1.1);
            let p = obj.nodes().positions();
            swept_hits(
                &bvh,
                p,
                obj.tets().unwrap(),
                c.excluded(),
                &sweep,
                &mut ws,
                &mut hits,
            );
            c.step(obj, &hits, Vec3::Y)
        } else {
            c.finish(obj)
        };
        let t = std::time::Instant::now();
        let slots = out.removed_tets.iter().chain(&out.inserted_tets).copied();
        bvh.replace_leaves(slots, obj.nodes().positions(), obj.tets().unwrap());
        bvh_time += t.elapsed();
    }
    (c, bvh_time)
}

/// The ε trade on the 25k liver (same deep cut): for each ε, crossings snapped to the
/// vertex against only clamped ε away from it: min dihedral and radius ratio of the
/// created tets, the largest distance of a cut-face node from the blade plane (in mean
/// edge lengths), components. `INCISE_VOLUME_EPS_ONLY=1` runs only this table.
fn liver_volume_epsilon() {
    println!("volume ε trade: deep cut into liver_tet_25k (plane y = 110.3)");
    println!(
        "eps    mode    min_dihedral  min_radius_ratio  max_dev/edge  cut   created  temp   nodes  components  cut_area"
    );
    let Some(path) = ["../data", "/work/shared/data"]
        .iter()
        .map(|d| PathBuf::from(d).join("liver_tet_25k.msh"))
        .find(|p| p.exists())
    else {
        println!("liver_tet_25k.msh: not found, skipped");
        return;
    };
    let incise_core::io::MeshData::Volume(m) = incise_core::io::read_mesh(&path).unwrap() else {
        return;
    };
    let base = VolumeBuilder::new(m.positions, m.tets)
        .fix_orientation(true)
        .build()
        .unwrap();
    let edge = mean_edge(&base);
    let r0 = base.nodes().rest_positions();
    let original = base
        .tets()
        .unwrap()
        .iter()
        .map(|(_, t)| incise_core::mesh::quality::tet_quality(t.map(|i| r0[i as usize])).min_dihedral_deg)
        .fold(180.0f64, f64::min);
    println!(
        "(min dihedral of the uncut mesh: {original:.3} deg; cut_area: both sides of the opened cut, mm^2)"
    );
    for eps in [0.0f32, 0.01, 0.05, 0.1, 0.2] {
        for clamp_only in [false, true] {
            if eps == 0.0 && clamp_only {
                continue;
            }
            let mut obj = base.clone();
            let (c, _) = deep_liver_cut_with(&mut obj, false, eps, clamp_only);
            let q = created_tet_quality(&obj);
            let r = obj.nodes().rest_positions();
            let (mut dev, mut area) = (0.0f32, 0.0f64);
            for (s, t) in obj.triangles().iter() {
                if obj.triangles().flags(s).contains(ElementFlags::CUT_SURFACE) {
                    for &i in &t {
                        dev = dev.max((r[i as usize].y - 110.3).abs());
                    }
                    let p = t.map(|i| r[i as usize]);
                    area += 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length() as f64;
                }
            }
            let k = c.counters();
            println!(
                "{eps:<6} {:<7} {:<13.3} {:<17.4} {:<13.4} {:<5} {:<8} {:<6} {:<6} {:<11} {:.0}",
                if clamp_only { "clamp" } else { "snap" },
                q.min_dihedral_deg,
                q.min_radius_ratio,
                dev / edge,
                k.primitives_cut,
                k.primitives_created,
                k.temporary_created,
                k.nodes_created,
                volume_components(&obj),
                area,
            );
        }
    }
}

/// The re-mesh time on both livers, the local patch beside the whole-mesh rebuild it
/// replaced, in one run (the 445k liver when `/work/shared/data` or `../shared/data`
/// has it). Only this table: `INCISE_VOLUME_SPEED_ONLY=1 cargo bench --bench cutting`.
fn liver_volume_speed() {
    println!("volume re-mesh speed: deep cut into the livers, local patch vs full rebuild (same run)");
    println!(
        "mesh              tets     mode     cut    created  temp    transactions  remesh_ms  us/tet_remeshed  us/created  bvh_patch_ms"
    );
    for name in ["liver_tet_25k.msh", "liver_tet_500k.msh"] {
        let Some(path) = ["../data", "../../shared/data", "/work/shared/data"]
            .iter()
            .map(|d| PathBuf::from(d).join(name))
            .find(|p| p.exists())
        else {
            println!("{name}: not found, skipped");
            continue;
        };
        let incise_core::io::MeshData::Volume(m) = incise_core::io::read_mesh(&path).unwrap() else {
            continue;
        };
        let base = VolumeBuilder::new(m.positions, m.tets)
            .fix_orientation(true)
            .build()
            .unwrap();
        for full in [false, true] {
            let mut obj = base.clone();
            let (c, bvh) = deep_liver_cut(&mut obj, full);
            let k = c.counters();
            let remeshed = k.primitives_created + k.temporary_created;
            let ms = k.remesh_time.as_secs_f64() * 1e3;
            println!(
                "{name:<17} {:<8} {:<8} {:<6} {:<8} {:<7} {:<13} {:<10.1} {:<16.2} {:<11.2} {:.1}",
                base.tets().unwrap().len(),
                if full { "rebuild" } else { "patch" },
                k.primitives_cut,
                k.primitives_created,
                k.temporary_created,
                k.remeshes,
                ms,
                ms * 1e3 / remeshed.max(1) as f64,
                ms * 1e3 / k.primitives_created.max(1) as f64,
                bvh.as_secs_f64() * 1e3,
            );
        }
    }
}

criterion_group!(benches, bench_stroke, bench_volume);

fn main() {
    if std::env::var_os("INCISE_VOLUME_SPEED_ONLY").is_some() {
        liver_volume_speed();
        return;
    }
    if std::env::var_os("INCISE_VOLUME_EPS_ONLY").is_some() {
        liver_volume_epsilon();
        return;
    }
    liver_volume_speed();
    liver_volume_epsilon();
    sheet_tradeoff();
    liver_tradeoff();
    volume_tradeoff();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
