//! Scene files (TOML): the objects, tools, integrator and needs of one simulation.
//!
//! ```toml
//! [simulation]
//! integrator = "semi_implicit_euler"   # any name `incise tradeoff` lists
//! dt = 0.001
//! gravity = [0.0, 0.0, -9.81]
//! threads = 1                          # the sim's rayon pool; leave a core to the haptic loop
//!
//! [[objects]]
//! mesh = "liver_cgal_surface.obj"      # relative to this file; or `generator = {...}`
//! kind = "surface"                     # surface | layered | volume
//! density = 1.0e-6
//! texture = false                      # keep uv columns only when the scene textures it
//! material = { stiffness = 50.0, damping = 0.2, breaking_force = 0.5 }
//! fixed = [{ min = [0, 0, 0], max = [300, 300, 60] }]
//!
//! [[tools]]
//! id = 0
//! kind = "scalpel"
//! blade_length = 60.0
//! ```
//!
//! Unknown keys are errors (a typo must not silently fall back to a default).

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail};
use glam::Vec3;
use incise_core::dynamics::{Integrator, IntegratorParameters};
use incise_core::io::{MeshData, read_mesh};
use incise_core::mesh::{
    DeformableObject, SpringMaterial, SurfaceBuilder, SurfaceMesh, VolumeBuilder, VolumeMesh,
};
use incise_core::scene::{Scene, procedural};
use serde::Deserialize;

/// The whole file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Integrator and global parameters.
    #[serde(default)]
    pub simulation: SimulationSection,
    /// Deformable objects.
    #[serde(default)]
    pub objects: Vec<ObjectSection>,
    /// Tools.
    #[serde(default)]
    pub tools: Vec<ToolSection>,
}

/// `[simulation]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSection {
    /// Integrator name; default `semi_implicit_euler`.
    #[serde(default = "default_integrator")]
    pub integrator: String,
    /// Time step (s); default 1e-3.
    #[serde(default = "default_dt")]
    pub dt: f32,
    /// Gravity; default `[0, 0, -9.81]`.
    #[serde(default = "default_gravity")]
    pub gravity: [f32; 3],
    /// Threads of the simulation's rayon pool; default 1.
    #[serde(default = "default_threads")]
    pub threads: usize,
    /// Viscous drag per unit mass (1/s); default 0.
    #[serde(default)]
    pub viscous_drag: f32,
}

fn default_integrator() -> String {
    "semi_implicit_euler".into()
}
fn default_dt() -> f32 {
    1e-3
}
fn default_gravity() -> [f32; 3] {
    [0.0, 0.0, -9.81]
}
fn default_threads() -> usize {
    1
}

impl Default for SimulationSection {
    fn default() -> Self {
        Self {
            integrator: default_integrator(),
            dt: default_dt(),
            gravity: default_gravity(),
            threads: default_threads(),
            viscous_drag: 0.0,
        }
    }
}

/// Which procedural mesh to generate.
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Generator {
    /// `procedural::sheet`.
    Sheet {
        /// Quads along x.
        nx: usize,
        /// Quads along y.
        ny: usize,
        /// Extent along x.
        width: f32,
        /// Extent along y.
        height: f32,
    },
    /// `procedural::tet_block`.
    Block {
        /// Cubes per side.
        n: usize,
        /// Edge length of the block.
        size: f32,
    },
    /// `procedural::ellipsoid`.
    Ellipsoid {
        /// Semi-axes.
        radii: [f32; 3],
        /// Icosahedron subdivisions.
        subdivisions: usize,
    },
}

/// A fixed region: an axis-aligned box in rest coordinates.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxRegion {
    /// Lower corner.
    pub min: [f32; 3],
    /// Upper corner.
    pub max: [f32; 3],
}

/// `[[objects]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSection {
    /// A name for reports; default `object<i>`.
    pub name: Option<String>,
    /// Mesh file, relative to the scene file.
    pub mesh: Option<PathBuf>,
    /// Procedural mesh instead of a file.
    pub generator: Option<Generator>,
    /// `surface`, `layered` or `volume`; default from the mesh (tets → volume).
    pub kind: Option<String>,
    /// Density (per area per layer for surfaces, per volume for volumes); default 1.
    #[serde(default = "default_density")]
    pub density: f32,
    /// Layer thickness of a layered surface; default 2 % of the bounding-box diagonal.
    pub layer_thickness: Option<f32>,
    /// Whether the scene textures the object (keeps uv); default false.
    #[serde(default)]
    pub texture: bool,
    /// Spring material; default [`SpringMaterial::default`].
    #[serde(default)]
    pub material: Option<SpringMaterial>,
    /// Fixed regions.
    #[serde(default)]
    pub fixed: Vec<BoxRegion>,
}

