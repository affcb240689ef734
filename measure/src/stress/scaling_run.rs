//! The scaling run: its report, and each mesh's measurement
//! (build it, then at each thread count time the dynamics step, the BVH refit and the
//! swept query, then the triad).

use std::path::Path;
use std::time::{Duration, Instant};

use glam::Vec3;
use incise_core::collision::{
    Aabb, Bvh, ExcludedFeatures, SweptEdge, SweptHit, SweptQueryWorkspace, swept_hits,
};
use incise_core::pipeline::{Pipeline, Stage};
use incise_core::scene::Scene;
use serde::Serialize;

use super::cut_scene::{bbox, mean_edge, stress_scene};
use super::scaling_options::{ScalingOptions, ScalingRunError};
use super::scaling_setup::{block, file_object, median, step_bytes, triad};
use crate::process::{cpu_seconds, rss};

/// Steps timed before the measured ones.
const WARM_UP: usize = 2;

/// One mesh at one thread count.
#[derive(Clone, Debug, Serialize)]
pub struct ScalingRow {
    /// `block N` or the mesh file.
    pub mesh: String,
    /// Cubes per side (0 for a mesh file).
    pub n: usize,
    /// Tets.
    pub tets: usize,
    /// Nodes.
    pub nodes: usize,
    /// Springs.
    pub springs: usize,
    /// Threads of the pool.
    pub threads: usize,
    /// Median dynamics step (ms).
    pub dynamics_ms: f64,
    /// Median BVH refit (ms).
    pub refit_ms: f64,
    /// Median swept query (ms).
    pub query_ms: f64,
    /// Tets the query hit, median.
    pub query_hits: usize,
    /// dynamics + refit + query (ms).
    pub step_ms: f64,
    /// Steps per second that sum allows.
    pub rate_hz: f64,
    /// Object columns and topology, bytes per tet.
    pub object_bytes_per_tet: f64,
    /// BVH, bytes per tet.
    pub bvh_bytes_per_tet: f64,
    /// VmRSS growth while the block was built (object + BVH), bytes per tet.
    pub rss_bytes_per_tet: f64,
    /// VmHWM after this size (bytes).
    pub vm_hwm_bytes: u64,
    /// Bytes a semi-implicit step must move at least ([`step_bytes`]).
    pub step_bytes: usize,
    /// `step_bytes` over the median dynamics time (GiB/s).
    pub dynamics_gib_s: f64,
    /// The triad on the same pool in the same run (GiB/s).
    pub triad_gib_s: f64,
    /// `dynamics_gib_s / triad_gib_s`.
    pub fraction_of_triad: f64,
    /// CPU seconds over wall seconds of the timed steps (all threads; 10 ms resolution):
    /// how many cores the row got on a shared machine.
    pub cores_used: f64,
}

/// The report of a scaling run (the JSON of `incise stress --scaling --json`).
#[derive(Clone, Debug, Serialize)]
pub struct ScalingReport {
    /// Integrator.
    pub integrator: String,
    /// Time step (s).
    pub dt: f32,
    /// Timed steps per row.
    pub steps: usize,
    /// Thread counts.
    pub thread_counts: Vec<usize>,
    /// Triad array length (f32 entries).
    pub triad_len: usize,
    /// Rows, by size then threads.
    pub rows: Vec<ScalingRow>,
}

/// Measures each block of `options.sizes` (or the mesh) at each thread count, calling
/// `on_row` with each row as soon as it is measured (to print it), and returns them all.
pub fn scaling(
    options: &ScalingOptions,
    on_row: &mut dyn FnMut(&ScalingRow),
) -> Result<ScalingReport, ScalingRunError> {
    options.check()?;
    let sources: Vec<(usize, Option<&Path>)> = match &options.mesh {
        Some(p) => vec![(0, Some(p.as_path()))],
        None => options.sizes.iter().map(|&n| (n, None)).collect(),
    };
    let mut rows = Vec::new();
    for (n, file) in sources {
        let mut subject = Subject::new(n, file, options)?;
        for &threads in &options.thread_counts {
            let row = subject.measure(threads, options)?;
            on_row(&row);
            rows.push(row);
        }
    }
    Ok(ScalingReport {
        integrator: options.integrator.name().to_owned(),
        dt: options.dt,
        steps: options.steps,
        thread_counts: options.thread_counts.clone(),
        triad_len: options.triad_len,
        rows,
    })
}

