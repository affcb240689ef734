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

mod replay;
pub use replay::{ReplayOptions, ReplayReport, replay, replay_file};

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
