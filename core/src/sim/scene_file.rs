//! Scene files (TOML): the objects, tools, integrator and needs of one simulation.
//!
//! ```toml
//! [simulation]
//! integrator = "semi_implicit_euler"   # any name `incise tradeoff` lists
//! dt = 0.001
//! gravity = [0.0, 0.0, -9.81]
//! threads = 1                          # the sim's rayon pool; leave a core to the haptic loop
//! fallback = "implicit_euler_cg"       # a rejected step's object runs on this: none | substeps:N | integrator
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
//! name = "left"                        # for `incise run --path left=stroke.csv`; default the id
//! kind = "scalpel"                     # scalpel | scissors | loop
//! blade_length = 60.0                  # scalpel and scissors blades
//! # jaw_min = -0.05, jaw_max = 0.8     # scissors jaw range (radians)
//! # edges = 20, loop_radius = 20.0, wire_stiffness = 98696.0, jaw_max = 1.0   # loop
//! # mesh = "tool.obj"                  # a tool mesh with active edges (`l` lines)
//! # allowed_angle_deg = 45.0           # cutting range around the cutting direction
//!
//! [needs]
//! texture = false                      # uv columns for every object (else per object)
//! haptics = false                      # a haptic process renders the force model
//! ```
//!
//! Unknown keys are errors (a typo must not silently fall back to a default).

use std::path::{Path, PathBuf};

use crate::dynamics::{Fallback, Integrator, IntegratorParameters};
use crate::io::{MeshData, read_mesh};
use crate::mesh::{
    DeformableObject, MeshBuildError, SpringMaterial, SurfaceBuilder, VolumeBuilder, VolumeMesh,
};
use crate::scene::{Scene, procedural};
use glam::Vec3;
use serde::Deserialize;
use thiserror::Error;

/// Why a scene file could not be loaded; the message names the file, then the section
/// and key at fault.
#[derive(Debug, Error)]
pub enum SceneLoadError {
    /// The file could not be read.
    #[error("cannot read scene {}: {error}", path.display())]
    Read {
        /// The scene file.
        path: PathBuf,
        /// What the file system said.
        error: std::io::Error,
    },
    /// The file is not valid TOML, or has an unknown key or a value of the wrong type.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The scene file.
        path: PathBuf,
        /// The TOML parser's message (it names the line, column and key).
        message: String,
    },
    /// The file parses but a value is refused.
    #[error("in scene {}: {error}", path.display())]
    Invalid {
        /// The scene file.
        path: PathBuf,
        /// The section and what is wrong with it.
        error: SceneBuildError,
    },
}

/// Why a scene's contents (or an object built from a mesh) are refused: the section
/// (`[simulation]`, `[[objects]] #2`, `[[tools]] #0`), when known, and what is wrong.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
#[error("{}{message}", section.as_deref().map(|s| format!("{s}: ")).unwrap_or_default())]
pub struct SceneBuildError {
    /// The section at fault, if the error was raised inside one.
    pub section: Option<String>,
    /// What is wrong, naming the key and its value.
    pub message: String,
}

impl SceneBuildError {
    fn new(message: impl Into<String>) -> Self {
        Self {
            section: None,
            message: message.into(),
        }
    }
    /// The same error, raised inside `section` (an inner section is kept: it is more precise).
    fn within(mut self, section: String) -> Self {
        self.section.get_or_insert(section);
        self
    }
}

impl From<MeshBuildError> for SceneBuildError {
    fn from(e: MeshBuildError) -> Self {
        SceneBuildError::new(e.to_string())
    }
}

/// Returns early with a [`SceneBuildError`] formatted like `format!`.
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err(SceneBuildError::new(format!($($arg)*)))
    };
}

// After `bail!`, which they use (a macro is in scope below its definition).
mod generate;
mod tools;
use generate::generate;
use tools::tool_specs;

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
    /// What the scene needs built.
    #[serde(default)]
    pub needs: Needs,
}

