//! The stable-toolchain fuzz harness: a deterministic mutation fuzzer (seeded xorshift, no
//! nightly, no extra crates) over every decoder a user or a peer process can feed:
//! every mesh reader (OBJ, STL ASCII/binary, PLY ASCII/binary, MSH 4.1 ASCII/binary and
//! 2.2, TetGen `.node`/`.ele`, VTK legacy, VTU), the TOML scene file (loaded, then simulated
//! for 3 steps), the stroke CSV, and
//! the IPC messages (decoding raw bytes, then validation).
//!
//! Seeds come from the real bundled meshes (`data/`): small slices of the liver surface and
//! the liver tet mesh, written in every format at start, plus hand-written MSH 2.2 and ASCII
//! STL. Each mutated input must return `Ok` or an error, never panic; an input that
//! panics is saved under `target/tmp/fuzz-crashes/` and the test fails naming it. Inputs
//! saved under `tests/fuzz/regressions/<target>/` are re-run first, every time.
//!
//! Budget: `INCISE_FUZZ_SECONDS` per target (default 1.5 s: the default test suite);
//! `.ci/run` runs 5 s per target; the long run is
//! `INCISE_FUZZ_SECONDS=600 cargo test --release -p incise-system-tests --test fuzz -- --test-threads 2`.
//! `INCISE_FUZZ_SEED` changes the mutation sequence (default fixed, so CI is repeatable).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use incise_core::io::{MeshData, read_mesh, read_mesh_strict};
use incise_core::mesh::plain::{SurfaceMesh, VolumeMesh};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn scratch(target: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("fuzz-{}-{target}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn budget() -> Duration {
    let s = std::env::var("INCISE_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s >= 0.0)
        .unwrap_or(1.5);
    Duration::from_secs_f64(s)
}

/// xorshift64*: small, deterministic, good enough to pick mutations.
struct Rng(u64);

impl Rng {
    fn new(target: &str) -> Self {
        let base = std::env::var("INCISE_FUZZ_SEED")
            .ok()
            .and_then(|s| s.parse::<u64>().ok())
            .unwrap_or(0x1234_5678_9abc_def1);
        let mut h = base;
        for b in target.bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
        Self(h | 1)
    }
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

/// Tokens that break parsers: special numbers, huge counts, signs, separators.
const TOKENS: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e39",
    "-1e39",
    "0",
    "-0",
    "-1",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "99999999999",
    "2147483648",
    "1e-45",
    "0x10",
    " ",
    "\n",
    "\r\n",
    "\t",
    ",",
    "/",
    "//",
    "#",
    "\"",
    "[",
    "]",
    "{",
    "}",
    "=",
    "$EndNodes",
    "$Elements",
    "end_header",
    "endsolid",
    "facet",
    "</Piece>",
    "<DataArray",
    "NumberOfPoints=\"",
    "CELLS",
    "POINTS",
    "element vertex",
    "\u{feff}",
    "\u{0}",
    "é",
];

/// Numbers that break sizes and counts.
const NUMBERS: &[&str] = &[
    "0",
    "1",
    "2",
    "3",
    "7",
    "-1",
    "255",
    "256",
    "65535",
    "65536",
    "100000",
    "99999999",
    "2147483647",
    "2147483648",
    "4294967295",
    "4294967296",
    "9223372036854775807",
    "18446744073709551615",
    "18446744073709551616",
    "1e9",
    "1e39",
    "1e308",
    "nan",
    "inf",
    "-0",
    "0.0",
    "1e-45",
];

/// One mutation of `data` (byte flips, inserts, deletes, token splices, truncation,
/// duplication of a chunk, interesting 32-bit values for binary formats).
fn mutate(rng: &mut Rng, data: &mut Vec<u8>, corpus: &[Vec<u8>]) {
    let n = data.len();
    match rng.below(10) {
        0 if n > 0 => {
            let i = rng.below(n);
            data[i] ^= 1 << rng.below(8);
        }
        1 if n > 0 => {
            let i = rng.below(n);
            data[i] = rng.next() as u8;
        }
        2 => {
            let i = rng.below(n + 1);
            let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
            data.splice(i..i, t.iter().copied());
        }
        3 if n > 0 => {
            // Replace a whole number (a count, an index, a size) with an interesting one.
            let starts: Vec<usize> = (0..n)
                .filter(|&i| data[i].is_ascii_digit() && (i == 0 || !data[i - 1].is_ascii_digit()))
                .collect();
            if let Some(&i) = starts.get(rng.below(starts.len())) {
                let mut j = i;
                while j < n && (data[j].is_ascii_digit() || data[j] == b'.' || data[j] == b'e') {
                    j += 1;
                }
                let t = NUMBERS[rng.below(NUMBERS.len())].as_bytes();
                data.splice(i..j, t.iter().copied());
            }
        }
        4 if n > 0 => {
            let i = rng.below(n);
            let len = rng.below((n - i).min(64) + 1);
            data.drain(i..i + len);
        }
        5 if n > 0 => data.truncate(rng.below(n)),
        6 if n > 0 => {
            let i = rng.below(n);
            let len = rng.below((n - i).min(256) + 1);
            let chunk = data[i..i + len].to_vec();
            let at = rng.below(n + 1);
            data.splice(at..at, chunk);
        }
        7 if n >= 4 => {
            let i = rng.below(n - 3);
            let v: u32 = [
                0,
                1,
                u32::MAX,
                0x7fff_ffff,
                0x8000_0000,
                0x7fc0_0000,
                0x7f80_0000,
                0xffff,
            ][rng.below(8)];
            data[i..i + 4].copy_from_slice(&v.to_le_bytes());
        }
        8 if !corpus.is_empty() => {
            // Splice the tail of another seed.
            let other = &corpus[rng.below(corpus.len())];
            let at = rng.below(n + 1);
            let from = rng.below(other.len() + 1);
            data.truncate(at);
            data.extend_from_slice(&other[from..]);
        }
        _ => {
            let i = rng.below(n + 1);
            data.insert(i, b"0123456789 -.e\n"[rng.below(15)]);
        }
    }
}

/// Runs `check` on the regression inputs of `target`, then on mutations of `seeds` until
/// the budget is spent. Returns the number of inputs run.
fn fuzz(target: &str, seeds: &[Vec<u8>], check: &dyn Fn(&[u8])) -> u64 {
    assert!(!seeds.is_empty(), "{target}: no seeds");
    let mut runs = 0;
    let run_one = |input: &[u8], runs: &mut u64| {
        *runs += 1;
        if catch_unwind(AssertUnwindSafe(|| check(input))).is_err() {
            let dir = repo().join("target/tmp/fuzz-crashes");
            std::fs::create_dir_all(&dir).unwrap();
            let mut h = 0xcbf2_9ce4_8422_2325u64;
            for &b in input {
                h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
            }
            let p = dir.join(format!("{target}-{h:016x}.bin"));
            std::fs::write(&p, input).unwrap();
            panic!(
                "{target}: input {} panicked; copy it to tests/fuzz/regressions/{target}/ once fixed",
                p.display()
            );
        }
    };
    let reg = repo().join("tests/fuzz/regressions").join(target);
    if let Ok(rd) = std::fs::read_dir(&reg) {
        let mut files: Vec<_> = rd.flatten().map(|e| e.path()).collect();
        files.sort();
        for f in files {
            run_one(&std::fs::read(&f).unwrap(), &mut runs);
        }
    }
    for s in seeds {
        run_one(s, &mut runs);
    }
    let mut rng = Rng::new(target);
    let end = Instant::now() + budget();
    while Instant::now() < end {
        let mut input = seeds[rng.below(seeds.len())].clone();
        for _ in 0..1 + rng.below(4) {
            mutate(&mut rng, &mut input, seeds);
        }
        // Keep inputs small so each run is fast.
        input.truncate(256 * 1024);
        run_one(&input, &mut runs);
    }
    eprintln!("fuzz {target}: {runs} inputs, no panic");
    runs
}

/// The first `tris` triangles of the bundled liver surface (renumbered).
fn liver_surface_slice(tris: usize) -> SurfaceMesh {
    let MeshData::Surface(s) = read_mesh(&repo().join("data/liver_cgal_surface.obj")).unwrap() else {
        panic!("liver surface is not a surface")
    };
    let mut map = std::collections::HashMap::new();
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for t in s.triangles.iter().take(tris) {
        triangles.push(t.map(|v| {
            *map.entry(v).or_insert_with(|| {
                positions.push(s.positions[v as usize]);
                (positions.len() - 1) as u32
            })
        }));
    }
    SurfaceMesh {
        positions,
        triangles,
        ..SurfaceMesh::default()
    }
}

/// The first `tets` tets of the bundled liver volume (renumbered).
fn liver_volume_slice(tets: usize) -> VolumeMesh {
    let MeshData::Volume(v) = read_mesh(&repo().join("data/liver_tet_25k.msh")).unwrap() else {
        panic!("liver msh is not a volume")
    };
    let mut map = std::collections::HashMap::new();
    let mut positions = Vec::new();
    let mut out = Vec::new();
    for t in v.tets.iter().take(tets) {
        out.push(t.map(|i| {
            *map.entry(i).or_insert_with(|| {
                positions.push(v.positions[i as usize]);
                (positions.len() - 1) as u32
            })
        }));
    }
    VolumeMesh { positions, tets: out }
}

/// A reader target: writes each input to `dir/fuzz.<ext>` and reads it back (plain and
/// strict).
fn mesh_check(path: PathBuf) -> impl Fn(&[u8]) {
    move |bytes: &[u8]| {
        std::fs::write(&path, bytes).unwrap();
        if let Ok(d) = read_mesh(&path) {
            // What a reader accepts is structurally sound: indices in range, coordinates finite.
            let (n, ok) = match &d {
                MeshData::Surface(s) => (
                    s.positions.len(),
                    s.triangles
                        .iter()
                        .flatten()
                        .all(|&i| (i as usize) < s.positions.len()),
                ),
                MeshData::Volume(v) => (
                    v.positions.len(),
                    v.tets.iter().flatten().all(|&i| (i as usize) < v.positions.len()),
                ),
            };
            assert!(ok, "accepted a mesh with an index out of 0..{n}");
            let _ = read_mesh_strict(&path);
        }
    }
}

fn seeds_written(dir: &Path, names: &[&str], write: &dyn Fn(&Path)) -> Vec<Vec<u8>> {
    names
        .iter()
        .map(|n| {
            let p = dir.join(n);
            write(&p);
            std::fs::read(&p).unwrap()
        })
        .collect()
}

fn surface_target(target: &str, ext: &str, write: &dyn Fn(&Path, &SurfaceMesh), extra: Vec<Vec<u8>>) {
    let dir = scratch(target);
    let mut seeds = Vec::new();
    for tris in [1, 12, 200] {
        let m = liver_surface_slice(tris);
        seeds.extend(seeds_written(&dir, &[&format!("seed{tris}.{ext}")], &|p| {
            write(p, &m)
        }));
    }
    seeds.extend(extra);
    let runs = fuzz(target, &seeds, &mesh_check(dir.join(format!("fuzz.{ext}"))));
    assert!(runs > 10);
    let _ = std::fs::remove_dir_all(&dir);
}

fn volume_target(target: &str, ext: &str, write: &dyn Fn(&Path, &VolumeMesh), extra: Vec<Vec<u8>>) {
    let dir = scratch(target);
    let mut seeds = Vec::new();
    for tets in [1, 8, 120] {
        let m = liver_volume_slice(tets);
        seeds.extend(seeds_written(&dir, &[&format!("seed{tets}.{ext}")], &|p| {
            write(p, &m)
        }));
    }
    seeds.extend(extra);
    let runs = fuzz(target, &seeds, &mesh_check(dir.join(format!("fuzz.{ext}"))));
    assert!(runs > 10);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fuzz_obj() {
    surface_target(
        "obj",
        "obj",
        &|p, m| incise_core::io::write_surface(p, m).unwrap(),
        vec![
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf -1 -2 -3\n"
                .to_vec(),
            b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\ng a\no b\ns off\nmtllib x.mtl\nusemtl m\n"
                .to_vec(),
        ],
    );
}

#[test]
fn fuzz_stl() {
    use incise_core::io::stl::write_stl;
    let ascii = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n\
endloop\nendfacet\nendsolid t\n"
        .to_vec();
    surface_target("stl", "stl", &|p, m| write_stl(p, m).unwrap(), vec![ascii]);
}

#[test]
fn fuzz_ply() {
    use incise_core::io::ply::{PlyEncoding, write_ply};
    let dir = scratch("ply-b");
    let m = liver_surface_slice(20);
    let bin = seeds_written(&dir, &["b.ply"], &|p| {
        write_ply(p, &m, PlyEncoding::BinaryLittleEndian).unwrap()
    });
    surface_target(
        "ply",
        "ply",
        &|p, m| write_ply(p, m, PlyEncoding::Ascii).unwrap(),
        bin,
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fuzz_msh() {
    use incise_core::io::MshEncoding;
    use incise_core::io::msh::write_msh_volume;
    let dir = scratch("msh-b");
    let m = liver_volume_slice(10);
    let bin = seeds_written(&dir, &["b.msh"], &|p| {
        write_msh_volume(p, &m, MshEncoding::Binary).unwrap()
    });
    let v22 = b"$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n4\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n\
$EndNodes\n$Elements\n2\n1 4 2 0 1 1 2 3 4\n2 2 2 0 1 1 2 3\n$EndElements\n"
        .to_vec();
    let mut extra = bin;
    extra.push(v22);
    volume_target(
        "msh",
        "msh",
        &|p, m| write_msh_volume(p, m, MshEncoding::Ascii).unwrap(),
        extra,
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fuzz_vtk_and_vtu() {
    volume_target(
        "vtk",
        "vtk",
        &|p, m| incise_core::io::write_volume(p, m).unwrap(),
        vec![],
    );
    volume_target(
        "vtu",
        "vtu",
        &|p, m| incise_core::io::write_volume(p, m).unwrap(),
        vec![],
    );
}

#[test]
fn fuzz_tetgen_node_and_ele() {
    use incise_core::io::tetgen::write_tetgen;
    // Both files of a pair: mutate one while the other stays valid.
    let dir = scratch("tetgen");
    let m = liver_volume_slice(30);
    let stem = dir.join("seed");
    write_tetgen(&stem.with_extension("node"), &m).unwrap();
    let node = std::fs::read(stem.with_extension("node")).unwrap();
    let ele = std::fs::read(stem.with_extension("ele")).unwrap();
    let target = dir.join("fuzz");
    for (which, seed, other) in [("node", &node, &ele), ("ele", &ele, &node)] {
        let other_ext = if which == "node" { "ele" } else { "node" };
        let (t, o) = (target.clone(), other.clone());
        let check = move |bytes: &[u8]| {
            std::fs::write(t.with_extension(which), bytes).unwrap();
            std::fs::write(t.with_extension(other_ext), &o).unwrap();
            mesh_check(t.with_extension("node"))(&std::fs::read(t.with_extension("node")).unwrap());
        };
        fuzz(&format!("tetgen-{which}"), std::slice::from_ref(seed), &check);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fuzz_stroke_csv() {
    let seeds: Vec<Vec<u8>> = ["demo_scalpel.csv", "sheet_scalpel.csv", "liver_scalpel.csv"]
        .iter()
        .map(|n| {
            let t = std::fs::read(repo().join("data/strokes").join(n)).unwrap();
            t[..t.len().min(4096)].to_vec()
        })
        .collect();
    fuzz("stroke", &seeds, &|b| {
        if let Ok(text) = std::str::from_utf8(b)
            && let Ok(samples) = incise_ipc::stroke::parse_stroke(text)
        {
            // An accepted stroke is finite and in time order.
            for w in samples.windows(2) {
                assert!(w[0].t <= w[1].t, "accepted a stroke out of time order");
            }
            for s in &samples {
                assert!(s.t.is_finite(), "accepted a non-finite time");
            }
        }
    });
}

#[test]
fn fuzz_scene_file() {
    let dir = scratch("scene");
    let sheet = repo().join("data/sheet_100mm.obj");
    let demo = std::fs::read(repo().join("data/scenes/demo.toml")).unwrap();
    let demo = String::from_utf8(demo)
        .unwrap()
        .replace("../liver_cgal_surface.obj", &sheet.display().to_string());
    let generated = "[simulation]\nintegrator = \"implicit_euler_cg\"\ndt = 0.001\n\n[[objects]]\nname = \"b\"\n\
generator = { kind = \"block\", n = 2, size = 10.0 }\nkind = \"volume\"\ndensity = 1e-6\n\n[[objects]]\n\
generator = { kind = \"sheet\", nx = 3, ny = 3, width = 1.0, height = 1.0 }\nlayer_thickness = 0.1\nkind = \"layered\"\n\
[[objects]]\ngenerator = { kind = \"ellipsoid\", radii = [1.0, 2.0, 3.0], subdivisions = 1 }\n\
[[tools]]\nid = 3\nkind = \"scalpel\"\nblade_length = 5.0\n";
    let seeds = vec![demo.into_bytes(), generated.as_bytes().to_vec()];
    let path = dir.join("fuzz.toml");
    for s in &seeds {
        std::fs::write(&path, s).unwrap();
        incise_core::sim::scene_file::load_scene(&path)
            .unwrap_or_else(|e| panic!("a seed scene does not load: {e:#}"));
    }
    fuzz("scene", &seeds, &|b| {
        std::fs::write(&path, b).unwrap();
        if let Ok(loaded) = incise_core::sim::scene_file::load_scene(&path) {
            for o in loaded.scene.objects() {
                assert!(o.nodes().positions().iter().all(|p| p.is_finite()));
            }
            // What loads also simulates: a few steps are accepted with a finite state, or
            // rejected with a reason (bad dt, drag, …), never a panic.
            let cut = incise_core::cut::CutParameters::default();
            if let Ok(mut sim) = incise_core::sim::Simulation::new(loaded, cut) {
                for _ in 0..3 {
                    if sim.step().is_err() {
                        break;
                    }
                    for o in sim.scene().objects() {
                        assert!(o.nodes().positions().iter().all(|p| p.is_finite()));
                    }
                }
            }
        }
    });
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fuzz_ipc_messages() {
    use incise_ipc::{ForceModel, Hello, Status, ToolState};
    let ts = ToolState::new(0, 7, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0], 0.1);
    let fm = ForceModel::zero(0, 7);
    let seeds = vec![
        bytemuck::bytes_of(&ts).to_vec(),
        bytemuck::bytes_of(&fm).to_vec(),
        bytemuck::bytes_of(&Hello::new(incise_ipc::Role::Haptic, &[0, 1])).to_vec(),
        bytemuck::bytes_of(&Status::new(incise_ipc::Role::Core, 5)).to_vec(),
    ];
    fuzz("ipc", &seeds, &|b| {
        // Whatever bytes arrive in a sample slot, decoding them is total and validation
        // decides; what validation accepts is finite.
        let mut buf = [0u8; 128];
        let n = b.len().min(128);
        buf[..n].copy_from_slice(&b[..n]);
        let t: ToolState = bytemuck::pod_read_unaligned(&buf[..size_of::<ToolState>()]);
        if t.validate().is_ok() {
            assert!(t.position.iter().chain(&t.orientation).all(|c| c.is_finite()));
            let q = glam::Quat::from_array(t.orientation);
            assert!((q.length() - 1.0).abs() < 0.01, "accepted a non-unit quaternion");
        }
        let f: ForceModel = bytemuck::pod_read_unaligned(&buf[..size_of::<ForceModel>()]);
        if f.validate().is_ok() {
            assert!(f.f0.iter().chain(&f.k).chain(&f.x0).all(|c| c.is_finite()));
        }
        let _: Hello = bytemuck::pod_read_unaligned(&buf[..size_of::<Hello>()]);
        let _: Status = bytemuck::pod_read_unaligned(&buf[..size_of::<Status>()]);
    });
}