fn default_density() -> f32 {
    1.0
}

/// `[[tools]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolSection {
    /// Tool id (as the haptic device sends it); default its index.
    pub id: Option<u32>,
    /// `scalpel`, `scissors` or `loop`.
    pub kind: String,
    /// Blade length; default a quarter of the first object's bounding-box diagonal.
    pub blade_length: Option<f32>,
}

/// A tool as the simulation uses it.
#[derive(Clone, Debug, PartialEq)]
pub struct ToolSpec {
    /// Tool id.
    pub id: u32,
    /// Kind name.
    pub kind: String,
    /// Blade length (mesh units).
    pub blade_length: f32,
}

/// A scene built from a file.
#[derive(Debug)]
pub struct LoadedScene {
    /// The scene (objects, integrator, gravity).
    pub scene: Scene,
    /// Object names, indexed like `scene.objects()`.
    pub names: Vec<String>,
    /// The tools.
    pub tools: Vec<ToolSpec>,
    /// Threads of the simulation pool.
    pub threads: usize,
}

/// Parses and builds the scene in `path`; errors name the file and the key.
pub fn load_scene(path: &Path) -> anyhow::Result<LoadedScene> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read scene {}", path.display()))?;
    let file: SceneFile = toml::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    build_scene(&file, path.parent().unwrap_or(Path::new(".")))
        .with_context(|| format!("in scene {}", path.display()))
}

fn object_kind(sec: &ObjectSection, is_volume: bool) -> anyhow::Result<&'static str> {
    Ok(match sec.kind.as_deref() {
        None if is_volume => "volume",
        None => "surface",
        Some("surface") => "surface",
        Some("layered") => "layered",
        Some("volume") => "volume",
        Some(other) => bail!("unknown object kind {other:?} (expected surface, layered or volume)"),
    })
}

/// Builds an object of `kind` from a plain mesh.
pub fn build_object(
    data: MeshData,
    kind: &str,
    density: f32,
    material: SpringMaterial,
    layer_thickness: Option<f32>,
    texture: bool,
) -> anyhow::Result<DeformableObject> {
    let diag = bbox_diagonal(data.positions());
    match (data, kind) {
        (MeshData::Volume(VolumeMesh { positions, tets }), "volume") => {
            Ok(VolumeBuilder::new(positions, tets)
                .density(density)
                .material(material)
                .build()?)
        }
        (MeshData::Volume(_), k) => bail!("a tetrahedral mesh cannot be a {k} object"),
        (
            MeshData::Surface(SurfaceMesh {
                positions,
                triangles,
                uv,
            }),
            k,
        ) => {
            let mut b = SurfaceBuilder::new(positions, triangles)
                .density(density)
                .material(material);
            if let (true, Some(uv)) = (texture, uv) {
                b = b.uv(uv);
            }
            match k {
                "surface" => Ok(b.build()?),
                "layered" => Ok(b
                    .layered(layer_thickness.unwrap_or(0.02 * diag), material)
                    .build()?),
                _ => bail!("a triangle mesh cannot be a volume object"),
            }
        }
    }
}

