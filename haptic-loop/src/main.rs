//! `incise-haptic-loop`: the 1 kHz haptic process. See `docs/haptics.md` for flags and outputs.
//!
//! Exit status: 0 normal end (duration, stroke end, SIGINT/SIGTERM); 2 bad input (device file,
//! flags); 3 refused by the core (protocol version mismatch); 4 a lockstep wait failed (no core,
//! no answer within `--lockstep-timeout-ms`, core gone or restarted); 1 any other failure. The
//! stats JSON, force log and record are written in every case where the loop ran.

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use iceoryx2_bb_posix::scheduler::Scheduler;
use iceoryx2_bb_posix::signal::SignalHandler;
use iceoryx2_bb_posix::thread::ThreadBuilder;
use incise_haptic_loop::output::{RunContext, stats_json, write_force_log};
use incise_haptic_loop::run::DEFAULT_LOG_CAPACITY;
use incise_haptic_loop::{
    DeviceLimits, DeviceSpec, ExitReason, HapticDevice, LoopConfig, LoopReport, NullDevice, ReplayDevice,
    SafetyParameters, ScriptedDevice, run_loop,
};
use incise_ipc::stroke::StrokeSample;
use incise_ipc::{IpcError, ToolState};

/// The Incise haptic-rate process: reads a device, streams tool states to the core over iceoryx2
/// and renders the core's force models at 1 kHz with force, rate and watchdog limits.
#[derive(Debug, Parser)]
#[command(name = "incise-haptic-loop", version)]
struct Args {
    /// Session name shared with `incise serve` (service prefix `incise/<session>/`).
    #[arg(long)]
    session: String,
    /// Device: `null`, `scripted:PATH` (stroke CSV) or `replay:PATH` (a `--record` file).
    #[arg(long, default_value = "null")]
    device: DeviceSpec,
    /// Tool id announced and stamped on every tool state.
    #[arg(long, default_value_t = 0)]
    tool_id: u32,
    /// Loop rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    rate_hz: f64,
    /// Microseconds before each deadline spent spinning instead of sleeping.
    #[arg(long, default_value_t = 200)]
    spin_us: u64,
    /// Force limit, N.
    #[arg(long, default_value_t = 5.0)]
    max_force: f32,
    /// Force-rate limit, N/s.
    #[arg(long, default_value_t = 500.0)]
    max_force_rate: f32,
    /// Force reaches zero this long after the last force model (full strength for the first half).
    #[arg(long, default_value_t = 50.0)]
    watchdog_ms: f64,
    /// Full-strength part of the watchdog, ms (default: half of --watchdog-ms).
    #[arg(long)]
    watchdog_hold_ms: Option<f64>,
    /// Run this many seconds (default: until the device finishes, plus --tail-ms, or a signal).
    #[arg(long)]
    duration: Option<f64>,
    /// Time to keep running after a scripted/replayed device finished, ms.
    #[arg(long, default_value_t = 200.0)]
    tail_ms: f64,
    /// Write statistics JSON here on exit.
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Write a per-tick force log CSV (t,fx,fy,fz,model_age_ms) here on exit.
    #[arg(long)]
    force_log: Option<PathBuf>,
    /// Record the tool states sent (raw 72-byte records) here on exit, for `--device replay:`.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Pin the loop thread to this CPU core.
    #[arg(long)]
    pin_core: Option<usize>,
    /// Ask for SCHED_FIFO real-time priority (reported when not permitted).
    #[arg(long)]
    realtime: bool,
    /// Lockstep: sample the device at tick x period (virtual time) and wait for the core's answer
    /// to every tool state before the next tick (for `incise serve --lockstep`).
    #[arg(long)]
    lockstep: bool,
    /// Lockstep: end with exit status 4 when the core does not connect, or answer a tool
    /// state, within this many ms.
    #[arg(long, default_value_t = 10_000.0)]
    lockstep_timeout_ms: f64,
    /// Announce this protocol version instead of ours (testing the mismatch path only).
    #[arg(long, hide = true)]
    protocol_version: Option<u32>,
}

/// A device's data, loaded and checked before the loop thread starts.
#[derive(Debug, Clone)]
enum LoadedDevice {
    Null,
    Scripted(Vec<StrokeSample>),
    Replay(Vec<ToolState>),
}

impl LoadedDevice {
    fn load(spec: &DeviceSpec) -> anyhow::Result<Self> {
        Ok(match spec {
            DeviceSpec::Null => Self::Null,
            DeviceSpec::Scripted(p) => Self::Scripted(incise_ipc::stroke::read_stroke(p)?),
            DeviceSpec::Replay(p) => Self::Replay(incise_haptic_loop::device::read_record(p)?),
        })
    }

    fn build(self, limits: DeviceLimits) -> Box<dyn HapticDevice> {
        match self {
            Self::Null => Box::new(NullDevice::new(limits)),
            Self::Scripted(s) => Box::new(ScriptedDevice::new(s, limits)),
            Self::Replay(r) => Box::new(ReplayDevice::new(r, limits)),
        }
    }

