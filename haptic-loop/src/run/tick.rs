//! [`run_loop`] and the stages of one tick, in order: clock, stop checks, device read,
//! publish, take the core's answer, poll the handshake, render, log.

use std::time::{Duration, Instant};

use incise_ipc::wire::{Role, now_ns, state};
use incise_ipc::{ForceModel, HandshakeError, HapticEndpoint, Hello, IpcError, PeerState, Status, ToolState};

use super::config::LoopConfig;
use super::end::{ExitReason, LoopEnd};
use super::report::{ForceLogEntry, LoopReport};
use crate::device::{DeviceLimits, DeviceSample, HapticDevice};
use crate::rate::RateControl;
use crate::safety::{ForceFilter, SafetyParameters};
use crate::stats::LoopStats;

/// Entries of the sequence → send-time ring (4 s at 1 kHz).
const SEND_RING: usize = 4096;
/// Ticks between two [`Status`] messages.
const STATUS_EVERY: u64 = 100;

/// When a tool state went out, for matching the force models that echo it.
#[derive(Debug, Clone, Copy)]
struct SentState {
    /// Its sequence (0: slot unused).
    seq: u64,
    /// Loop time of its tick (virtual in lockstep): a model answering it is late when this is
    /// more than the watchdog ago.
    loop_at: Duration,
    /// Wall time since the start, for the round-trip histogram.
    wall_at: Duration,
}

/// Why a received force model does not drive the device; each reason has its counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ModelSkip {
    /// For another tool (`models_other_tool`).
    OtherTool,
    /// Not from the core we are connected to (`models_foreign`).
    Foreign,
    /// Invalid, or answering a sequence never sent (`models_rejected`).
    Rejected,
    /// Older than the current model, or than the watchdog (`models_late`).
    Late,
}

impl ModelSkip {
    /// The counter of `stats` this reason counts in.
    #[inline]
    fn counter(self, stats: &mut LoopStats) -> &mut u64 {
        match self {
            Self::OtherTool => &mut stats.models_other_tool,
            Self::Foreign => &mut stats.models_foreign,
            Self::Rejected => &mut stats.models_rejected,
            Self::Late => &mut stats.models_late,
        }
    }
}

/// What the loop knows of the core it is connected to.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct CoreLink {
    /// The connected core's hello `instance_id` (0: none yet).
    pub(super) instance: u64,
    pub(super) connected: bool,
    pub(super) restarts: u64,
}

/// Where tick times come from: the wall clock at fixed deadlines, or (lockstep) the tick count.
#[derive(Debug)]
enum TickClock {
    Free {
        rate: RateControl,
        start: Instant,
        prev: Instant,
        period_us: f64,
    },
    Lockstep {
        period: Duration,
        tick: u64,
    },
}

impl TickClock {
    fn new(config: &LoopConfig, start: Instant) -> Self {
        if config.lockstep {
            Self::Lockstep {
                period: config.period,
                tick: 0,
            }
        } else {
            Self::Free {
                rate: RateControl::new(config.period, config.spin, start),
                start,
                prev: start,
                period_us: config.period.as_secs_f64() * 1e6,
            }
        }
    }

    /// The next tick's loop time and the time since the previous tick. Free-running: waits
    /// for the deadline and accounts the period; lockstep: `tick * period` and `period`.
    fn next(&mut self, stats: &mut LoopStats) -> (Duration, Duration) {
        match self {
            Self::Free {
                rate,
                start,
                prev,
                period_us,
            } => {
                let woke = rate.wait();
                let dt = woke - *prev;
                *prev = woke;
                if stats.ticks > 0 {
                    stats.add_period(dt, *period_us);
                }
                (woke - *start, dt)
            }
            Self::Lockstep { period, tick } => {
                let now = Duration::from_nanos((period.as_nanos() as u64).saturating_mul(*tick));
                *tick += 1;
                (now, *period)
            }
        }
    }
}

/// Everything a tick reads and writes besides the device, allocated before the first tick.
pub(super) struct LoopState<'c> {
    pub(super) config: &'c LoopConfig,
    pub(super) endpoint: HapticEndpoint,
    pub(super) filter: ForceFilter,
    pub(super) stats: LoopStats,
    pub(super) core: CoreLink,
    /// Sequence of the last tool state published (0: none yet).
    pub(super) seq: u64,
    ring: Vec<SentState>,
    last_rtt_seq: u64,
    had_model: bool,
    was_expired: bool,
    was_unstable: bool,
    prev_force: [f32; 3],
    force_log: Vec<ForceLogEntry>,
    record: Vec<ToolState>,
    status: Status,
    start: Instant,
}

