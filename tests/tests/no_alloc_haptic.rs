//! The haptic loop's steady-state ticks allocate nothing of their own.
//!
//! A counting global allocator (over `std::alloc::System`) counts `alloc`, `alloc_zeroed`
//! and `realloc` calls, by size, made on a thread whose `COUNTING` flag is set. The loop runs in this
//! test's thread against an in-process fake core (its own thread, never counted) that answers
//! every tool state with a force model; the `stop` callback of `run_loop`, which runs on the
//! loop thread at the start of every tick, turns counting on once the core has answered
//! [`WARMUP`] states (start-up done: handshake, connections, first models) and stops the loop
//! once it has answered [`COUNTED`] more, so at least [`COUNTED`] whole ticks are counted,
//! each with a publish, a drained model, a handshake poll, a render and a log row. Every
//! allocating set-up (devices, files, the endpoint, the buffers) happens before.
//!
//! Cases: the null, scripted (a small stroke CSV) and replay (a small record file) devices
//! free-running, and the scripted device in lockstep. One `#[test]`, and per-thread counting,
//! so other tests in the process could not disturb it either.
//!
//! The sends included: iceoryx2 0.10.0 allocates a shared state per loaned sample, and the
//! workspace patches its `Publisher::send_copy` not to (`vendor/PATCHES.md`).
//! [`a_send_allocates_nothing`] pins the patch on its own; the loop test asserts zero
//! allocations of any size. See `docs/haptics.md`, "No allocation".

// The counting allocator implements the unsafe trait `GlobalAlloc`; each block forwards to
// `System` unchanged.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use incise_haptic_loop::device::{read_record, write_record};
use incise_haptic_loop::{
    DeviceLimits, ExitReason, HapticDevice, LoopConfig, NullDevice, ReplayDevice, ScriptedDevice, run_loop,
};
use incise_ipc::wire::contact;
use incise_ipc::{CoreEndpoint, ForceModel, HapticEndpoint, Hello, Role, ToolState};

/// Core answers before counting starts.
const WARMUP: u64 = 200;
/// Core answers counted over (at least this many ticks).
const COUNTED: u64 = 2000;
/// Longest a case may take: it only catches hangs.
const HANG: Duration = Duration::from_secs(60);
const LIMITS: DeviceLimits = DeviceLimits {
    max_force: 5.0,
    max_force_rate: 500.0,
};

/// Sizes at and above this share the last slot of [`BY_SIZE`].
const SIZES: usize = 1024;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
/// Counted allocations by requested size in bytes (`SIZES` and above in the last slot).
static BY_SIZE: [AtomicU64; SIZES + 1] = [const { AtomicU64::new(0) }; SIZES + 1];

thread_local! {
    /// Whether allocations on this thread are counted (const-initialised, no destructor: the
    /// allocator may read it without allocating).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn counting() -> bool {
    COUNTING.try_with(Cell::get).unwrap_or(false)
}

fn count(size: usize) {
    if counting() {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        BY_SIZE[size.min(SIZES)].fetch_add(1, Ordering::Relaxed);
    }
}

/// What was counted: the total and the count per size.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Counted {
    total: u64,
    by_size: Vec<(usize, u64)>,
}

/// Runs `f` on this thread with counting on (the results are read and reset outside).
fn counted<T>(f: impl FnOnce() -> T) -> (T, Counted) {
    let before = snapshot();
    COUNTING.set(true);
    let out = f();
    COUNTING.set(false);
    (out, snapshot().minus(&before))
}

fn snapshot() -> Counted {
    Counted {
        total: ALLOCATIONS.load(Ordering::Relaxed),
        by_size: (0..=SIZES)
            .map(|s| (s, BY_SIZE[s].load(Ordering::Relaxed)))
            .collect(),
    }
}

impl Counted {
    fn minus(&self, before: &Counted) -> Counted {
        Counted {
            total: self.total - before.total,
            by_size: self
                .by_size
                .iter()
                .zip(&before.by_size)
                .map(|(&(s, a), &(_, b))| (s, a - b))
                .filter(|&(_, n)| n > 0)
                .collect(),
        }
    }
}

/// `System`, counting allocations made while the current thread's `COUNTING` is set.
struct CountingAllocator;

