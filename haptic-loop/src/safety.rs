//! Force rendering with the safety rules that live in the haptic process: evaluate the latest
//! force model `F0 + K (x - x0)`, clamp |F| to the device limit, limit |dF/dt|, and fade to zero
//! when the core goes silent (watchdog).
//!
//! Watchdog: with `age` the time since the last accepted model, the target force is scaled by 1
//! while `age <= hold`, then linearly down to 0 at `age = watchdog`; from `age >= watchdog` on
//! the output is exactly zero (even if the rate limit would ask for a slower ramp: safety first).
//! `hold` defaults to half the watchdog, so pick `--watchdog-ms` above twice the core's step time.
//!
//! Instability: while the newest accepted model carries [`contact::UNSTABLE`] (the core rolled
//! a step back and runs that object on its fallback integrator), the target force is scaled
//! linearly from 1 down to 0 over `unstable_fade`, counted from the first flagged model, and
//! the output is exactly zero from then on (like the watchdog's expiry). A model without the
//! flag ends the fade at once: the target is the full model again and the output climbs back
//! through the rate limit, never in a jump. The two fades combine as the smaller scale.

use std::time::Duration;

use incise_ipc::ForceModel;
use incise_ipc::wire::contact;

/// Limits and watchdog times of the [`ForceFilter`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyParameters {
    /// Largest |F|, N. Default 5.
    pub max_force: f32,
    /// Largest |dF/dt| (of the force vector), N/s. Default 500.
    pub max_force_rate: f32,
    /// Time after the last model at which the force reaches zero. Default 50 ms.
    pub watchdog: Duration,
    /// Time after the last model during which it is rendered at full strength. Default 25 ms.
    pub hold: Duration,
    /// Time over which the force of a model flagged [`contact::UNSTABLE`] fades to zero.
    /// Default 25 ms (the binary sets `watchdog - hold`: the watchdog's own ramp).
    pub unstable_fade: Duration,
}

impl Default for SafetyParameters {
    fn default() -> Self {
        Self {
            max_force: 5.0,
            max_force_rate: 500.0,
            watchdog: Duration::from_millis(50),
            hold: Duration::from_millis(25),
            unstable_fade: Duration::from_millis(25),
        }
    }
}

/// State of force rendering between ticks (no allocation).
#[derive(Debug, Clone)]
pub struct ForceFilter {
    params: SafetyParameters,
    model: Option<ForceModel>,
    model_at: Duration,
    /// Loop time of the first model of the current [`contact::UNSTABLE`] run; `None` while the
    /// newest model is not flagged.
    unstable_since: Option<Duration>,
    output: [f32; 3],
}