/// Runs the loop until `duration`, the device's end (+ tail), a version mismatch, a failed
/// lockstep wait, or `stop()` returns true. Connects to the session first; free-running, it
/// never waits for the core; in lockstep ([`LoopConfig::lockstep`]) it waits for the core's
/// hello before the first tick and for its answer on every tick.
///
/// `stop` is called once at the start of every tick, after the tick's wait and before
/// anything else (free-running, the n-th call opens tick n, so a caller may count ticks with
/// it); in lockstep it is also called while the loop waits for the core.
///
/// # Examples
///
/// ```no_run
/// use std::time::Duration;
/// use incise_haptic_loop::{DeviceLimits, LoopConfig, NullDevice, run_loop};
/// let mut config = LoopConfig::new("demo");
/// config.duration = Some(Duration::from_secs(2));
/// let mut device = NullDevice::new(DeviceLimits { max_force: 5.0, max_force_rate: 500.0 });
/// let report = run_loop(&config, &mut device, &|| false)?;
/// println!("missed {} of {} deadlines", report.stats.missed_deadlines, report.stats.ticks);
/// # Ok::<(), incise_ipc::IpcError>(())
/// ```
pub fn run_loop(
    config: &LoopConfig,
    device: &mut dyn HapticDevice,
    stop: &dyn Fn() -> bool,
) -> Result<LoopReport, IpcError> {
    let mut lp = LoopState::open(config, enforced(config.safety, device.limits()))?;
    let end = match lp.wait_for_core(stop) {
        Ok(()) => lp.run_ticks(device, stop),
        Err(end) => end,
    };
    device.apply_force([0.0; 3]);
    lp.status.state = state::STOPPING;
    let _ = lp.endpoint.publish_status(&lp.status);
    Ok(lp.into_report(end, device.name()))
}

/// Our hello: the tool, the protocol version, the limits enforced and the period.
fn hello(config: &LoopConfig, safety: &SafetyParameters) -> Hello {
    let mut hello = Hello::new(Role::Haptic, &[config.tool_id]);
    hello.header.protocol_version = config.protocol_version;
    hello.max_force = safety.max_force;
    hello.max_force_rate = safety.max_force_rate;
    hello.period_us = config.period.as_micros() as u32;
    hello
}

/// The smaller of the configured and the device's limits.
fn enforced(safety: SafetyParameters, limits: DeviceLimits) -> SafetyParameters {
    SafetyParameters {
        max_force: safety.max_force.min(limits.max_force),
        max_force_rate: safety.max_force_rate.min(limits.max_force_rate),
        ..safety
    }
}

impl<'c> LoopState<'c> {
    /// Connects the endpoint and allocates every buffer the ticks fill.
    fn open(config: &'c LoopConfig, safety: SafetyParameters) -> Result<Self, IpcError> {
        let endpoint = HapticEndpoint::connect(&config.session, hello(config, &safety))?;
        let status = Status::new(Role::Haptic, endpoint.hello().instance_id);
        let unused = SentState {
            seq: 0,
            loop_at: Duration::ZERO,
            wall_at: Duration::ZERO,
        };
        Ok(Self {
            config,
            endpoint,
            filter: ForceFilter::new(safety),
            stats: LoopStats::default(),
            core: CoreLink::default(),
            seq: 0,
            ring: vec![unused; SEND_RING],
            last_rtt_seq: 0,
            had_model: false,
            was_expired: true,
            was_unstable: false,
            prev_force: [0.0; 3],
            force_log: Vec::with_capacity(config.force_log_capacity),
            record: Vec::with_capacity(config.record_capacity),
            status,
            start: Instant::now(),
        })
    }