/// One mesh of the scaling run, built, with its BVH, ready to step.
struct Subject {
    label: String,
    n: usize,
    scene: Scene,
    bvh: Bvh<Aabb>,
    bounds: (Vec3, Vec3),
    /// How far the blade moves along x per step.
    advance: f32,
    tets: usize,
    nodes: usize,
    springs: usize,
    object_bytes: usize,
    bvh_bytes: usize,
    /// VmRSS growth while the object and its BVH were built (bytes).
    rss_growth: u64,
}

/// The timed steps of one mesh at one thread count.
#[derive(Default)]
struct Timings {
    dynamics: Vec<Duration>,
    refit: Vec<Duration>,
    query: Vec<Duration>,
    hits: Vec<usize>,
    /// Wall time of the timed steps.
    wall: Duration,
    /// CPU seconds of the timed steps (NaN where `/proc` is missing).
    cpu: f64,
}

impl Subject {
    /// Block `n`, or the mesh `file`, with its BVH and the scene that steps it.
    fn new(n: usize, file: Option<&Path>, o: &ScalingOptions) -> Result<Self, ScalingRunError> {
        let r0 = rss().map_or(0, |r| r.0);
        let obj = match file {
            Some(p) => file_object(p, o.dt)?,
            None => block(n, o.dt),
        };
        let label = file.map_or_else(|| format!("block {n}"), |p| p.display().to_string());
        let bvh: Bvh<Aabb> = Bvh::build_tets(obj.nodes().positions(), obj.tets().expect("a volume"));
        let r1 = rss().map_or(0, |r| r.0);
        let bounds = bbox(obj.nodes().rest_positions());
        let (lo, hi) = bounds;
        // One mean edge per step, but never so far that the blade leaves the box before
        // the last step (it starts a quarter of the way along x).
        let advance = mean_edge(&obj).min(0.5 * (hi.x - lo.x) / (o.steps + WARM_UP) as f32);
        let (tets, nodes, springs) = (
            obj.tets().map_or(0, |t| t.len()),
            obj.nodes().len(),
            obj.springs().len(),
        );
        let (object_bytes, bvh_bytes) = (obj.heap_bytes(), bvh.heap_bytes());
        Ok(Self {
            label,
            n,
            scene: stress_scene(o.integrator, o.dt, obj),
            bvh,
            bounds,
            advance,
            tets,
            nodes,
            springs,
            object_bytes,
            bvh_bytes,
            rss_growth: r1.saturating_sub(r0),
        })
    }

    /// One row: the timed steps on a fresh pipeline of `threads`, then the triad on it.
    fn measure(&mut self, threads: usize, o: &ScalingOptions) -> Result<ScalingRow, ScalingRunError> {
        let mut pipeline = Pipeline::new(threads).map_err(ScalingRunError::Pipeline)?;
        let mut timings = self.time_steps(&mut pipeline, o.steps)?;
        let triad_gib = triad(pipeline.pool(), o.triad_len);
        Ok(self.row(threads, &mut timings, triad_gib))
    }

    /// `WARM_UP` steps, then `steps` timed ones.
    fn time_steps(&mut self, pipeline: &mut Pipeline, steps: usize) -> Result<Timings, ScalingRunError> {
        let mut t = Timings::default();
        let mut ws = SweptQueryWorkspace::new();
        let mut hits = Vec::new();
        let excluded = ExcludedFeatures::new();
        for s in 0..steps + WARM_UP {
            if s == WARM_UP {
                t.wall = Duration::ZERO;
                t.cpu = -cpu_seconds().unwrap_or(f64::NAN);
            }
            let ts = Instant::now();
            let rep = pipeline.step(&mut self.scene).map_err(ScalingRunError::Step)?;
            let (refit, query) = self.collide(s, pipeline.pool(), &excluded, &mut ws, &mut hits);
            t.wall += ts.elapsed();
            if s >= WARM_UP {
                t.dynamics.push(rep.stage_durations[Stage::Dynamics as usize]);
                t.refit.push(refit);
                t.query.push(query);
                t.hits.push(hits.len());
            }
        }
        t.cpu += cpu_seconds().unwrap_or(f64::NAN);
        Ok(t)
    }

