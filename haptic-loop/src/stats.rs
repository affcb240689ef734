//! Loop statistics, gathered without allocation (fixed histograms) and written as JSON on exit.
//!
//! JSON keys (all times in microseconds, forces in N):
//! `protocol_version`, `session`, `device`, `tool_id`, `rate_hz`, `ticks`, `duration_s`,
//! `exit_reason` (`duration` | `device_finished` | `signal` | `version_mismatch` |
//! `lockstep_timeout` | `core_lost`),
//! `error` (text or null), `period_us {count, mean, p50, p99, max}`,
//! `jitter_us {p50, p99, max}` (|period − nominal|), `missed_deadlines` (periods > 1.5× nominal),
//! `missed_deadline_fraction`, `round_trip_us {count, p50, p99, max}` (ToolState published →
//! ForceModel echoing its sequence received), `force {max_n, max_rate_n_per_s, limit_n,
//! rate_limit_n_per_s, unstable_fade_ms}`, `models {received, accepted, rejected, late,
//! other_tool, foreign}`,
//! `watchdog {expired_ticks, fades}`, `unstable_ticks`, `unstable_episodes` (ticks whose
//! newest model carried `contact::UNSTABLE`, and runs of such ticks), `lockstep {enabled,
//! timeout_ms}`, `core {connected, restarts, handshake}`, `realtime {requested, granted,
//! message}`, `pinned_core`, `force_log_dropped`, `record_dropped`. In lockstep the period,
//! jitter and missed-deadline entries stay empty (no deadlines); `round_trip_us` is then the
//! time each tick waited for the core.
//!
//! The full table is in `docs/haptics.md`, "Outputs".

use serde::Serialize;

/// A histogram with 1 µs bins from 0 to `bins` µs, an overflow count and the exact max.
#[derive(Debug, Clone)]
pub struct Histogram {
    counts: Vec<u64>,
    overflow: u64,
    count: u64,
    sum_us: f64,
    max_us: f64,
}

/// Summary of a [`Histogram`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Summary {
    pub count: u64,
    pub mean: f64,
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Histogram {
    /// A histogram of `bins` 1-µs bins (allocated here, never again).
    pub fn new(bins: usize) -> Self {
        Self {
            counts: vec![0; bins.max(1)],
            overflow: 0,
            count: 0,
            sum_us: 0.0,
            max_us: 0.0,
        }
    }

    /// Adds one value in microseconds.
    #[inline]
    pub fn add(&mut self, us: f64) {
        let us = us.max(0.0);
        let bin = us as usize;
        match self.counts.get_mut(bin) {
            Some(c) => *c += 1,
            None => self.overflow += 1,
        }
        self.count += 1;
        self.sum_us += us;
        self.max_us = self.max_us.max(us);
    }

    /// The value below which a fraction `q` of the samples lie (upper edge of its bin; the max
    /// when it falls in the overflow).
    pub fn quantile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return ((i + 1) as f64).min(self.max_us);
            }
        }
        self.max_us
    }

    /// Count, mean, p50, p99, max.
    pub fn summary(&self) -> Summary {
        Summary {
            count: self.count,
            mean: if self.count > 0 {
                self.sum_us / self.count as f64
            } else {
                0.0
            },
            p50: self.quantile(0.5),
            p99: self.quantile(0.99),
            max: self.max_us,
        }
    }

    /// Number of samples above `us`, to bin resolution.
    pub fn count_above(&self, us: f64) -> u64 {
        let from = (us.max(0.0) as usize + 1).min(self.counts.len());
        self.counts[from..].iter().sum::<u64>() + self.overflow
    }
}

/// Everything the loop measures.
#[derive(Debug, Clone)]
pub struct LoopStats {
    pub period: Histogram,
    pub jitter: Histogram,
    pub round_trip: Histogram,
    pub ticks: u64,
    pub missed_deadlines: u64,
    pub max_force: f32,
    pub max_force_rate: f32,
    pub models_received: u64,
    pub models_accepted: u64,
    pub models_rejected: u64,
    pub models_late: u64,
    pub models_other_tool: u64,
    /// Models not stamped by the core we are connected to (another or a previous core).
    pub models_foreign: u64,
    pub watchdog_expired_ticks: u64,
    pub watchdog_fades: u64,
    /// Ticks whose newest model carried `contact::UNSTABLE` (force faded for instability).
    pub unstable_ticks: u64,
    /// Runs of consecutive such ticks.
    pub unstable_episodes: u64,
    pub force_log_dropped: u64,
    pub record_dropped: u64,
    pub send_errors: u64,
}

impl Default for LoopStats {
    fn default() -> Self {
        Self {
            period: Histogram::new(20_000),
            jitter: Histogram::new(20_000),
            round_trip: Histogram::new(200_000),
            ticks: 0,
            missed_deadlines: 0,
            max_force: 0.0,
            max_force_rate: 0.0,
            models_received: 0,
            models_accepted: 0,
            models_rejected: 0,
            models_late: 0,
            models_other_tool: 0,
            models_foreign: 0,
            watchdog_expired_ticks: 0,
            watchdog_fades: 0,
            unstable_ticks: 0,
            unstable_episodes: 0,
            force_log_dropped: 0,
            record_dropped: 0,
            send_errors: 0,
        }
    }
}

impl LoopStats {
    /// Accounts one tick-to-tick period `dt` of a loop of nominal period `period_us`
    /// (histograms, jitter, a missed deadline when over 1.5 × nominal).
    #[inline]
    pub fn add_period(&mut self, dt: std::time::Duration, period_us: f64) {
        let us = dt.as_secs_f64() * 1e6;
        self.period.add(us);
        self.jitter.add((us - period_us).abs());
        if us > 1.5 * period_us {
            self.missed_deadlines += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_agree_with_sorting() {
        let mut h = Histogram::new(100);
        let values: Vec<f64> = (0..1000).map(|i| ((i * 37) % 1000) as f64 * 0.05 + 0.5).collect();
        for &v in &values {
            h.add(v);
        }
        h.add(500.0);
        let mut sorted = values.clone();
        sorted.push(500.0);
        sorted.sort_by(f64::total_cmp);
        let exact = sorted[(0.99 * sorted.len() as f64).ceil() as usize - 1];
        let q = h.quantile(0.99);
        assert!(q >= exact && q <= exact + 1.0, "{q} vs {exact}");
        assert_eq!(h.summary().max, 500.0);
        assert_eq!(h.count_above(60.0), 1);
        assert_eq!(Histogram::new(10).summary(), Summary::default());
    }
}