    /// The ticks, until one of the ends of [`run_loop`].
    fn run_ticks(&mut self, device: &mut dyn HapticDevice, stop: &dyn Fn() -> bool) -> LoopEnd {
        let mut clock = TickClock::new(self.config, self.start);
        let mut finished_at: Option<Duration> = None;
        loop {
            let (now, dt) = clock.next(&mut self.stats);
            if let Some(reason) = self.stop_reason(now, stop) {
                return LoopEnd::normal(reason);
            }
            let sample = device.read(now);
            if sample.finished && self.tail_elapsed(now, &mut finished_at) {
                return LoopEnd::normal(ExitReason::DeviceFinished);
            }
            self.publish(&sample, now);
            if let Err(end) = self.take_answer(now, stop) {
                return end;
            }
            let f = self.render(sample.position, now, dt);
            device.apply_force(f);
            self.end_tick(f, now);
        }
    }

    /// Why the tick at `now` ends the run before it starts: a stop request or `duration`.
    #[inline]
    fn stop_reason(&self, now: Duration, stop: &dyn Fn() -> bool) -> Option<ExitReason> {
        if stop() {
            return Some(ExitReason::Signal);
        }
        if self.config.duration.is_some_and(|d| now >= d) {
            return Some(ExitReason::Duration);
        }
        None
    }

    /// With a finished sample at `now`: whether the tail after the device's end (first
    /// finished at `finished_at`, set here) has elapsed. Never with a `duration`.
    #[inline]
    fn tail_elapsed(&self, now: Duration, finished_at: &mut Option<Duration>) -> bool {
        // The first finished sample always goes out (it carries STROKE_END).
        let at = *finished_at.get_or_insert(now);
        self.config.duration.is_none() && now > at && now - at >= self.config.tail
    }

    /// Takes the core's answer to the tick's state (lockstep: waits for it) and polls the
    /// handshake.
    #[inline]
    fn take_answer(&mut self, now: Duration, stop: &dyn Fn() -> bool) -> Result<(), LoopEnd> {
        if self.config.lockstep {
            self.wait_for_echo(now, stop)?;
        } else {
            self.take_models(now);
        }
        self.poll_core().map_err(LoopEnd::refused)
    }

    /// Publishes the tick's tool state (next sequence) and remembers when it went out.
    fn publish(&mut self, sample: &DeviceSample, now: Duration) {
        self.seq += 1;
        let msg = self.tool_state(sample, now);
        if self.endpoint.publish_tool_state(&msg).is_err() {
            self.stats.send_errors += 1;
        }
        self.ring[(self.seq as usize) % SEND_RING] = SentState {
            seq: self.seq,
            loop_at: now,
            wall_at: self.start.elapsed(),
        };
        if self.record.len() < self.record.capacity() {
            self.record.push(msg);
        } else if self.config.record_capacity > 0 {
            self.stats.record_dropped += 1;
        }
    }

    /// The tool state of `sample` at loop time `now`, with the current sequence and a
    /// timestamp (lockstep: the loop time; free-running: the wall clock).
    #[inline]
    fn tool_state(&self, sample: &DeviceSample, now: Duration) -> ToolState {
        let config = self.config;
        let mut msg = ToolState::new(
            config.tool_id,
            self.seq,
            sample.position,
            sample.orientation,
            sample.jaw,
        );
        msg.header.protocol_version = config.protocol_version;
        msg.buttons = sample.buttons;
        msg.timestamp_ns = if config.lockstep {
            now.as_nanos() as u64
        } else {
            now_ns()
        };
        msg
    }

    /// Drains the force-model channel, accepting the newest valid, fresh model for our tool.
    pub(super) fn take_models(&mut self, now: Duration) {
        while let Ok(Some(m)) = self.endpoint.receive_force_model() {
            self.stats.models_received += 1;
            match self.screen(&m, now) {
                Ok(sent) => self.accept(m, sent, now),
                Err(skip) => *skip.counter(&mut self.stats) += 1,
            }
        }
    }

    /// Whether the model `m`, received at loop time `now`, may drive the device: the state it
    /// answers, or why it is skipped.
    #[inline]
    fn screen(&self, m: &ForceModel, now: Duration) -> Result<SentState, ModelSkip> {
        if m.tool_id != self.config.tool_id {
            return Err(ModelSkip::OtherTool);
        }
        // Only the core we are connected to (its hello's instance id) may drive the device.
        if self.core.instance == 0 || m.core_tag != self.core.instance as u32 {
            return Err(ModelSkip::Foreign);
        }
        if m.validate().is_err() || m.sequence == 0 || m.sequence > self.seq {
            return Err(ModelSkip::Rejected);
        }
        if self.filter.model().is_some_and(|c| m.sequence < c.sequence) {
            return Err(ModelSkip::Late);
        }
        let sent = self.ring[(m.sequence as usize) % SEND_RING];
        if sent.seq != m.sequence || now.saturating_sub(sent.loop_at) > self.config.safety.watchdog {
            return Err(ModelSkip::Late);
        }
        Ok(sent)
    }

