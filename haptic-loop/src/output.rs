//! Files written after the loop ends: the stats JSON (keys documented in [`crate::stats`]) and the
//! force log CSV (`t,fx,fy,fz,model_age_ms`).

use std::io::Write;
use std::path::Path;

use serde_json::json;

use crate::run::{ForceLogEntry, LoopReport};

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
    let period = s.period.summary();
    let jitter = s.jitter.summary();
    let rtt = s.round_trip.summary();
    let intervals = s.period.summary().count.max(1) as f64;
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
        "period_us": period,
        "jitter_us": { "p50": jitter.p50, "p99": jitter.p99, "max": jitter.max },
        "missed_deadlines": s.missed_deadlines,
        "missed_deadline_fraction": s.missed_deadlines as f64 / intervals,
        "round_trip_us": { "count": rtt.count, "p50": rtt.p50, "p99": rtt.p99, "max": rtt.max },
        "force": {
            "max_n": s.max_force,
            "max_rate_n_per_s": s.max_force_rate,
            "limit_n": report.safety.max_force,
            "rate_limit_n_per_s": report.safety.max_force_rate,
            "unstable_fade_ms": report.safety.unstable_fade.as_secs_f64() * 1e3,
        },
        "models": {
            "received": s.models_received,
            "accepted": s.models_accepted,
            "rejected": s.models_rejected,
            "late": s.models_late,
            "other_tool": s.models_other_tool,
            "foreign": s.models_foreign,
        },
        "watchdog": {
            "ms": report.safety.watchdog.as_secs_f64() * 1e3,
            "expired_ticks": s.watchdog_expired_ticks,
            "fades": s.watchdog_fades,
        },
        "unstable_ticks": s.unstable_ticks,
        "unstable_episodes": s.unstable_episodes,
        "lockstep": {
            "enabled": report.lockstep,
            "timeout_ms": ctx.lockstep_timeout_ms,
        },
        "core": {
            "connected": report.core_connected,
            "restarts": report.core_restarts,
            "handshake": if report.handshake_error.is_some() { "refused" }
                         else if report.core_connected { "ok" } else { "none" },
        },
        "realtime": {
            "requested": ctx.realtime_requested,
            "granted": ctx.realtime_granted,
            "message": ctx.realtime_message,
        },
        "pinned_core": ctx.pinned_core,
        "send_errors": s.send_errors,
        "force_log_dropped": s.force_log_dropped,
        "record_dropped": s.record_dropped,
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
