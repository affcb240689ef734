//! Replaying a journal: the recorded scene loaded again (its hash checked), then every
//! record re-applied in order, each mark's state hash compared.

use super::*;

/// How to replay.
#[derive(Clone, Debug, Default)]
pub struct ReplayOptions {
    /// Threads of the simulation pool (default: as recorded).
    pub threads: Option<usize>,
    /// Load this scene file instead of the recorded path (its hash must still match).
    pub scene: Option<PathBuf>,
}

/// What a replay found.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Steps re-run.
    pub steps: u64,
    /// Pose records applied (accepted or refused again).
    pub poses: u64,
    /// Poses the replay refused (should equal the recorded refusals).
    pub poses_refused: u64,
    /// Marks whose hash was compared.
    pub marks_checked: u64,
    /// The first mark (its step) whose hash differed, if any.
    pub first_divergence: Option<u64>,
    /// Whether the journal has its `end` (or `failed`) record.
    pub complete: bool,
    /// The torn last line, if any.
    pub torn: Option<TornRecord>,
    /// The recorded final hash (`end`, else the last mark).
    pub recorded_hash: Option<String>,
    /// The replayed final hash.
    pub replayed_hash: String,
    /// Recorded and replayed hashes agree (and every mark agreed).
    pub matches: bool,
    /// Recorded step failures reproduced at the same step.
    pub failures_reproduced: u64,
    /// Recorded fallbacks (a rejected step re-run on the scene's fallback) the replay
    /// reproduced at the same step.
    pub fallbacks_reproduced: u64,
    /// Threads the replay ran with.
    pub threads: usize,
    /// Records after the last mark of a journal without `end` (not replayed: no hash to
    /// compare them with).
    pub records_after_last_mark: u64,
}

/// Re-runs the session of `journal`: loads its scene (checking the file hash and the
/// initial state hash), applies every record at its step, finishes the cut if the session
/// ended normally, and compares the hashes.
pub fn replay(journal: &Journal, options: &ReplayOptions) -> anyhow::Result<(Simulation, ReplayReport)> {
    let (sim, threads) = load_recorded(&journal.header, options)?;
    let mut replay = Replay {
        sim,
        report: ReplayReport {
            threads,
            torn: journal.torn.clone(),
            ..Default::default()
        },
        last_mark: None,
    };
    for r in replay.replayed_records(journal) {
        replay.apply(r)?;
    }
    Ok(replay.finish())
}

/// Loads the recorded scene (or [`ReplayOptions::scene`]) as the session did, checking
/// the scene file's hash, `dt` and the initial state hash; returns it and its threads.
fn load_recorded(h: &JournalHeader, options: &ReplayOptions) -> anyhow::Result<(Simulation, usize)> {
    let scene = options.scene.clone().unwrap_or_else(|| h.scene.clone());
    check_scene_hash(h, &scene)?;
    let mut loaded = load_scene(&scene)?;
    let threads = options.threads.unwrap_or(h.threads);
    if !(1..=256).contains(&threads) {
        bail!("threads {threads} must be in 1..=256");
    }
    loaded.threads = threads;
    let mut sim = Simulation::new(loaded, h.cut.into())?;
    sim.set_dynamics(h.dynamics);
    if sim.scene().parameters().dt.to_bits() != h.dt.to_bits() {
        bail!(
            "scene dt {} differs from the recorded {}",
            sim.scene().parameters().dt,
            h.dt
        );
    }
    let initial = hex(sim.state_hash());
    if initial != h.initial_hash {
        bail!(
            "the loaded scene has state hash {initial}, the journal recorded {}: a mesh it loads changed",
            h.initial_hash
        );
    }
    Ok((sim, threads))
}

/// Fails unless the bytes of `scene` hash as the journal recorded.
fn check_scene_hash(h: &JournalHeader, scene: &Path) -> anyhow::Result<()> {
    let bytes = std::fs::read(scene).with_context(|| format!("cannot read scene {}", scene.display()))?;
    let scene_hash = hex(fnv1a64(&bytes));
    if scene_hash != h.scene_fnv1a64 {
        bail!(
            "scene {} has hash {scene_hash}, the journal recorded {}: the scene changed since the session",
            scene.display(),
            h.scene_fnv1a64
        );
    }
    Ok(())
}

/// A replay under way: the simulation, the report so far and the last hash recorded.
struct Replay {
    sim: Simulation,
    report: ReplayReport,
    /// The hash of the last `mark`, `failed` or `end` record applied.
    last_mark: Option<String>,
}