fn norm(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// `v` scaled down to magnitude `limit` if longer.
pub fn clamp_magnitude(v: [f32; 3], limit: f32) -> [f32; 3] {
    let n = norm(v);
    if n > limit && n > 0.0 {
        let s = limit / n;
        [v[0] * s, v[1] * s, v[2] * s]
    } else {
        v
    }
}

impl ForceFilter {
    /// A filter with no model (renders zero).
    pub fn new(params: SafetyParameters) -> Self {
        let hold = params.hold.min(params.watchdog);
        Self {
            params: SafetyParameters { hold, ..params },
            model: None,
            model_at: Duration::ZERO,
            unstable_since: None,
            output: [0.0; 3],
        }
    }

    /// The parameters in use.
    pub fn parameters(&self) -> &SafetyParameters {
        &self.params
    }

    /// Accepts a (validated) model received at loop time `now`.
    pub fn set_model(&mut self, model: ForceModel, now: Duration) {
        self.unstable_since = if model.contact_flags & contact::UNSTABLE != 0 {
            Some(self.unstable_since.unwrap_or(now))
        } else {
            None
        };
        self.model = Some(model);
        self.model_at = now;
    }

    /// The model being rendered.
    pub fn model(&self) -> Option<&ForceModel> {
        self.model.as_ref()
    }

    /// Loop time at which the current model was accepted.
    pub fn model_received_at(&self) -> Duration {
        self.model_at
    }

    /// Forgets the model (e.g. the core restarted); the force then ramps to zero at the rate limit.
    pub fn clear_model(&mut self) {
        self.model = None;
        self.unstable_since = None;
    }

    /// Whether the newest model carries [`contact::UNSTABLE`] (its force is being faded).
    pub fn unstable(&self) -> bool {
        self.unstable_since.is_some()
    }

    /// Instability scale in [0, 1] at `now`: 1 unless the newest model is flagged, then linear
    /// down to 0 at `unstable_fade` after the first flagged model.
    pub fn unstable_fade(&self, now: Duration) -> f32 {
        let Some(since) = self.unstable_since else {
            return 1.0;
        };
        let (age, fade) = (now.saturating_sub(since), self.params.unstable_fade);
        if age >= fade {
            0.0
        } else {
            (fade - age).as_secs_f32() / fade.as_secs_f32()
        }
    }

    /// The last output force.
    pub fn output(&self) -> [f32; 3] {
        self.output
    }

    /// Watchdog scale in [0, 1] for a model of age `age`.
    pub fn fade(&self, age: Duration) -> f32 {
        let SafetyParameters { watchdog, hold, .. } = self.params;
        if age <= hold {
            1.0
        } else if age >= watchdog {
            0.0
        } else {
            (watchdog - age).as_secs_f32() / (watchdog - hold).as_secs_f32()
        }
    }

    /// Whether the watchdog has expired at `now` (no model, or the last one is too old).
    pub fn expired(&self, now: Duration) -> bool {
        self.model.is_none() || now.saturating_sub(self.model_at) >= self.params.watchdog
    }

    /// The force for tool position `x` at loop time `now`, `dt` seconds after the previous tick.
    pub fn update(&mut self, x: [f32; 3], now: Duration, dt: f32) -> [f32; 3] {
        let target = self.target(x, now);
        let mut out = self.rate_limited(target, dt);
        if self.model.is_some() && (self.expired(now) || self.unstable_fade(now) == 0.0) {
            out = [0.0; 3];
        }
        self.output = clamp_magnitude(out, self.params.max_force);
        self.output
    }

    /// The force the model asks for at `x` and `now`, faded and clamped (zero without a
    /// model, or when it is not finite).
    #[inline]
    fn target(&self, x: [f32; 3], now: Duration) -> [f32; 3] {
        let target = match &self.model {
            Some(m) => {
                let f = m.evaluate(x);
                let watchdog = self.fade(now.saturating_sub(self.model_at));
                let s = watchdog.min(self.unstable_fade(now));
                clamp_magnitude([f[0] * s, f[1] * s, f[2] * s], self.params.max_force)
            }
            None => [0.0; 3],
        };
        if target.iter().all(|c| c.is_finite()) {
            target
        } else {
            [0.0; 3]
        }
    }

    /// The last output moved towards `target` by at most the rate limit over `dt` seconds.
    #[inline]
    fn rate_limited(&self, target: [f32; 3], dt: f32) -> [f32; 3] {
        let step = self.params.max_force_rate * dt.max(0.0);
        let d = [
            target[0] - self.output[0],
            target[1] - self.output[1],
            target[2] - self.output[2],
        ];
        let d = clamp_magnitude(d, step);
        [
            self.output[0] + d[0],
            self.output[1] + d[1],
            self.output[2] + d[2],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    fn model(f0: [f32; 3], k_diag: f32, x0: [f32; 3]) -> ForceModel {
        let mut m = ForceModel::zero(0, 1);
        m.f0 = f0;
        m.k = [k_diag, 0.0, 0.0, 0.0, k_diag, 0.0, 0.0, 0.0, k_diag];
        m.x0 = x0;
        m
    }

    fn fast() -> SafetyParameters {
        SafetyParameters {
            max_force_rate: 1e9,
            ..SafetyParameters::default()
        }
    }

    #[test]
    fn renders_the_linear_model_below_the_limits() {
        let mut f = ForceFilter::new(fast());
        f.set_model(model([0.5, 0.0, 0.0], -100.0, [0.0, 0.01, 0.0]), Duration::ZERO);
        let out = f.update([0.0, 0.0, 0.0], MS, 0.001);
        assert!(
            (out[0] - 0.5).abs() < 1e-6 && (out[1] - 1.0).abs() < 1e-6 && out[2] == 0.0,
            "{out:?}"
        );
    }

    #[test]
    fn clamps_force_magnitude_keeping_direction() {
        let mut f = ForceFilter::new(fast());
        f.set_model(model([30.0, 40.0, 0.0], 0.0, [0.0; 3]), Duration::ZERO);
        let out = f.update([0.0; 3], MS, 0.001);
        assert!((norm(out) - 5.0).abs() < 1e-5);
        assert!((out[0] / out[1] - 0.75).abs() < 1e-5);
    }

    #[test]
    fn a_stale_model_extrapolated_along_the_tool_stays_within_its_bound() {
        // 2 N/mm pushing back, the tool moving 0.1 mm per tick past x0 with no new model:
        // the linear model alone would give 0.5 + 2 * 2.4 = 5.3 N after 24 ticks.
        let mut f = ForceFilter::new(fast());
        let mut m = model([-0.5, 0.0, 0.0], -2.0, [0.0; 3]);
        m.max_force = 0.8;
        f.set_model(m, Duration::ZERO);
        let mut worst = 0.0f32;
        for i in 1..=24 {
            let out = f.update([0.1 * i as f32, 0.0, 0.0], MS * i, 0.001);
            worst = worst.max(norm(out));
        }
        assert!((worst - 0.8).abs() < 1e-5, "{worst}");
        // Without a bound of its own the device limit is what holds it.
        let mut f = ForceFilter::new(fast());
        f.set_model(model([-0.5, 0.0, 0.0], -2.0, [0.0; 3]), Duration::ZERO);
        let out = f.update([2.4, 0.0, 0.0], MS, 0.001);
        assert!((norm(out) - 5.0).abs() < 1e-5, "{out:?}");
    }

    #[test]
    fn limits_the_rate_of_change() {
        let p = SafetyParameters {
            max_force_rate: 500.0,
            ..SafetyParameters::default()
        };
        let mut f = ForceFilter::new(p);
        f.set_model(model([0.0, 0.0, 4.0], 0.0, [0.0; 3]), Duration::ZERO);
        let mut prev = [0.0f32; 3];
        for i in 1..=20 {
            let out = f.update([0.0; 3], MS * i, 0.001);
            let d = norm([out[0] - prev[0], out[1] - prev[1], out[2] - prev[2]]);
            assert!(d <= 0.5 + 1e-5, "tick {i}: |dF| = {d}");
            prev = out;
        }
        assert!(
            (prev[2] - 4.0).abs() < 1e-5,
            "reaches the target after 8 ticks: {prev:?}"
        );
    }

    #[test]
    fn fades_linearly_to_zero_within_the_watchdog() {
        let mut f = ForceFilter::new(SafetyParameters::default());
        f.set_model(model([2.0, 0.0, 0.0], 0.0, [0.0; 3]), Duration::ZERO);
        let mut last = [0.0f32; 3];
        for i in 1..=60u32 {
            last = f.update([0.0; 3], MS * i, 0.001);
            let age = i as f32;
            let expect = if age <= 25.0 {
                2.0
            } else {
                (2.0 * (50.0 - age) / 25.0).max(0.0)
            };
            if i >= 5 {
                assert!(
                    (last[0] - expect).abs() < 1e-4,
                    "t={i} ms: {} vs {expect}",
                    last[0]
                );
            }
            assert!(norm(last) <= 5.0);
            if i >= 50 {
                assert_eq!(last, [0.0; 3]);
            }
        }
        assert!(f.expired(MS * 60));
        assert_eq!(last, [0.0; 3]);
    }

    #[test]
    fn expiry_forces_zero_even_with_a_slow_rate_limit() {
        let p = SafetyParameters {
            max_force_rate: 10.0,
            ..SafetyParameters::default()
        };
        let mut f = ForceFilter::new(SafetyParameters {
            max_force_rate: 1e9,
            ..p
        });
        f.set_model(model([5.0, 0.0, 0.0], 0.0, [0.0; 3]), Duration::ZERO);
        f.update([0.0; 3], MS, 0.001);
        let mut slow = ForceFilter {
            params: ForceFilter::new(p).params,
            ..f.clone()
        };
        for i in 2..=50u32 {
            slow.update([0.0; 3], MS * i, 0.001);
        }
        assert_eq!(slow.output(), [0.0; 3]);
    }

    /// `model([2, 0, 0])`, flagged [`contact::UNSTABLE`] when `unstable`.
    fn flagged(unstable: bool) -> ForceModel {
        let mut m = model([2.0, 0.0, 0.0], 0.0, [0.0; 3]);
        if unstable {
            m.contact_flags = contact::TOUCHING | contact::UNSTABLE;
        }
        m
    }

    #[test]
    fn an_unstable_model_fades_to_zero_within_the_fade_and_returns_through_the_rate_limit() {
        // Defaults: 500 N/s (0.5 N per 1 ms tick), unstable fade 25 ms; a fresh model every
        // tick, so the watchdog never fades anything here.
        let mut f = ForceFilter::new(SafetyParameters::default());
        for i in 1..=10u32 {
            f.set_model(flagged(false), MS * i);
            f.update([0.0; 3], MS * i, 0.001);
        }
        assert_eq!(f.output(), [2.0, 0.0, 0.0]);
        // First flagged model at 11 ms: the force is 2 N * (1 - (t - 11 ms) / 25 ms), and
        // exactly 0 from 36 ms (25 ticks later) while the flag stays.
        for i in 11..=50u32 {
            f.set_model(flagged(true), MS * i);
            let out = f.update([0.0; 3], MS * i, 0.001);
            assert!(f.unstable());
            let expect = (2.0 * (25.0 - (i - 11) as f32) / 25.0).max(0.0);
            assert!((out[0] - expect).abs() < 1e-4, "t={i} ms: {out:?} vs {expect}");
            if i >= 36 {
                assert_eq!(out, [0.0; 3], "t={i} ms");
            }
        }
        // The flag clears: back to 2 N, at most 0.5 N per tick (no jump).
        let mut prev = f.output();
        for i in 51..=60u32 {
            f.set_model(flagged(false), MS * i);
            let out = f.update([0.0; 3], MS * i, 0.001);
            assert!(!f.unstable());
            let d = norm([out[0] - prev[0], out[1] - prev[1], out[2] - prev[2]]);
            assert!(d <= 0.5 + 1e-5, "t={i} ms: |dF| = {d}");
            let expect = (0.5 * (i - 50) as f32).min(2.0);
            assert!((out[0] - expect).abs() < 1e-5, "t={i} ms: {out:?} vs {expect}");
            prev = out;
        }
    }

    #[test]
    fn an_unstable_model_is_zero_at_the_end_of_its_fade_even_with_a_slow_rate_limit() {
        let mut f = ForceFilter::new(SafetyParameters {
            max_force_rate: 1e9,
            ..SafetyParameters::default()
        });
        f.set_model(flagged(false), Duration::ZERO);
        f.update([0.0; 3], MS, 0.001);
        let mut slow = ForceFilter {
            params: SafetyParameters {
                max_force_rate: 10.0,
                ..SafetyParameters::default()
            },
            ..f.clone()
        };
        for i in 2..=27u32 {
            slow.set_model(flagged(true), MS * i);
            slow.update([0.0; 3], MS * i, 0.001);
        }
        assert_eq!(slow.output(), [0.0; 3]);
        // A core restart forgets the flag with the model.
        slow.clear_model();
        assert!(!slow.unstable() && slow.unstable_fade(MS * 28) == 1.0);
    }

    #[test]
    fn non_finite_evaluation_renders_nothing_new() {
        let mut f = ForceFilter::new(fast());
        f.set_model(model([f32::MAX, f32::MAX, 0.0], 0.0, [0.0; 3]), Duration::ZERO);
        let out = f.update([0.0; 3], MS, 0.001);
        assert!(out.iter().all(|c| c.is_finite()) && norm(out) <= 5.0 + 1e-4);
    }
}