fn build_scene(file: &SceneFile, base: &Path) -> anyhow::Result<LoadedScene> {
    let sim = &file.simulation;
    let integrator: Integrator = sim
        .integrator
        .parse()
        .map_err(|e| anyhow!("[simulation] integrator: {e}"))?;
    let mut params = IntegratorParameters::with_dt(sim.dt);
    params.viscous_drag = sim.viscous_drag;
    if let Some((name, value)) = params.invalid() {
        bail!("[simulation] {name} = {value} is invalid");
    }
    if !(1..=256).contains(&sim.threads) {
        bail!("[simulation] threads = {} must be in 1..=256", sim.threads);
    }
    let g = Vec3::from_array(sim.gravity);
    if !g.is_finite() {
        bail!("[simulation] gravity {:?} is not finite", sim.gravity);
    }
    let mut scene = Scene::new(integrator, params);
    scene.set_gravity(g);
    let mut names = Vec::new();
    let mut first_diag = None;
    for (i, sec) in file.objects.iter().enumerate() {
        let ctx = || format!("[[objects]] #{i}");
        let data = match (&sec.mesh, &sec.generator) {
            (Some(m), None) => {
                let p = base.join(m);
                read_mesh(&p).with_context(ctx)?
            }
            (None, Some(g)) => generate(g).with_context(ctx)?,
            _ => bail!("{}: give exactly one of `mesh` and `generator`", ctx()),
        };
        let kind = object_kind(sec, data.is_volume()).with_context(ctx)?;
        let material = sec.material.unwrap_or_default();
        let mut obj = build_object(
            data,
            kind,
            sec.density,
            material,
            sec.layer_thickness,
            sec.texture,
        )
        .with_context(ctx)?;
        for r in &sec.fixed {
            let (lo, hi) = (Vec3::from_array(r.min), Vec3::from_array(r.max));
            obj.fix_nodes_where(|x| x.cmpge(lo).all() && x.cmple(hi).all());
        }
        if first_diag.is_none() {
            first_diag = Some(bbox_diagonal(obj.nodes().rest_positions()));
        }
        names.push(sec.name.clone().unwrap_or_else(|| format!("object{i}")));
        scene.add_object(obj);
    }
    let mut tools = Vec::new();
    for (i, t) in file.tools.iter().enumerate() {
        if !matches!(t.kind.as_str(), "scalpel" | "scissors" | "loop") {
            bail!(
                "[[tools]] #{i}: unknown kind {:?} (expected scalpel, scissors or loop)",
                t.kind
            );
        }
        let blade_length = t.blade_length.unwrap_or(0.25 * first_diag.unwrap_or(1.0));
        if !(blade_length.is_finite() && blade_length > 0.0) {
            bail!("[[tools]] #{i}: blade_length {blade_length} must be finite and > 0");
        }
        let id = t.id.unwrap_or(i as u32);
        if tools.iter().any(|x: &ToolSpec| x.id == id) {
            bail!("[[tools]] #{i}: tool id {id} is used twice");
        }
        tools.push(ToolSpec {
            id,
            kind: t.kind.clone(),
            blade_length,
        });
    }
    Ok(LoadedScene {
        scene,
        names,
        tools,
        threads: sim.threads,
    })
}

/// Length of the diagonal of the bounding box of `p` (0 for no point).
fn bbox_diagonal(p: &[Vec3]) -> f32 {
    if p.is_empty() {
        return 0.0;
    }
    let lo = p.iter().fold(Vec3::splat(f32::MAX), |a, &b| a.min(b));
    let hi = p.iter().fold(Vec3::splat(f32::MIN), |a, &b| a.max(b));
    (hi - lo).length()
}

/// Largest generated meshes: 4 M sheet quads, 100 cubes per block side (6 M tets), 8
/// ellipsoid subdivisions (1.3 M triangles). Larger values would overflow or exhaust memory.
const MAX_SHEET_QUADS: usize = 4 << 20;
const MAX_BLOCK_N: usize = 100;
const MAX_ELLIPSOID_SUBDIVISIONS: usize = 8;

fn generate(g: &Generator) -> anyhow::Result<MeshData> {
    let positive = |name: &str, v: f32| -> anyhow::Result<()> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            bail!("generator {name} = {v} must be finite and > 0")
        }
    };
    Ok(match *g {
        Generator::Sheet {
            nx,
            ny,
            width,
            height,
        } => {
            if nx == 0 || ny == 0 || nx.saturating_mul(ny) > MAX_SHEET_QUADS {
                bail!("generator sheet nx = {nx}, ny = {ny}: need 1 ≤ nx·ny ≤ {MAX_SHEET_QUADS}");
            }
            positive("width", width)?;
            positive("height", height)?;
            MeshData::Surface(procedural::sheet(nx, ny, width, height))
        }
        Generator::Block { n, size } => {
            if !(1..=MAX_BLOCK_N).contains(&n) {
                bail!("generator block n = {n} must be in 1..={MAX_BLOCK_N}");
            }
            positive("size", size)?;
            MeshData::Volume(procedural::tet_block(n, size))
        }
        Generator::Ellipsoid { radii, subdivisions } => {
            if subdivisions > MAX_ELLIPSOID_SUBDIVISIONS {
                bail!(
                    "generator ellipsoid subdivisions = {subdivisions} must be ≤ {MAX_ELLIPSOID_SUBDIVISIONS}"
                );
            }
            for r in radii {
                positive("radius", r)?;
            }
            MeshData::Surface(procedural::ellipsoid(Vec3::from_array(radii), subdivisions))
        }
    })
}
