//! Session journals: everything needed to re-run a session bit for bit, written while it
//! runs, and the replay that re-runs it.
//!
//! # Format (version 1)
//!
//! A journal is UTF-8 text, one JSON object per line (JSON Lines). The first line is the
//! [`JournalHeader`]:
//!
//! ```text
//! {"format":"incise-journal","version":1,"scene":"/abs/demo.toml","scene_fnv1a64":"0x…",
//!  "seed":0,"threads":1,"dt":0.001,"dynamics":true,
//!  "cut":{"snap_epsilon":0.0,"mid_node":false,"direction_tolerance":0.25},
//!  "initial_hash":"0x…","session":"demo-…","created_unix_s":…}
//! ```
//!
//! Every following line is one [`Record`], tagged by `"k"`:
//!
//! - `pose`: a tool state as the core received it: the simulation `step` before which it
//!   was applied (the number of steps already taken), `tool`, the sender's `seq` and
//!   `time_ns`, the core's clock `core_ns`, the position `p`, quaternion `q` and `jaw` as
//!   IEEE-754 **bit patterns** (`u32`, so replay is exact and NaNs survive), `buttons`, and whether
//!   the simulation `accepted` it (refused poses are replayed too and refused again).
//! - `reacquire`: the haptic process restarted; every tool starts a new sweep.
//! - `mark`: written at least every [`FLUSH_INTERVAL`] (0.1 s) together with a flush to the
//!   OS: the steps taken so far and the [`Simulation::state_hash`] at that point.
//! - `failed`: a step was rejected and the session ended with that error (the reason, as
//!   the pipeline gave it, and the state hash after it); replay reproduces the rejection.
//! - `end`: the session ended normally: total steps, the final state hash (after the open
//!   cuts were finished), and why it ended.
//!
//! Hashes are `"0x"` + 16 hex digits (FNV-1a 64, see [`incise_core::sim::hash`]).
//!
//! # Crashes
//!
//! The writer flushes to the OS at every `mark`, so a crash of the process (SIGKILL, a
//! panic) loses at most the last 0.1 s. A crash can leave a torn last line: the reader
//! tolerates it and reports it ([`Journal::torn`]); a malformed line anywhere else is an
//! error. A journal without `end` replays up to its last record and compares with the last
//! mark.
//!
//! The simulation draws no random numbers; `seed` is recorded as 0 and kept for the day it
//! does.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, anyhow, bail};
use glam::{Quat, Vec3};
use incise_core::cut::CutParameters;
use incise_ipc::ToolState;
use serde::{Deserialize, Serialize};

use incise_core::sim::hash::fnv1a64;
use incise_core::sim::scene_file::load_scene;
use incise_core::sim::{Pose, Simulation};

/// The value of the header's `format` field.
pub const FORMAT: &str = "incise-journal";
/// The format version this code writes and reads.
pub const VERSION: u32 = 1;
/// The writer flushes (and writes a `mark`) at least this often.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(100);

/// A hash as the journal writes it.
pub fn hex(h: u64) -> String {
    format!("0x{h:016x}")
}

/// The cut parameters, as recorded.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CutRecord {
    /// [`CutParameters::snap_epsilon`].
    pub snap_epsilon: f32,
    /// [`CutParameters::mid_node`].
    pub mid_node: bool,
    /// [`CutParameters::direction_tolerance`].
    pub direction_tolerance: f32,
}

impl From<CutParameters> for CutRecord {
    fn from(c: CutParameters) -> Self {
        Self {
            snap_epsilon: c.snap_epsilon,
            mid_node: c.mid_node,
            direction_tolerance: c.direction_tolerance,
        }
    }
}

impl From<CutRecord> for CutParameters {
    fn from(c: CutRecord) -> Self {
        Self {
            snap_epsilon: c.snap_epsilon,
            mid_node: c.mid_node,
            direction_tolerance: c.direction_tolerance,
        }
    }
}