    /// Expected run length in ticks, if known.
    fn ticks(&self, period: Duration, tail: Duration) -> Option<usize> {
        let p = period.as_secs_f64();
        match self {
            Self::Null => None,
            Self::Scripted(s) => Some(((s.last()?.t + tail.as_secs_f64()) / p) as usize + 16),
            Self::Replay(r) => Some(r.len() + (tail.as_secs_f64() / p) as usize + 16),
        }
    }
}

fn main() {
    match real_main() {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("incise-haptic-loop: error: {e:#}");
            std::process::exit(2);
        }
    }
}

fn real_main() -> anyhow::Result<i32> {
    let args = Args::parse();
    incise_ipc::quiet_iceoryx2_logging();
    check_args(&args)?;
    // Install the SIGINT/SIGTERM capture before anything else (termination_requested() reads it).
    let _ = SignalHandler::termination_requested();
    let loaded = LoadedDevice::load(&args.device).context("loading the device")?;
    let job = LoopJob {
        config: make_config(&args, &loaded),
        device: loaded,
        limits: DeviceLimits {
            max_force: args.max_force,
            max_force_rate: args.max_force_rate,
        },
    };
    let mut ctx = run_context(&args);
    let result = run_on_thread(job, &args, &mut ctx)?;
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            eprintln!("incise-haptic-loop: error: {e}");
            return Ok(1);
        }
    };
    write_outputs(&args, &report, &ctx)?;
    print_summary(&report);
    Ok(exit_code(&report))
}

/// Refuses flags out of their ranges, naming the flag.
fn check_args(args: &Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.rate_hz > 0.0 && args.rate_hz <= 100_000.0,
        "--rate-hz must be in (0, 100000]"
    );
    anyhow::ensure!(
        args.max_force >= 0.0 && args.max_force.is_finite(),
        "--max-force must be >= 0"
    );
    anyhow::ensure!(
        args.max_force_rate >= 0.0 && args.max_force_rate.is_finite(),
        "--max-force-rate must be >= 0"
    );
    anyhow::ensure!(
        args.watchdog_ms > 0.0 && args.watchdog_ms.is_finite(),
        "--watchdog-ms must be > 0"
    );
    anyhow::ensure!(
        args.lockstep_timeout_ms > 0.0 && args.lockstep_timeout_ms.is_finite(),
        "--lockstep-timeout-ms must be > 0"
    );
    Ok(())
}

/// The facts of the stats JSON known from the flags (the thread set-up adds the rest).
fn run_context(args: &Args) -> RunContext {
    RunContext {
        session: args.session.clone(),
        tool_id: args.tool_id,
        rate_hz: args.rate_hz,
        realtime_requested: args.realtime,
        pinned_core: args.pin_core,
        lockstep_timeout_ms: args.lockstep_timeout_ms,
        ..RunContext::default()
    }
}

/// The one-line summary of a run on stderr.
fn print_summary(report: &LoopReport) {
    eprintln!(
        "incise-haptic-loop: {} ticks in {:.2} s ({}), missed deadlines {}, period p99 {:.0} us, max |F| {:.3} N",
        report.stats.ticks,
        report.elapsed.as_secs_f64(),
        report.exit_reason.as_str(),
        report.stats.missed_deadlines,
        report.stats.period.quantile(0.99),
        report.stats.max_force
    );
}

/// The exit status of a run that ended with `report` (see the crate doc), after saying why
/// on stderr when it is not 0.
fn exit_code(report: &LoopReport) -> i32 {
    match report.exit_reason {
        ExitReason::VersionMismatch => {
            let e = report.error_text().unwrap_or_default();
            eprintln!("incise-haptic-loop: refused by the core: {e}");
            3
        }
        ExitReason::LockstepTimeout | ExitReason::CoreLost => {
            let e = report.error_text().unwrap_or_default();
            eprintln!("incise-haptic-loop: {e}");
            4
        }
        _ => 0,
    }
}

fn make_config(args: &Args, loaded: &LoadedDevice) -> LoopConfig {
    let mut c = LoopConfig::new(&args.session);
    c.tool_id = args.tool_id;
    c.period = Duration::from_secs_f64(1.0 / args.rate_hz);
    c.spin = Duration::from_micros(args.spin_us);
    set_safety(&mut c.safety, args);
    c.lockstep = args.lockstep;
    c.lockstep_timeout = Duration::from_secs_f64(args.lockstep_timeout_ms * 1e-3);
    c.duration = args.duration.map(|d| Duration::from_secs_f64(d.max(0.0)));
    c.tail = Duration::from_secs_f64(args.tail_ms.max(0.0) * 1e-3);
    let cap = log_capacity(args, loaded, &c);
    c.force_log_capacity = if args.force_log.is_some() { cap } else { 0 };
    c.record_capacity = if args.record.is_some() { cap } else { 0 };
    if let Some(v) = args.protocol_version {
        c.protocol_version = v;
    }
    c
}

