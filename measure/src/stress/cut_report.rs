//! The cut run's report: every interaction loop as measured, the paper's rows at
//! milestones of primitives cut, and loop-time statistics (the field names are the JSON
//! keys of `incise stress --json`).

use std::collections::BTreeMap;

use serde::Serialize;

/// The paper's milestones; after 100 the rows double (200, 400, …) up to the total.
const MILESTONES: [usize; 6] = [0, 1, 25, 50, 75, 100];

/// One interaction loop, as measured.
#[derive(Clone, Debug, Default, Serialize)]
pub struct LoopSample {
    /// Wall time of the whole loop (ms).
    pub loop_ms: f64,
    /// Dynamics stage (ms).
    pub dynamics_ms: f64,
    /// Collision detection (ms), including the BVH refit.
    pub collision_ms: f64,
    /// The BVH refit part of `collision_ms` (ms).
    pub refit_ms: f64,
    /// Cutting, including the object update after a re-mesh (ms).
    pub cut_ms: f64,
    /// Force model (ms).
    pub force_ms: f64,
    /// Nodes whose position the loop changed.
    pub nodes_updated: usize,
    /// Primitives cut permanently so far.
    pub primitives_cut: usize,
    /// Permanent primitives created so far.
    pub primitives_created: usize,
    /// The tool touched or cut the mesh in this loop.
    pub cutting: bool,
}

/// One row of the paper's table: the first interaction loop to reach a milestone.
#[derive(Clone, Debug, Serialize)]
pub struct MilestoneRow {
    /// The milestone (primitives cut).
    pub milestone: usize,
    /// Index of the interaction loop that reached it.
    pub step: usize,
    /// Primitives cut after that loop.
    pub primitives_cut: usize,
    /// Permanent primitives created after that loop.
    pub primitives_created: usize,
    /// Time of that interaction loop (ms).
    pub loop_ms: f64,
    /// Mean loop time since the previous row (ms).
    pub mean_loop_ms: f64,
    /// Object update: the dynamics stage (ms).
    pub object_update_ms: f64,
    /// Nodes the dynamics moved.
    pub nodes_updated: usize,
    /// Collision detection (ms), including the BVH refit.
    pub collision_detection_ms: f64,
    /// The BVH refit part of `collision_detection_ms` (ms).
    pub refit_ms: f64,
    /// Collision response = time to cut + force model (ms).
    pub collision_response_ms: f64,
    /// Time to cut (ms).
    pub time_to_cut_ms: f64,
    /// Time to order nodes (ms; no integrator has a separate ordering pass).
    pub ordering_ms: f64,
}

/// Loop-time statistics of a cut run.
#[derive(Clone, Debug, Default, Serialize)]
pub struct LoopSummary {
    /// Mean loop (ms).
    pub mean_loop_ms: f64,
    /// Median loop (ms).
    pub median_loop_ms: f64,
    /// 99th percentile (ms).
    pub p99_loop_ms: f64,
    /// Longest loop (ms).
    pub max_loop_ms: f64,
    /// Loops per second over the loops in which the tool touched or cut the mesh.
    pub rate_while_cutting_hz: f64,
    /// Mean of each stage over all loops (ms): dynamics, collision, cut, force.
    pub mean_stage_ms: [f64; 4],
    /// Mean BVH refit per loop (ms; part of the collision stage).
    pub mean_refit_ms: f64,
    /// Median loop time over the loops that re-meshed (ms; 0 when none did).
    pub median_remesh_loop_ms: f64,
}

/// The report of a cut run (the JSON of `incise stress --json`).
#[derive(Clone, Debug, Serialize)]
pub struct CutRunReport {
    /// Mesh file, or `block N`.
    pub mesh: String,
    /// surface / layered / volume.
    pub kind: String,
    /// Tool kind.
    pub tool: String,
    /// Integrator name.
    pub integrator: String,
    /// Threads of the simulation pool.
    pub threads: usize,
    /// Time step (s).
    pub dt: f32,
    /// Counts before the cut.
    pub nodes: usize,
    /// Springs before the cut.
    pub springs: usize,
    /// Live triangles before the cut.
    pub triangles: usize,
    /// Live tets before the cut (0 for surfaces).
    pub tets: usize,
    /// Blade length (mesh units).
    pub blade_length: f32,
    /// Setup times (ms): read, build, simulation (BVH build).
    pub setup_ms: BTreeMap<String, f64>,
    /// Interaction loops run.
    pub loops: usize,
    /// Wall time of all the interaction loops (s).
    pub wall_seconds: f64,
    /// CPU time (user + system, all threads) the process used over those loops (s; 10 ms
    /// resolution; NaN where `/proc` is missing): the share of a core the run got.
    pub cpu_seconds: f64,
    /// Re-meshing the records still open after the stroke (ms).
    pub finish_ms: f64,
    /// Primitives cut permanently, in all.
    pub primitives_cut: usize,
    /// Permanent primitives created, in all.
    pub primitives_created: usize,
    /// Nodes created by cuts.
    pub nodes_created: usize,
    /// Records skipped (pattern not handled).
    pub skipped_cases: usize,
    /// Re-meshes whose plan failed validation.
    pub failed_remeshes: usize,
    /// Loop statistics.
    pub summary: LoopSummary,
    /// The paper's rows.
    pub rows: Vec<MilestoneRow>,
    /// Every loop.
    pub per_loop: Vec<LoopSample>,
}