/// The first line of a journal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JournalHeader {
    /// Always [`FORMAT`].
    pub format: String,
    /// [`VERSION`] of the writer.
    pub version: u32,
    /// The scene file (absolute path).
    pub scene: PathBuf,
    /// FNV-1a 64 of the scene file's bytes.
    pub scene_fnv1a64: String,
    /// Random seed (the pipeline draws none; 0).
    pub seed: u64,
    /// Threads of the simulation pool.
    pub threads: usize,
    /// Time step (s), from the scene.
    pub dt: f32,
    /// Whether dynamics ran.
    pub dynamics: bool,
    /// Cut parameters.
    pub cut: CutRecord,
    /// [`Simulation::state_hash`] right after loading.
    pub initial_hash: String,
    /// Session name.
    pub session: String,
    /// Wall-clock start (seconds since the Unix epoch).
    pub created_unix_s: u64,
}

impl JournalHeader {
    /// The header of a session on `scene` (read again to hash it), as `sim` was built.
    pub fn new(
        scene: &Path,
        sim: &Simulation,
        cut: CutParameters,
        threads: usize,
        session: &str,
    ) -> anyhow::Result<Self> {
        let bytes = std::fs::read(scene).with_context(|| format!("cannot read scene {}", scene.display()))?;
        let abs = std::fs::canonicalize(scene).unwrap_or_else(|_| scene.to_path_buf());
        Ok(Self {
            format: FORMAT.into(),
            version: VERSION,
            scene: abs,
            scene_fnv1a64: hex(fnv1a64(&bytes)),
            seed: 0,
            threads,
            dt: sim.scene().parameters().dt,
            dynamics: sim.dynamics_enabled(),
            cut: cut.into(),
            initial_hash: hex(sim.state_hash()),
            session: session.into(),
            created_unix_s: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        })
    }
}

/// One journal line after the header.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "k", rename_all = "snake_case")]
pub enum Record {
    /// A tool state applied before step `step`.
    Pose {
        /// Steps taken before this pose was applied.
        step: u64,
        /// Tool id.
        tool: u32,
        /// Sender's sequence number.
        seq: u64,
        /// Sender's clock (ns).
        time_ns: u64,
        /// Core clock at receipt (ns since the session started).
        core_ns: u64,
        /// Position bits.
        p: [u32; 3],
        /// Quaternion bits `[x, y, z, w]`.
        q: [u32; 4],
        /// Jaw angle bits (radians), applied after the pose; absent: the jaw is not set.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        jaw: Option<u32>,
        /// Button flags.
        buttons: u32,
        /// Whether the simulation accepted the pose.
        accepted: bool,
    },
    /// The haptic process restarted; every tool starts a new sweep.
    Reacquire {
        /// Steps taken.
        step: u64,
        /// Core clock (ns).
        core_ns: u64,
    },
    /// A checkpoint: steps taken and the state hash then (written with each flush).
    Mark {
        /// Steps taken.
        step: u64,
        /// Core clock (ns).
        core_ns: u64,
        /// [`Simulation::state_hash`].
        hash: String,
    },
    /// Step `step` was rejected for object `object`, rolled back and re-run on the
    /// scene's fallback; the object stays on it and the session went on.
    Fallback {
        /// The step that was re-run (steps taken before it).
        step: u64,
        /// Core clock (ns).
        core_ns: u64,
        /// Index of the object.
        object: usize,
        /// The fallback it runs on (`substeps:N` or an integrator name).
        fallback: String,
        /// Why the step was rejected.
        reason: String,
    },
    /// A step was rejected and the session ended with that error.
    Failed {
        /// Steps taken (the rejected step would have been this one).
        step: u64,
        /// Core clock (ns).
        core_ns: u64,
        /// The pipeline's reason.
        reason: String,
        /// [`Simulation::state_hash`] after the rejected step (the cut applied, the
        /// dynamics not).
        hash: String,
    },
    /// The session ended normally.
    End {
        /// Steps taken.
        steps: u64,
        /// Core clock (ns).
        core_ns: u64,
        /// Final state hash (after the open cuts were finished).
        hash: String,
        /// Why it ended.
        reason: String,
    },
}