impl Replay {
    /// The records to replay: up to the `end` or `failed` record, or without one (a
    /// crash) up to the last mark, whose hash is the last one known.
    fn replayed_records<'j>(&mut self, journal: &'j Journal) -> &'j [Record] {
        let terminal = journal
            .records
            .iter()
            .position(|r| matches!(r, Record::End { .. } | Record::Failed { .. }));
        match terminal {
            Some(i) => &journal.records[..=i],
            None => {
                let n = journal
                    .records
                    .iter()
                    .rposition(|r| matches!(r, Record::Mark { .. }))
                    .map_or(0, |i| i + 1);
                self.report.records_after_last_mark = (journal.records.len() - n) as u64;
                &journal.records[..n]
            }
        }
    }

    /// Steps until `target` steps have been taken.
    fn step_to(&mut self, target: u64) -> anyhow::Result<()> {
        while self.sim.totals().steps < target {
            self.sim
                .step()
                .with_context(|| format!("replayed step {} was rejected", self.sim.totals().steps))?;
            self.report.steps += 1;
        }
        Ok(())
    }

    /// Applies one record at its step.
    fn apply(&mut self, r: &Record) -> anyhow::Result<()> {
        match r {
            Record::Pose {
                step,
                tool,
                p,
                q,
                jaw,
                accepted,
                ..
            } => {
                self.step_to(*step)?;
                let pose = Pose {
                    position: Vec3::from_array(p.map(f32::from_bits)),
                    orientation: Quat::from_array(q.map(f32::from_bits)),
                };
                self.pose(*step, *tool, pose, *jaw, *accepted)?;
            }
            Record::Reacquire { step, .. } => {
                self.step_to(*step)?;
                self.sim.reacquire_tools();
            }
            Record::Mark { step, hash, .. } => self.mark(*step, hash)?,
            Record::Fallback { step, object, .. } => self.fallback(*step, *object)?,
            Record::Failed { step, hash, .. } => self.failed(*step, hash)?,
            Record::End { steps, hash, .. } => {
                self.step_to(*steps)?;
                self.sim.finish();
                self.report.complete = true;
                self.last_mark = Some(hash.clone());
            }
        }
        Ok(())
    }

    /// Applies a recorded pose (and jaw) of `tool` before step `step`; fails unless the
    /// simulation accepts or refuses it as it did in the session.
    fn pose(
        &mut self,
        step: u64,
        tool: u32,
        pose: Pose,
        jaw: Option<u32>,
        accepted: bool,
    ) -> anyhow::Result<()> {
        self.report.poses += 1;
        let sim = &mut self.sim;
        let ok = sim
            .set_tool_pose(tool, pose)
            .and_then(|()| jaw.map_or(Ok(()), |j| sim.set_tool_jaw(tool, f32::from_bits(j))))
            .is_ok();
        if !ok {
            self.report.poses_refused += 1;
        }
        if ok != accepted {
            bail!(
                "pose of tool {tool} before step {step}: recorded {}, replay {}",
                if accepted { "accepted" } else { "refused" },
                if ok { "accepted" } else { "refused" }
            );
        }
        Ok(())
    }

    /// Steps to a mark and compares its hash (the first divergence is kept).
    fn mark(&mut self, step: u64, hash: &str) -> anyhow::Result<()> {
        self.step_to(step)?;
        self.report.marks_checked += 1;
        if self.report.first_divergence.is_none() && hex(self.sim.state_hash()) != *hash {
            self.report.first_divergence = Some(step);
        }
        self.last_mark = Some(hash.to_owned());
        Ok(())
    }

    /// Re-runs the step that went on its fallback; fails unless `object` went on it again.
    fn fallback(&mut self, step: u64, object: usize) -> anyhow::Result<()> {
        self.step_to(step + 1)?;
        if !self.sim.pipeline().on_fallback(object) {
            bail!("object {object} went on its fallback at step {step} in the session but not in the replay");
        }
        self.report.fallbacks_reproduced += 1;
        Ok(())
    }

    /// Re-runs the step that was rejected; fails unless it is rejected again.
    fn failed(&mut self, step: u64, hash: &str) -> anyhow::Result<()> {
        self.step_to(step)?;
        match self.sim.step() {
            Err(_) => self.report.failures_reproduced += 1,
            Ok(()) => bail!("step {step} was rejected in the session but not in the replay"),
        }
        self.report.complete = true;
        self.last_mark = Some(hash.to_owned());
        Ok(())
    }

    /// Compares the replayed final hash with the last one recorded.
    fn finish(self) -> (Simulation, ReplayReport) {
        let mut report = self.report;
        let replayed = hex(self.sim.state_hash());
        report.matches =
            report.first_divergence.is_none() && self.last_mark.as_deref() == Some(replayed.as_str());
        report.recorded_hash = self.last_mark;
        report.replayed_hash = replayed;
        (self.sim, report)
    }
}

/// Reads and replays `path` (what `incise replay` does).
pub fn replay_file(path: &Path, options: &ReplayOptions) -> anyhow::Result<(Simulation, ReplayReport)> {
    let journal = Journal::read(path).map_err(|e| anyhow!(e))?;
    replay(&journal, options)
}
