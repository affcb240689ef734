//! Files written after the loop ends: the stats JSON (keys documented in [`crate::stats`]) and the
//! force log CSV (`t,fx,fy,fz,model_age_ms`).

use std::io::Write;
use std::path::Path;

use serde_json::json;

use crate::run::{ForceLogEntry, LoopReport};
use crate::stats::LoopStats;

/// Extra facts for the stats JSON that the loop itself does not know.
#[derive(Debug, Clone, Default)]
pub struct RunContext {
    pub session: String,
    pub tool_id: u32,
    pub rate_hz: f64,
    pub realtime_requested: bool,
    pub realtime_granted: bool,
    pub realtime_message: String,
    pub pinned_core: Option<usize>,
    pub error: Option<String>,
    /// `--lockstep-timeout-ms` (reported in `lockstep.timeout_ms`).
    pub lockstep_timeout_ms: f64,
}

/// The stats JSON value of a run.
pub fn stats_json(report: &LoopReport, ctx: &RunContext) -> serde_json::Value {
    let s = &report.stats;
    json!({
        "protocol_version": incise_ipc::PROTOCOL_VERSION,
        "session": ctx.session,
        "device": report.device_name,
        "tool_id": ctx.tool_id,
        "rate_hz": ctx.rate_hz,
        "ticks": s.ticks,
        "duration_s": report.elapsed.as_secs_f64(),
        "exit_reason": report.exit_reason.as_str(),
        "error": ctx.error.clone().or_else(|| report.error_text()),
        "period_us": s.period.summary(),
        "jitter_us": jitter_json(s),
        "missed_deadlines": s.missed_deadlines,
        "missed_deadline_fraction": missed_deadline_fraction(s),
        "round_trip_us": round_trip_json(s),
        "force": force_json(report),
        "models": models_json(s),
        "watchdog": watchdog_json(report),
        "unstable_ticks": s.unstable_ticks,
        "unstable_episodes": s.unstable_episodes,
        "lockstep": lockstep_json(report, ctx),
        "core": core_json(report),
        "realtime": realtime_json(ctx),
        "pinned_core": ctx.pinned_core,
        "send_errors": s.send_errors,
        "force_log_dropped": s.force_log_dropped,
        "record_dropped": s.record_dropped,
    })
}

/// Missed deadlines per measured period (at least one).
fn missed_deadline_fraction(s: &LoopStats) -> f64 {
    let intervals = s.period.summary().count.max(1) as f64;
    s.missed_deadlines as f64 / intervals
}

/// `lockstep`: whether the run was in lockstep, and its timeout.
fn lockstep_json(report: &LoopReport, ctx: &RunContext) -> serde_json::Value {
    json!({ "enabled": report.lockstep, "timeout_ms": ctx.lockstep_timeout_ms })
}

/// `jitter_us`: p50, p99 and max of the jitter, µs.
fn jitter_json(s: &LoopStats) -> serde_json::Value {
    let jitter = s.jitter.summary();
    json!({ "p50": jitter.p50, "p99": jitter.p99, "max": jitter.max })
}

/// `round_trip_us`: count, p50, p99 and max of the round trips, µs.
fn round_trip_json(s: &LoopStats) -> serde_json::Value {
    let rtt = s.round_trip.summary();
    json!({ "count": rtt.count, "p50": rtt.p50, "p99": rtt.p99, "max": rtt.max })
}

/// `force`: the largest force and force rate rendered, and the limits enforced.
fn force_json(report: &LoopReport) -> serde_json::Value {
    let s = &report.stats;
    json!({
        "max_n": s.max_force,
        "max_rate_n_per_s": s.max_force_rate,
        "limit_n": report.safety.max_force,
        "rate_limit_n_per_s": report.safety.max_force_rate,
        "unstable_fade_ms": report.safety.unstable_fade.as_secs_f64() * 1e3,
    })
}

/// `models`: the force models received, by what became of them.
fn models_json(s: &LoopStats) -> serde_json::Value {
    json!({
        "received": s.models_received,
        "accepted": s.models_accepted,
        "rejected": s.models_rejected,
        "late": s.models_late,
        "other_tool": s.models_other_tool,
        "foreign": s.models_foreign,
    })
}

/// `watchdog`: its length, the ticks it was expired and the fades it started.
fn watchdog_json(report: &LoopReport) -> serde_json::Value {
    json!({
        "ms": report.safety.watchdog.as_secs_f64() * 1e3,
        "expired_ticks": report.stats.watchdog_expired_ticks,
        "fades": report.stats.watchdog_fades,
    })
}

/// `core`: whether a core connected, its restarts, and the handshake's outcome.
fn core_json(report: &LoopReport) -> serde_json::Value {
    let handshake = if report.handshake_error.is_some() {
        "refused"
    } else if report.core_connected {
        "ok"
    } else {
        "none"
    };
    json!({
        "connected": report.core_connected,
        "restarts": report.core_restarts,
        "handshake": handshake,
    })
}

/// `realtime`: whether SCHED_FIFO was asked for and granted, and what the system said.
fn realtime_json(ctx: &RunContext) -> serde_json::Value {
    json!({
        "requested": ctx.realtime_requested,
        "granted": ctx.realtime_granted,
        "message": ctx.realtime_message,
    })
}

/// Writes the force log as CSV `t,fx,fy,fz,model_age_ms`.
pub fn write_force_log(path: &Path, log: &[ForceLogEntry]) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "t,fx,fy,fz,model_age_ms")?;
    for e in log {
        let [x, y, z] = e.force;
        writeln!(w, "{:.6},{x},{y},{z},{:.3}", e.t, e.model_age_ms)?;
    }
    w.flush()
}