impl Record {
    /// A `pose` record of tool state `s`, applied before step `step` at core clock
    /// `core_ns`, and whether the simulation `accepted` it.
    pub fn pose(step: u64, core_ns: u64, s: &ToolState, accepted: bool) -> Self {
        Record::Pose {
            step,
            tool: s.tool_id,
            seq: s.sequence,
            time_ns: s.timestamp_ns,
            core_ns,
            p: s.position.map(f32::to_bits),
            q: s.orientation.map(f32::to_bits),
            jaw: Some(s.jaw.to_bits()),
            buttons: s.buttons,
            accepted,
        }
    }
}

/// Writes a journal while a session runs.
#[derive(Debug)]
pub struct JournalWriter {
    out: BufWriter<File>,
    path: PathBuf,
    last_flush: Instant,
    records: u64,
}

impl JournalWriter {
    /// Creates (truncates) `path` and writes the header, flushed.
    pub fn create(path: &Path, header: &JournalHeader) -> anyhow::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let file = File::create(path).with_context(|| format!("cannot create journal {}", path.display()))?;
        let mut w = Self {
            out: BufWriter::new(file),
            path: path.to_path_buf(),
            last_flush: Instant::now(),
            records: 0,
        };
        w.line(header)?;
        w.flush()?;
        Ok(w)
    }

    /// The journal's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records written (not counting the header).
    pub fn records(&self) -> u64 {
        self.records
    }

    fn line<T: Serialize>(&mut self, v: &T) -> anyhow::Result<()> {
        let mut s = serde_json::to_string(v).context("encoding a journal record")?;
        s.push('\n');
        self.out
            .write_all(s.as_bytes())
            .with_context(|| format!("writing journal {}", self.path.display()))
    }

    /// Appends a record (buffered; see [`JournalWriter::tick`]).
    pub fn record(&mut self, r: &Record) -> anyhow::Result<()> {
        self.records += 1;
        self.line(r)
    }

    /// Writes what is buffered to the OS.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.last_flush = Instant::now();
        self.out
            .flush()
            .with_context(|| format!("flushing journal {}", self.path.display()))
    }

    /// Called once per loop iteration: when [`FLUSH_INTERVAL`] has passed since the last
    /// flush, writes a `mark` (steps and state hash of `sim`) and flushes.
    pub fn tick(&mut self, sim: &Simulation, core_ns: u64) -> anyhow::Result<()> {
        if self.last_flush.elapsed() < FLUSH_INTERVAL {
            return Ok(());
        }
        self.record(&Record::Mark {
            step: sim.totals().steps,
            core_ns,
            hash: hex(sim.state_hash()),
        })?;
        self.flush()
    }

    /// Writes the `end` record, flushes and syncs the file to disk.
    pub fn end(&mut self, sim: &Simulation, core_ns: u64, reason: &str) -> anyhow::Result<()> {
        self.record(&Record::End {
            steps: sim.totals().steps,
            core_ns,
            hash: hex(sim.state_hash()),
            reason: reason.into(),
        })?;
        self.flush()?;
        self.out
            .get_ref()
            .sync_all()
            .with_context(|| format!("syncing journal {}", self.path.display()))
    }
}

/// A torn last line (a crash mid-write), tolerated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TornRecord {
    /// 1-based line number.
    pub line: usize,
    /// Its length in bytes.
    pub bytes: usize,
    /// Why it did not parse.
    pub error: String,
}

/// A journal as read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Journal {
    /// The header.
    pub header: JournalHeader,
    /// The records, in order.
    pub records: Vec<Record>,
    /// A torn last line, if the writer crashed mid-line.
    pub torn: Option<TornRecord>,
}