// SAFETY: every method forwards its arguments unchanged to `System`, which upholds the
// `GlobalAlloc` contract; counting touches only an atomic and a const thread-local.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        // SAFETY: the caller's contract for `alloc` (non-zero size) is passed on as is.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` (every allocation goes through it) with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size);
        // SAFETY: `ptr`/`layout` came from `System`; `new_size` as the caller guarantees.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// A core thread answering every tool state with a spring model (flagged UNSTABLE now and
/// then, so the instability fade runs in the counted ticks too).
struct FakeCore {
    stop: Arc<AtomicBool>,
    answered: Arc<AtomicU64>,
    handle: JoinHandle<()>,
}

fn model(st: &ToolState) -> ForceModel {
    let mut m = ForceModel::zero(st.tool_id, st.sequence);
    m.f0 = [0.0, 0.5, 0.0];
    m.k = [-20.0, 0.0, 0.0, 0.0, -20.0, 0.0, 0.0, 0.0, -20.0];
    m.x0 = st.position;
    m.max_force = 2.0;
    m.contact_flags = contact::TOUCHING;
    if st.sequence % 500 >= 400 {
        m.contact_flags |= contact::UNSTABLE;
    }
    m
}

impl FakeCore {
    fn spawn(session: &str) -> Self {
        let (stop, answered) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicU64::new(0)));
        let (s, flag, n) = (session.to_string(), stop.clone(), answered.clone());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let mut core = CoreEndpoint::open(&s).unwrap();
            ready_tx.send(()).unwrap();
            let mut states = Vec::new();
            let since = Instant::now();
            while !flag.load(Ordering::Relaxed) && since.elapsed() < HANG {
                let _ = core.poll_handshake();
                core.latest_tool_states(&mut states).unwrap();
                for st in &states {
                    core.publish_force(&model(st)).unwrap();
                    n.fetch_add(1, Ordering::Relaxed);
                }
                let _ = core.peer_status();
                std::thread::sleep(Duration::from_micros(100));
            }
        });
        ready_rx.recv().unwrap();
        Self {
            stop,
            answered,
            handle,
        }
    }

    fn finish(self) {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap();
    }
}

/// One counted window of a loop run.
#[derive(Debug)]
struct Window {
    counted: Counted,
    /// Ticks inside the window (at least [`COUNTED`]).
    ticks: u64,
    /// Its wall time (it held a hello per 100 ms, a status per 100 ticks).
    wall: Duration,
}

/// Allocations of 100 `publish_tool_state` calls after the first ten (connections, first
/// loans).
fn send_allocations() -> Counted {
    const SENDS: u64 = 100;
    let session = format!("noalloc-send-{}", std::process::id());
    let core = CoreEndpoint::open(&session).unwrap();
    let mut haptic = HapticEndpoint::connect(&session, Hello::new(Role::Haptic, &[0])).unwrap();
    let state = |seq| ToolState::new(0, seq, [0.0; 3], [0.0, 0.0, 0.0, 1.0], 0.0);
    for seq in 1..=10 {
        haptic.publish_tool_state(&state(seq)).unwrap();
    }
    let ((), c) = counted(|| {
        for seq in 11..11 + SENDS {
            haptic.publish_tool_state(&state(seq)).unwrap();
        }
    });
    drop(core);
    c
}