/// The milestones for a run that cut `total` primitives.
pub fn milestones(total: usize) -> Vec<usize> {
    let mut m: Vec<usize> = MILESTONES.iter().copied().filter(|&x| x <= total).collect();
    let mut x = 200;
    while x <= total {
        m.push(x);
        x *= 2;
    }
    if total > 0 && m.last() != Some(&total) {
        m.push(total);
    }
    m
}

/// The paper's rows from the per-loop samples: one per milestone of [`milestones`],
/// at the first loop that reached it (a loop reaching several gives one row).
pub fn rows(loops: &[LoopSample]) -> Vec<MilestoneRow> {
    let total = loops.last().map_or(0, |l| l.primitives_cut);
    let mut out = Vec::new();
    let mut prev = 0usize;
    for m in milestones(total) {
        let Some(i) = loops.iter().position(|l| l.primitives_cut >= m) else {
            continue;
        };
        if out.last().is_some_and(|r: &MilestoneRow| r.step == i) {
            continue;
        }
        let l = &loops[i];
        let window = &loops[prev.min(i)..=i];
        out.push(MilestoneRow {
            milestone: m,
            step: i,
            primitives_cut: l.primitives_cut,
            primitives_created: l.primitives_created,
            loop_ms: l.loop_ms,
            mean_loop_ms: window.iter().map(|x| x.loop_ms).sum::<f64>() / window.len() as f64,
            object_update_ms: l.dynamics_ms,
            nodes_updated: l.nodes_updated,
            collision_detection_ms: l.collision_ms,
            refit_ms: l.refit_ms,
            collision_response_ms: l.cut_ms + l.force_ms,
            time_to_cut_ms: l.cut_ms,
            ordering_ms: 0.0,
        });
        prev = i + 1;
    }
    out
}

/// Loop-time statistics of the per-loop samples (all zero when there are none).
pub fn summary(loops: &[LoopSample]) -> LoopSummary {
    if loops.is_empty() {
        return LoopSummary::default();
    }
    let mut t: Vec<f64> = loops.iter().map(|l| l.loop_ms).collect();
    t.sort_by(f64::total_cmp);
    let q = |f: f64| t[((t.len() - 1) as f64 * f).round() as usize];
    let n = loops.len() as f64;
    let cutting: Vec<f64> = loops.iter().filter(|l| l.cutting).map(|l| l.loop_ms).collect();
    let stage = |f: fn(&LoopSample) -> f64| loops.iter().map(f).sum::<f64>() / n;
    LoopSummary {
        mean_loop_ms: t.iter().sum::<f64>() / n,
        median_loop_ms: q(0.5),
        p99_loop_ms: q(0.99),
        max_loop_ms: t[t.len() - 1],
        rate_while_cutting_hz: if cutting.is_empty() {
            0.0
        } else {
            1e3 * cutting.len() as f64 / cutting.iter().sum::<f64>()
        },
        mean_stage_ms: [
            stage(|l| l.dynamics_ms),
            stage(|l| l.collision_ms),
            stage(|l| l.cut_ms),
            stage(|l| l.force_ms),
        ],
        mean_refit_ms: stage(|l| l.refit_ms),
        median_remesh_loop_ms: median_remesh_loop_ms(loops),
    }
}

/// The median time of the loops that cut more primitives than the loop before (0 when
/// none did).
fn median_remesh_loop_ms(loops: &[LoopSample]) -> f64 {
    let mut r: Vec<f64> = loops
        .windows(2)
        .filter(|w| w[1].primitives_cut > w[0].primitives_cut)
        .map(|w| w[1].loop_ms)
        .collect();
    r.sort_by(f64::total_cmp);
    r.get(r.len() / 2).copied().unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(loop_ms: f64, primitives_cut: usize) -> LoopSample {
        LoopSample {
            loop_ms,
            primitives_cut,
            ..LoopSample::default()
        }
    }

    #[test]
    fn milestones_double_after_one_hundred_and_end_at_the_total() {
        assert_eq!(milestones(0), [0]);
        assert_eq!(milestones(30), [0, 1, 25, 30]);
        assert_eq!(milestones(100), [0, 1, 25, 50, 75, 100]);
        assert_eq!(milestones(450), [0, 1, 25, 50, 75, 100, 200, 400, 450]);
    }

    #[test]
    fn each_row_is_the_first_loop_to_reach_its_milestone() {
        let loops: Vec<LoopSample> = [0, 0, 30, 30, 40]
            .iter()
            .enumerate()
            .map(|(i, &c)| sample(i as f64 + 1.0, c))
            .collect();
        let r = rows(&loops);
        let at: Vec<(usize, usize)> = r.iter().map(|r| (r.milestone, r.step)).collect();
        // Loop 2 reaches milestones 1 and 25 at once: one row, at the first of them.
        assert_eq!(at, [(0, 0), (1, 2), (40, 4)]);
        // The mean covers the loops since the previous row: loops 1 and 2 (2 and 3 ms).
        assert_eq!(r[1].mean_loop_ms, 2.5);
    }

    #[test]
    fn the_remesh_median_counts_only_loops_that_cut_more() {
        let loops = [sample(1.0, 0), sample(9.0, 2), sample(2.0, 2), sample(5.0, 4)];
        let s = summary(&loops);
        assert_eq!(s.median_remesh_loop_ms, 9.0);
        assert_eq!(s.max_loop_ms, 9.0);
        assert_eq!(summary(&[]).mean_loop_ms, 0.0);
    }
}