    /// Takes the screened model `m` answering `sent` into the filter, timing the round trip
    /// of the first answer to each state.
    #[inline]
    fn accept(&mut self, m: ForceModel, sent: SentState, now: Duration) {
        if m.sequence > self.last_rtt_seq {
            let rtt = self.start.elapsed().saturating_sub(sent.wall_at);
            self.stats.round_trip.add(rtt.as_secs_f64() * 1e6);
            self.last_rtt_seq = m.sequence;
        }
        self.filter.set_model(m, now);
        self.stats.models_accepted += 1;
        self.had_model = true;
    }

    /// Polls the handshake; a core restart drops the old model. Only a version mismatch is fatal.
    pub(super) fn poll_core(&mut self) -> Result<(), HandshakeError> {
        match self.endpoint.poll_handshake() {
            Err(e @ HandshakeError::VersionMismatch { .. }) => return Err(e),
            Ok(PeerState::Connected(h)) => {
                self.core.connected = true;
                if h.instance_id != self.core.instance {
                    if self.core.instance != 0 {
                        self.core.restarts += 1;
                        self.filter.clear_model();
                    }
                    self.core.instance = h.instance_id;
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// The force for the device at `x`, with its statistics.
    fn render(&mut self, x: [f32; 3], now: Duration, dt: Duration) -> [f32; 3] {
        let f = self.filter.update(x, now, dt.as_secs_f32());
        let stats = &mut self.stats;
        stats.max_force = stats.max_force.max(norm(f));
        let p = self.prev_force;
        let change = norm([f[0] - p[0], f[1] - p[1], f[2] - p[2]]);
        if dt > Duration::ZERO {
            stats.max_force_rate = stats.max_force_rate.max(change / dt.as_secs_f32());
        }
        self.prev_force = f;
        let expired = self.filter.expired(now);
        if self.had_model && expired {
            stats.watchdog_expired_ticks += 1;
            stats.watchdog_fades += u64::from(!self.was_expired);
        }
        self.was_expired = expired;
        let unstable = self.filter.unstable();
        if unstable {
            stats.unstable_ticks += 1;
            stats.unstable_episodes += u64::from(!self.was_unstable);
        }
        self.was_unstable = unstable;
        f
    }

    /// Logs the tick's force, counts the tick and publishes a [`Status`] every
    /// [`STATUS_EVERY`] ticks.
    fn end_tick(&mut self, f: [f32; 3], now: Duration) {
        if self.force_log.len() < self.force_log.capacity() {
            let age = if self.had_model {
                now.saturating_sub(self.filter.model_received_at()).as_secs_f32() * 1e3
            } else {
                -1.0
            };
            self.force_log.push(ForceLogEntry {
                t: now.as_secs_f64(),
                force: f,
                model_age_ms: age,
            });
        } else if self.config.force_log_capacity > 0 {
            self.stats.force_log_dropped += 1;
        }
        self.stats.ticks += 1;
        if self.stats.ticks.is_multiple_of(STATUS_EVERY) {
            let s = &mut self.status;
            s.state = state::RUNNING;
            s.ticks = self.stats.ticks;
            s.messages_sent = self.seq;
            s.messages_received = self.stats.models_received;
            s.messages_rejected = self.stats.models_rejected;
            s.missed_deadlines = self.stats.missed_deadlines;
            let _ = self.endpoint.publish_status(s);
        }
    }

    fn into_report(self, end: LoopEnd, device_name: &str) -> LoopReport {
        LoopReport {
            exit_reason: end.reason,
            handshake_error: end.handshake_error,
            lockstep_error: end.lockstep_error,
            stats: self.stats,
            elapsed: self.start.elapsed(),
            device_name: device_name.to_string(),
            safety: *self.filter.parameters(),
            lockstep: self.config.lockstep,
            core_connected: self.core.connected,
            core_restarts: self.core.restarts,
            force_log: self.force_log,
            record: self.record,
        }
    }
}

fn norm(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}