/// Counts the allocations of the steady-state ticks of one run of `device`.
fn count_steady_state(tag: &str, device: &mut dyn HapticDevice, lockstep: bool) -> Window {
    let session = format!("noalloc-{tag}-{}", std::process::id());
    let core = FakeCore::spawn(&session);
    let mut config = LoopConfig::new(&session);
    config.period = Duration::from_micros(500);
    config.spin = Duration::from_micros(100);
    config.tail = HANG; // devices that finish keep being ticked (holding their last pose)
    config.force_log_capacity = 100_000;
    config.record_capacity = 100_000;
    config.lockstep = lockstep;
    config.lockstep_timeout = HANG;
    let (answered, since) = (core.answered.clone(), Instant::now());
    // (stop calls, answers, time, allocation snapshot) when counting started.
    let opened = std::cell::RefCell::new(None::<(u64, u64, Instant, Counted)>);
    let closed = std::cell::RefCell::new(None::<(u64, u64, Instant, Counted)>);
    let calls = Cell::new(0u64);
    let stop = || {
        calls.set(calls.get() + 1);
        let n = answered.load(Ordering::Relaxed);
        let is_open = opened.borrow().is_some();
        if !is_open && n >= WARMUP {
            // `snapshot` allocates: take it before counting starts, and after it stops.
            *opened.borrow_mut() = Some((calls.get(), n, Instant::now(), snapshot()));
            COUNTING.set(true);
        } else if is_open && n >= WARMUP + COUNTED {
            COUNTING.set(false);
            *closed.borrow_mut() = Some((calls.get(), n, Instant::now(), snapshot()));
            return true;
        }
        since.elapsed() > HANG
    };
    let report = run_loop(&config, device, &stop).unwrap();
    COUNTING.set(false);
    core.finish();
    assert_eq!(
        report.exit_reason,
        ExitReason::Signal,
        "{tag}: {:?}",
        report.error_text()
    );
    let (Some(a), Some(b)) = (opened.take(), closed.take()) else {
        panic!("{tag}: the counted window never opened or closed");
    };
    assert!(
        report.stats.models_accepted >= COUNTED / 2,
        "{tag}: {:?}",
        report.stats
    );
    assert!(
        report.stats.unstable_ticks > 0,
        "{tag}: the UNSTABLE path never ran"
    );
    assert_eq!(report.stats.force_log_dropped + report.stats.record_dropped, 0);
    // Free-running, `stop` opens each tick once; in lockstep it also runs while waiting, but
    // every tick gets exactly one answer.
    let ticks = if lockstep { b.1 - a.1 } else { b.0 - a.0 };
    assert!(ticks >= COUNTED, "{tag}: {ticks} ticks counted");
    Window {
        counted: b.3.minus(&a.3),
        ticks,
        wall: b.2 - a.2,
    }
}

#[test]
fn a_send_allocates_nothing() {
    let c = send_allocations();
    assert_eq!(
        c.total, 0,
        "100 sends allocated (size, count) {:?}: is the iceoryx2 patch of vendor/PATCHES.md applied?",
        c.by_size
    );
}

#[test]
fn the_haptic_loop_allocates_nothing_in_steady_state_with_every_device() {
    let dir =
        std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("no-alloc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A small stroke: four samples over 10 s (still playing when counting ends).
    let stroke_path = dir.join("stroke.csv");
    std::fs::write(
        &stroke_path,
        "t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,1,0\n2,0.02,0.01,0,0,0.2,0,0.98,0.1\n\
         5,0.05,0,-0.01,0.1,0,0,0.995,0.3\n10,0.1,0,0,0,0,0,1,0\n",
    )
    .unwrap();
    let stroke = incise_ipc::stroke::read_stroke(&stroke_path).unwrap();
    // A small recording: 4000 states along x.
    let record_path = dir.join("record.bin");
    let states: Vec<ToolState> = (1..=4000u64)
        .map(|i| ToolState::new(0, i, [i as f32 * 1e-5, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], 0.0))
        .collect();
    write_record(&record_path, &states).unwrap();
    let recording = read_record(&record_path).unwrap();

    let mut windows = Vec::new();
    let mut null = NullDevice::new(LIMITS);
    windows.push(("null", count_steady_state("null", &mut null, false)));
    let mut scripted = ScriptedDevice::new(stroke.clone(), LIMITS);
    windows.push(("scripted", count_steady_state("scripted", &mut scripted, false)));
    let mut replay = ReplayDevice::new(recording, LIMITS);
    windows.push(("replay", count_steady_state("replay", &mut replay, false)));
    let mut lockstep = ScriptedDevice::new(stroke, LIMITS);
    windows.push((
        "scripted, lockstep",
        count_steady_state("lockstep", &mut lockstep, true),
    ));
    std::fs::remove_dir_all(&dir).ok();
    for (case, w) in &windows {
        assert_eq!(
            w.counted.total, 0,
            "{case}: allocations (size, count) in {} steady-state ticks ({:?}): {:?}",
            w.ticks, w.wall, w.counted.by_size
        );
    }
}
