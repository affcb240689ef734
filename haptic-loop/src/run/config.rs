//! [`LoopConfig`]: the parameters of [`run_loop`](super::run_loop).

use std::time::Duration;

use incise_ipc::PROTOCOL_VERSION;

use crate::safety::SafetyParameters;

/// Most ticks a force log or record keeps when the run length is not known (10 min at 1 kHz).
pub const DEFAULT_LOG_CAPACITY: usize = 600_000;
/// Default of [`LoopConfig::lockstep_timeout`]: 10 s.
pub const DEFAULT_LOCKSTEP_TIMEOUT: Duration = Duration::from_secs(10);

/// Parameters of [`run_loop`](super::run_loop).
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// Session name (service prefix). Required.
    pub session: String,
    /// Tool id of this device. Default 0.
    pub tool_id: u32,
    /// Nominal period. Default 1 ms (1 kHz).
    pub period: Duration,
    /// Time before each deadline spent spinning instead of sleeping. Default 200 µs.
    pub spin: Duration,
    /// Force limits and watchdog (the device's own limits are applied on top).
    pub safety: SafetyParameters,
    /// Stop after this long (loop time: virtual in lockstep). Default: until the device
    /// finishes (plus `tail`) or a stop request.
    pub duration: Option<Duration>,
    /// Time the loop keeps running after the device reports `finished` (loop time). Default
    /// 200 ms. The first finished sample is always sent, so the core sees `STROKE_END` even
    /// with a zero tail.
    pub tail: Duration,
    /// Keep a per-tick force log of at most this many ticks (0: none).
    pub force_log_capacity: usize,
    /// Keep the sent tool states, at most this many (0: none).
    pub record_capacity: usize,
    /// Protocol version announced; only tests set anything but [`PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// Lockstep instead of free-running. Default false. Tick `i` (from 0) samples the device
    /// at the virtual time `i * period`, publishes sequence `i + 1` and waits for the core's
    /// force model echoing it before tick `i + 1`; no rate control (`docs/haptics.md`,
    /// "Lockstep").
    pub lockstep: bool,
    /// Lockstep only: the longest wait for the core, for its hello before the first tick and
    /// for its answer on every tick. Default [`DEFAULT_LOCKSTEP_TIMEOUT`] (10 s).
    pub lockstep_timeout: Duration,
}

impl LoopConfig {
    /// Defaults for `session`: 1 kHz free-running, 200 µs spin, 5 N, 500 N/s, 50 ms
    /// watchdog, no logs.
    pub fn new(session: &str) -> Self {
        Self {
            session: session.to_string(),
            tool_id: 0,
            period: Duration::from_millis(1),
            spin: Duration::from_micros(200),
            safety: SafetyParameters::default(),
            duration: None,
            tail: Duration::from_millis(200),
            force_log_capacity: 0,
            record_capacity: 0,
            protocol_version: PROTOCOL_VERSION,
            lockstep: false,
            lockstep_timeout: DEFAULT_LOCKSTEP_TIMEOUT,
        }
    }
}