/// Why a journal cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// The file cannot be read.
    #[error("cannot read journal {path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: std::io::Error,
    },
    /// The file is empty or its first line is not a header.
    #[error("{path}: line 1 is not an incise journal header: {reason}")]
    BadHeader {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A version this code does not read.
    #[error("{path}: journal version {found}, this incise reads version {VERSION}")]
    Version {
        /// The file.
        path: PathBuf,
        /// The version found.
        found: u32,
    },
    /// A record before the last line is malformed (not a crash: a damaged file).
    #[error("{path}: line {line}: malformed record: {reason}")]
    BadRecord {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Why.
        reason: String,
    },
}

impl Journal {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Self, JournalError> {
        let bytes = std::fs::read(path).map_err(|cause| JournalError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::parse(&bytes, path)
    }

    /// Parses journal bytes; `path` only names the source in errors.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self, JournalError> {
        let mut lines: Vec<&[u8]> = bytes.split(|&b| b == b'\n').collect();
        // A complete file ends with '\n': the split leaves an empty last piece.
        let complete_last = lines.last().is_some_and(|l| l.is_empty());
        if complete_last {
            lines.pop();
        }
        let first = lines.first().ok_or_else(|| JournalError::BadHeader {
            path: path.to_path_buf(),
            reason: "empty file".into(),
        })?;
        let header = parse_header(first, path)?;
        let (records, torn) = parse_records(&lines, complete_last, path)?;
        Ok(Self {
            header,
            records,
            torn,
        })
    }

    /// The `end` record, if the session ended normally.
    pub fn end(&self) -> Option<&Record> {
        self.records
            .iter()
            .rev()
            .find(|r| matches!(r, Record::End { .. }))
    }
}

/// The header line: a JSON [`JournalHeader`] of [`FORMAT`] and [`VERSION`].
fn parse_header(first: &[u8], path: &Path) -> Result<JournalHeader, JournalError> {
    let p = || path.to_path_buf();
    let header: JournalHeader = std::str::from_utf8(first)
        .map_err(|e| e.to_string())
        .and_then(|s| serde_json::from_str(s).map_err(|e| e.to_string()))
        .map_err(|reason| JournalError::BadHeader { path: p(), reason })?;
    if header.format != FORMAT {
        return Err(JournalError::BadHeader {
            path: p(),
            reason: format!("format is {:?}, not {FORMAT:?}", header.format),
        });
    }
    if header.version != VERSION {
        return Err(JournalError::Version {
            path: p(),
            found: header.version,
        });
    }
    Ok(header)
}

/// The records after the header line, and a torn last line (one without its newline,
/// `complete_last` false, or one that does not parse).
fn parse_records(
    lines: &[&[u8]],
    complete_last: bool,
    path: &Path,
) -> Result<(Vec<Record>, Option<TornRecord>), JournalError> {
    let mut records = Vec::with_capacity(lines.len());
    let n = lines.len();
    for (i, line) in lines.iter().enumerate().skip(1) {
        let parsed = std::str::from_utf8(line)
            .map_err(|e| e.to_string())
            .and_then(|s| serde_json::from_str::<Record>(s).map_err(|e| e.to_string()));
        let last = i + 1 == n;
        let torn = |error| TornRecord {
            line: i + 1,
            bytes: line.len(),
            error,
        };
        // A last line without its newline was cut mid-write, even if it parses.
        if last && !complete_last {
            let error = parsed.err().unwrap_or_else(|| "no line end".into());
            return Ok((records, Some(torn(error))));
        }
        match parsed {
            Ok(r) => records.push(r),
            Err(reason) if last => return Ok((records, Some(torn(reason)))),
            Err(reason) => {
                return Err(JournalError::BadRecord {
                    path: path.to_path_buf(),
                    line: i + 1,
                    reason,
                });
            }
        }
    }
    Ok((records, None))
}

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