    /// The BVH refit to the moved nodes and the swept query of step `s` (hits in
    /// `hits`), each timed.
    fn collide(
        &mut self,
        s: usize,
        pool: &rayon::ThreadPool,
        excluded: &ExcludedFeatures,
        ws: &mut SweptQueryWorkspace,
        hits: &mut Vec<SweptHit>,
    ) -> (Duration, Duration) {
        let obj = &self.scene.objects()[0];
        let tets = obj.tets().expect("a volume");
        let start = Instant::now();
        self.bvh.refit(obj.nodes().positions(), tets, Some(pool));
        let refit = start.elapsed();
        let sweep = self.sweep(s);
        let start = Instant::now();
        swept_hits(
            &self.bvh,
            obj.nodes().positions(),
            tets,
            excluded,
            &sweep,
            ws,
            hits,
        );
        (refit, start.elapsed())
    }

    /// The blade of step `s`: standing through the box at the middle in y, from a quarter
    /// of the box along x, `advance` further each step.
    fn sweep(&self, s: usize) -> SweptEdge {
        let (lo, hi) = self.bounds;
        let x0 = (lo.x + 0.25 * (hi.x - lo.x) + s as f32 * self.advance).min(hi.x);
        let x1 = x0 + self.advance;
        let (y, dz) = (0.5 * (lo.y + hi.y), 0.1 * (hi.z - lo.z));
        let (top, bottom) = (hi.z + dz, lo.z - dz);
        SweptEdge::new(
            Vec3::new(x0, y, top),
            Vec3::new(x0, y, bottom),
            Vec3::new(x1, y, top),
            Vec3::new(x1, y, bottom),
        )
    }

    /// The row of `threads` from its timings and its triad bandwidth.
    fn row(&self, threads: usize, t: &mut Timings, triad_gib: f64) -> ScalingRow {
        t.hits.sort_unstable();
        let dynamics_ms = median(&mut t.dynamics);
        let refit_ms = median(&mut t.refit);
        let query_ms = median(&mut t.query);
        let step_ms = dynamics_ms + refit_ms + query_ms;
        let sb = step_bytes(self.nodes, self.springs);
        let dyn_gib = sb as f64 / (dynamics_ms * 1e-3) / (1u64 << 30) as f64;
        let per_tet = |bytes: f64| bytes / self.tets as f64;
        ScalingRow {
            mesh: self.label.clone(),
            n: self.n,
            tets: self.tets,
            nodes: self.nodes,
            springs: self.springs,
            threads,
            dynamics_ms,
            refit_ms,
            query_ms,
            query_hits: t.hits[t.hits.len() / 2],
            step_ms,
            rate_hz: 1e3 / step_ms,
            object_bytes_per_tet: per_tet(self.object_bytes as f64),
            bvh_bytes_per_tet: per_tet(self.bvh_bytes as f64),
            rss_bytes_per_tet: per_tet(self.rss_growth as f64),
            vm_hwm_bytes: rss().map_or(0, |r| r.1),
            step_bytes: sb,
            dynamics_gib_s: dyn_gib,
            triad_gib_s: triad_gib,
            fraction_of_triad: dyn_gib / triad_gib,
            cores_used: t.cpu / t.wall.as_secs_f64(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> ScalingOptions {
        ScalingOptions {
            sizes: vec![2],
            thread_counts: vec![1],
            steps: 1,
            triad_len: 1 << 16,
            ..ScalingOptions::default()
        }
    }

    #[test]
    fn a_tiny_block_gives_one_row_per_thread_count() {
        let mut seen = 0;
        let r = scaling(&tiny(), &mut |_| seen += 1).unwrap();
        assert_eq!((r.rows.len(), seen), (1, 1));
        let row = &r.rows[0];
        assert_eq!((row.tets, row.nodes, row.n), (48, 27, 2));
        assert_eq!(row.step_bytes, step_bytes(27, row.springs));
        assert!(row.query_hits > 0, "the blade stands in the block");
    }

    #[test]
    fn check_names_the_offending_value() {
        let with = |f: fn(&mut ScalingOptions)| {
            let mut o = tiny();
            f(&mut o);
            o.check().unwrap_err()
        };
        assert!(matches!(
            with(|o| o.sizes = vec![2, 121]),
            ScalingRunError::Size(121)
        ));
        assert!(matches!(with(|o| o.sizes.clear()), ScalingRunError::NoSizes));
        assert!(matches!(
            with(|o| o.thread_counts = vec![0]),
            ScalingRunError::ThreadCount(0)
        ));
        assert!(matches!(with(|o| o.steps = 0), ScalingRunError::Steps(0)));
        assert!(matches!(
            with(|o| o.triad_len = 10),
            ScalingRunError::TriadLen(10)
        ));
        assert!(matches!(with(|o| o.dt = f32::NAN), ScalingRunError::Dt(_)));
        assert!(tiny().check().is_ok());
    }
}
