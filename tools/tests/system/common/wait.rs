//! Waiting for what the spawned processes do, never for a fixed time: a process exit, a line
//! on its stderr, records appearing in its session journal. Every wait has one limit,
//! [`HANG`], that only a hung process reaches; the polling sleeps inside the loops are short.

use std::io::{BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use incise_ipc::testing::WaitBound;
pub use incise_ipc::testing::wait_until;
use incise_tools::journal::Record;

/// How long any wait may take before the test fails as hung. Default 120 s: far beyond any
/// event of these tests on a loaded 2-core machine, well inside nextest's 5-minute kill.
pub const HANG: Duration = Duration::from_secs(120);

/// The `--duration` passed to a process only so that it cannot outlive a hung test (s); the
/// tests end their processes by signal once the event they wait for has happened.
pub const HANG_GUARD_S: &str = "150";

/// The bound of every [`wait_until`] of these tests: [`HANG`], polling every 5 ms.
pub const WAIT: WaitBound = WaitBound {
    limit: HANG,
    poll_every: Duration::from_millis(5),
};

/// Waits for `child` to exit; kills it and panics after [`HANG`].
pub fn wait_for_exit(child: &mut Child) -> ExitStatus {
    let end = Instant::now() + HANG;
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if Instant::now() > end {
            let _ = child.kill();
            panic!("hung: process {} did not exit within {HANG:?}", child.id());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Sends `SIG<sig>` (`TERM`, `STOP`, `CONT`, …) to `child`.
pub fn signal(child: &Child, sig: &str) {
    let st = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(child.id().to_string())
        .status()
        .unwrap();
    assert!(st.success(), "kill -{sig} {} failed", child.id());
}

/// Ends `child` with SIGTERM (both binaries then stop normally and write their reports) and
/// returns its exit status.
pub fn terminate(child: &mut Child) -> ExitStatus {
    signal(child, "TERM");
    wait_for_exit(child)
}

/// The lines a child writes to a pipe, read on a thread of their own so that the child
/// never blocks on a full pipe.
#[derive(Debug)]
pub struct Lines {
    rx: Receiver<String>,
    seen: Vec<String>,
}

impl Lines {
    /// Starts reading `pipe` (a child's `stderr` or `stdout`, taken from it).
    pub fn new(pipe: impl Read + Send + 'static) -> Self {
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            // Reads to the end even when nobody listens any more, so the child never blocks.
            for line in BufReader::new(pipe).lines() {
                let Ok(line) = line else { break };
                let _ = tx.send(line);
            }
        });
        Self { rx, seen: Vec::new() }
    }

    /// Waits for a line containing `needle` and returns it; panics after [`HANG`] or when
    /// the pipe closes first, showing every line seen.
    pub fn wait_for(&mut self, needle: &str) -> String {
        let end = Instant::now() + HANG;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left) {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.contains(needle) {
                        return line;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {
                    panic!(
                        "hung: no line with {needle:?} within {HANG:?}; seen:\n{}",
                        self.text()
                    )
                }
                Err(RecvTimeoutError::Disconnected) => {
                    panic!(
                        "the pipe closed before a line with {needle:?}; seen:\n{}",
                        self.text()
                    )
                }
            }
        }
    }

    /// Every line up to the end of the pipe (the child's exit), with those seen before.
    pub fn rest(mut self) -> String {
        let end = Instant::now() + HANG;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left) {
                Ok(line) => self.seen.push(line),
                Err(RecvTimeoutError::Disconnected) => return self.text(),
                Err(RecvTimeoutError::Timeout) => panic!("hung: the pipe stayed open {HANG:?}"),
            }
        }
    }

    fn text(&self) -> String {
        self.seen.join("\n")
    }
}

/// What a session journal being written holds so far (complete lines only).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JournalProgress {
    /// `pose` records.
    pub poses: usize,
    /// `mark` records (the core writes one every 0.1 s of its loop, with a flush).
    pub marks: usize,
    /// `reacquire` records (a haptic process restarted).
    pub reacquires: usize,
    /// The position of the last pose, mm.
    pub last_position: Option<[f32; 3]>,
}

/// Follows a journal that a core is writing, reading only what was appended since the last
/// look (the core flushes with every mark).
#[derive(Debug)]
pub struct JournalWatch {
    path: PathBuf,
    read: u64,
    partial: Vec<u8>,
    header_done: bool,
    progress: JournalProgress,
}

impl JournalWatch {
    /// Watches `path` (it need not exist yet).
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            read: 0,
            partial: Vec::new(),
            header_done: false,
            progress: JournalProgress::default(),
        }
    }

    /// Reads what was appended and returns the totals so far.
    pub fn poll(&mut self) -> JournalProgress {
        let Ok(mut f) = std::fs::File::open(&self.path) else {
            return self.progress;
        };
        let mut new = Vec::new();
        if f.seek(SeekFrom::Start(self.read)).is_err() || f.read_to_end(&mut new).is_err() {
            return self.progress;
        }
        self.read += new.len() as u64;
        self.partial.extend_from_slice(&new);
        while let Some(n) = self.partial.iter().position(|&b| b == b'\n') {
            let line: Vec<u8> = self.partial.drain(..=n).collect();
            if !std::mem::replace(&mut self.header_done, true) {
                continue; // the header line
            }
            self.count(&line);
        }
        self.progress
    }

    fn count(&mut self, line: &[u8]) {
        let Ok(r) = serde_json::from_slice::<Record>(line) else {
            return;
        };
        let p = &mut self.progress;
        match r {
            Record::Pose { p: bits, .. } => {
                p.poses += 1;
                p.last_position = Some(bits.map(f32::from_bits));
            }
            Record::Mark { .. } => p.marks += 1,
            Record::Reacquire { .. } => p.reacquires += 1,
            _ => {}
        }
    }

    /// Waits until `done` holds for the journal's progress and returns that progress; panics
    /// naming `what` after [`HANG`].
    pub fn wait(&mut self, what: &str, done: impl Fn(&JournalProgress) -> bool) -> JournalProgress {
        wait_until(&format!("{what} in {}", self.path.display()), WAIT, || {
            let p = self.poll();
            done(&p).then_some(p)
        })
    }
}