/// `[needs]`: what the engine builds beyond the meshes (DESIGN.md, "Model only what a
/// scene requires").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Needs {
    /// Keep uv columns on every object (an object's own `texture = true` keeps its
    /// own); default false.
    #[serde(default)]
    pub texture: bool,
    /// A haptic process renders the tools' force models; default false.
    #[serde(default)]
    pub haptics: bool,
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
    /// What an object whose step is rejected (non-finite state) runs on from then:
    /// `"none"` (the session ends), `"substeps:N"` or an integrator name; default
    /// `"implicit_euler_cg"` ([`crate::dynamics::Fallback::RECOMMENDED`]).
    #[serde(default)]
    pub fallback: Option<String>,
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
            fallback: None,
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
    /// `crate::tool::polyp`: a disc with a finger-like polyp (the loop's test shape).
    Polyp {
        /// Disc radius.
        outer: f32,
        /// Polyp radius.
        radius: f32,
        /// Polyp height.
        height: f32,
        /// Segments around.
        segments: usize,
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
    /// Name for `incise run --path NAME=STROKE`; default the id.
    pub name: Option<String>,
    /// `scalpel`, `scissors` or `loop`.
    pub kind: String,
    /// Blade length; default a quarter of the first object's bounding-box diagonal.
    pub blade_length: Option<f32>,
    /// Scissors: smallest jaw angle (radians); default −0.05.
    pub jaw_min: Option<f32>,
    /// Scissors: largest jaw angle (radians), default 0.8; loop: the jaw of the fully
    /// open loop, default 1.
    pub jaw_max: Option<f32>,
    /// Loop: number of active edges of the wire; default 20.
    pub edges: Option<usize>,
    /// Loop: radius of the open loop; default the blade length.
    pub loop_radius: Option<f32>,
    /// Loop: stiffness of the wire per unit mass (1/s²); default (2π·50 Hz)².
    pub wire_stiffness: Option<f32>,
    /// A tool mesh file with its active edges marked (`docs/tools.md`), relative to the
    /// scene file; replaces the built-in edges of `kind` (scalpel only).
    pub mesh: Option<PathBuf>,
    /// Half-angle of the cutting range around the cutting direction (degrees); default 45.
    pub allowed_angle_deg: Option<f32>,
}

/// A tool as the simulation uses it.
#[derive(Clone, Debug, PartialEq)]
pub struct ToolSpec {
    /// Tool id.
    pub id: u32,
    /// Name (default the id as text).
    pub name: String,
    /// Kind name.
    pub kind: String,
    /// Blade length (mesh units).
    pub blade_length: f32,
    /// Scissors jaw range (radians).
    pub jaw_min: f32,
    /// Largest jaw (scissors: radians; loop: the open loop's jaw).
    pub jaw_max: f32,
    /// Loop: active edges.
    pub edges: usize,
    /// Loop: open radius.
    pub loop_radius: f32,
    /// Loop: wire stiffness per unit mass (1/s²).
    pub wire_stiffness: f32,
    /// Tool mesh file (resolved against the scene's folder).
    pub mesh: Option<PathBuf>,
    /// Cutting range half-angle (radians).
    pub allowed_angle: f32,
}

impl ToolSpec {
    /// A tool of `kind` with id 0 and defaults for everything else.
    pub fn new(kind: &str, blade_length: f32) -> Self {
        let loop_kind = kind == "loop";
        Self {
            id: 0,
            name: "0".into(),
            kind: kind.into(),
            blade_length,
            jaw_min: -0.05,
            jaw_max: if loop_kind { 1.0 } else { 0.8 },
            edges: 20,
            loop_radius: blade_length,
            wire_stiffness: (std::f32::consts::TAU * 50.0).powi(2),
            mesh: None,
            allowed_angle: 45f32.to_radians(),
        }
    }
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
    /// What the scene needs.
    pub needs: Needs,
}