/// Sets the force limits and the watchdog of `safety` from the flags.
fn set_safety(safety: &mut SafetyParameters, args: &Args) {
    safety.max_force = args.max_force;
    safety.max_force_rate = args.max_force_rate;
    safety.watchdog = Duration::from_secs_f64(args.watchdog_ms * 1e-3);
    let hold = args
        .watchdog_hold_ms
        .unwrap_or(args.watchdog_ms * 0.5)
        .clamp(0.0, args.watchdog_ms);
    safety.hold = Duration::from_secs_f64(hold * 1e-3);
    // The instability fade takes the watchdog's own ramp.
    safety.unstable_fade = safety.watchdog.saturating_sub(safety.hold);
}

/// Ticks the force log and the record keep: the expected run length (from `--duration` or
/// the device), at most six times [`DEFAULT_LOG_CAPACITY`].
fn log_capacity(args: &Args, loaded: &LoadedDevice, c: &LoopConfig) -> usize {
    let expected = match c.duration {
        Some(d) => Some((d.as_secs_f64() * args.rate_hz) as usize + 16),
        None => loaded.ticks(c.period, c.tail),
    };
    expected
        .unwrap_or(DEFAULT_LOG_CAPACITY)
        .min(DEFAULT_LOG_CAPACITY * 6)
}

type Outcome = Result<LoopReport, IpcError>;

/// What the loop thread runs: the configuration, the loaded device and its limits.
#[derive(Debug, Clone)]
struct LoopJob {
    config: LoopConfig,
    device: LoadedDevice,
    limits: DeviceLimits,
}

impl LoopJob {
    /// Builds the device and runs the loop until it ends or a signal asks it to stop.
    fn run(self) -> Outcome {
        let mut device = self.device.build(self.limits);
        run_loop(
            &self.config,
            device.as_mut(),
            &SignalHandler::termination_requested,
        )
    }
}

/// Runs the loop on its own thread: SCHED_FIFO (and pinned) when asked and permitted, else a
/// normal thread (pinned when asked).
fn run_on_thread(job: LoopJob, args: &Args, ctx: &mut RunContext) -> anyhow::Result<Outcome> {
    let (tx, rx) = mpsc::channel::<Outcome>();
    if args.realtime && run_realtime(job.clone(), args.pin_core, ctx, tx.clone()) {
        return rx.recv().context("loop thread ended without a result");
    }
    run_normal(job, args.pin_core, ctx, tx)?;
    rx.recv().context("loop thread ended without a result")
}

/// Runs `job` on a SCHED_FIFO thread (pinned to `pin` when given) and sends its outcome on
/// `tx`; returns whether such a thread was permitted (else says so and returns `false`).
fn run_realtime(job: LoopJob, pin: Option<usize>, ctx: &mut RunContext, tx: mpsc::Sender<Outcome>) -> bool {
    let mut builder = ThreadBuilder::new()
        .inherit_scheduling_attributes(false)
        .scheduler(Scheduler::Fifo)
        .priority(128);
    if let Some(core) = pin {
        builder = builder.affinity(&[core]);
    }
    match builder.spawn(move || {
        let _ = tx.send(job.run());
    }) {
        Ok(thread) => {
            drop(thread); // joins
            ctx.realtime_granted = true;
            ctx.realtime_message = "SCHED_FIFO granted".into();
            true
        }
        Err(e) => {
            ctx.realtime_message = format!("SCHED_FIFO not permitted ({e:?}); running at normal priority");
            eprintln!("incise-haptic-loop: {}", ctx.realtime_message);
            false
        }
    }
}

/// Runs `job` on a normal thread, pinned to `pin` when given and possible, and sends its
/// outcome on `tx`.
fn run_normal(
    job: LoopJob,
    pin: Option<usize>,
    ctx: &mut RunContext,
    tx: mpsc::Sender<Outcome>,
) -> anyhow::Result<()> {
    let pin_result = std::thread::scope(|s| {
        s.spawn(move || {
            let pinned = pin.map(incise_haptic_loop::rate::pin_current_thread);
            let _ = tx.send(job.run());
            pinned
        })
        .join()
    });
    match pin_result {
        Ok(Some(Err(msg))) => {
            eprintln!("incise-haptic-loop: {msg}; running unpinned");
            ctx.pinned_core = None;
        }
        Ok(_) => {}
        Err(_) => anyhow::bail!("loop thread panicked"),
    }
    Ok(())
}

fn write_outputs(args: &Args, report: &LoopReport, ctx: &RunContext) -> anyhow::Result<()> {
    if let Some(p) = &args.stats {
        let text = serde_json::to_string_pretty(&stats_json(report, ctx))?;
        std::fs::write(p, text).with_context(|| format!("writing stats {}", p.display()))?;
    }
    if let Some(p) = &args.force_log {
        write_force_log(p, &report.force_log)
            .with_context(|| format!("writing force log {}", p.display()))?;
    }
    if let Some(p) = &args.record {
        incise_haptic_loop::device::write_record(p, &report.record)?;
    }
    Ok(())
}