/// Parses and builds the scene in `path`; errors name the file and the key.
pub fn load_scene(path: &Path) -> Result<LoadedScene, SceneLoadError> {
    let text = std::fs::read_to_string(path).map_err(|error| SceneLoadError::Read {
        path: path.to_owned(),
        error,
    })?;
    let file: SceneFile = toml::from_str(&text).map_err(|e| SceneLoadError::Parse {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    build_scene(&file, path.parent().unwrap_or(Path::new("."))).map_err(|error| SceneLoadError::Invalid {
        path: path.to_owned(),
        error,
    })
}

fn object_kind(sec: &ObjectSection, is_volume: bool) -> Result<&'static str, SceneBuildError> {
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
) -> Result<DeformableObject, SceneBuildError> {
    let diag = bbox_diagonal(data.positions());
    match (data, kind) {
        (MeshData::Volume(VolumeMesh { positions, tets }), "volume") => {
            Ok(VolumeBuilder::new(positions, tets)
                .density(density)
                .material(material)
                .build()?)
        }
        (MeshData::Volume(_), k) => bail!("a tetrahedral mesh cannot be a {k} object"),
        (MeshData::Surface(mesh), k) => {
            let mut b = SurfaceBuilder::new(mesh.positions, mesh.triangles)
                .density(density)
                .material(material);
            if let (true, Some(uv)) = (texture, mesh.uv) {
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

fn build_scene(file: &SceneFile, base: &Path) -> Result<LoadedScene, SceneBuildError> {
    let mut scene = empty_scene(&file.simulation)?;
    let mut names = Vec::new();
    let mut first_diag = None;
    for (i, sec) in file.objects.iter().enumerate() {
        let obj = load_object(file, sec, base).map_err(|e| e.within(format!("[[objects]] #{i}")))?;
        if first_diag.is_none() {
            first_diag = Some(bbox_diagonal(obj.nodes().rest_positions()));
        }
        names.push(sec.name.clone().unwrap_or_else(|| format!("object{i}")));
        scene.add_object(obj);
    }
    let tools = tool_specs(file, first_diag, base)?;
    Ok(LoadedScene {
        scene,
        names,
        tools,
        threads: file.simulation.threads,
        needs: file.needs,
    })
}

/// The scene of the `[simulation]` section, without objects: integrator, parameters,
/// gravity and fallback, checked (and the thread count checked).
fn empty_scene(sim: &SimulationSection) -> Result<Scene, SceneBuildError> {
    let integrator: Integrator = sim
        .integrator
        .parse()
        .map_err(|e| SceneBuildError::new(format!("[simulation] integrator: {e}")))?;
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
    let fallback = match &sim.fallback {
        None => Fallback::RECOMMENDED,
        Some(name) => name
            .parse()
            .map_err(|e| SceneBuildError::new(format!("[simulation] fallback: {e}")))?,
    };
    let mut scene = Scene::new(integrator, params);
    scene.set_gravity(g);
    scene.set_fallback(fallback);
    Ok(scene)
}

/// The object of section `sec` (its mesh read relative to `base`, or generated), with
/// its fixed boxes applied. Errors are not yet placed in the section.
fn load_object(
    file: &SceneFile,
    sec: &ObjectSection,
    base: &Path,
) -> Result<DeformableObject, SceneBuildError> {
    let data = match (&sec.mesh, &sec.generator) {
        (Some(m), None) => read_mesh(&base.join(m)).map_err(|e| SceneBuildError::new(e.to_string()))?,
        (None, Some(g)) => generate(g)?,
        _ => bail!("give exactly one of `mesh` and `generator`"),
    };
    let kind = object_kind(sec, data.is_volume())?;
    let material = sec.material.unwrap_or_default();
    let texture = sec.texture || file.needs.texture;
    let mut obj = build_object(data, kind, sec.density, material, sec.layer_thickness, texture)?;
    for r in &sec.fixed {
        let (lo, hi) = (Vec3::from_array(r.min), Vec3::from_array(r.max));
        obj.fix_nodes_where(|x| x.cmpge(lo).all() && x.cmple(hi).all());
    }
    Ok(obj)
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
