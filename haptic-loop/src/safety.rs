//! Force rendering with the safety rules that live in the haptic process: evaluate the latest
//! force model `F0 + K (x - x0)`, clamp |F| to the device limit, limit |dF/dt|, and fade to zero
//! when the core goes silent (watchdog).
//!
//! Watchdog: with `age` the time since the last accepted model, the target force is scaled by 1
//! while `age <= hold`, then linearly down to 0 at `age = watchdog`; from `age >= watchdog` on
//! the output is exactly zero (even if the rate limit would ask for a slower ramp: safety first).
//! `hold` defaults to half the watchdog, so pick `--watchdog-ms` above twice the core's step time.

use std::time::Duration;

use incise_ipc::ForceModel;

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
}

impl Default for SafetyParameters {
    fn default() -> Self {
        Self {
            max_force: 5.0,
            max_force_rate: 500.0,
            watchdog: Duration::from_millis(50),
            hold: Duration::from_millis(25),
        }
    }
}

/// State of force rendering between ticks (no allocation).
#[derive(Debug, Clone)]
pub struct ForceFilter {
    params: SafetyParameters,
    model: Option<ForceModel>,
    model_at: Duration,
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
            output: [0.0; 3],
        }
    }

    /// The parameters in use.
    pub fn parameters(&self) -> &SafetyParameters {
        &self.params
    }

    /// Accepts a (validated) model received at loop time `now`.
    pub fn set_model(&mut self, model: ForceModel, now: Duration) {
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
        let target = match &self.model {
            Some(m) => {
                let f = m.evaluate(x);
                let s = self.fade(now.saturating_sub(self.model_at));
                clamp_magnitude([f[0] * s, f[1] * s, f[2] * s], self.params.max_force)
            }
            None => [0.0; 3],
        };
        let target = if target.iter().all(|c| c.is_finite()) {
            target
        } else {
            [0.0; 3]
        };
        let step = self.params.max_force_rate * dt.max(0.0);
        let d = [
            target[0] - self.output[0],
            target[1] - self.output[1],
            target[2] - self.output[2],
        ];
        let d = clamp_magnitude(d, step);
        let mut out = [
            self.output[0] + d[0],
            self.output[1] + d[1],
            self.output[2] + d[2],
        ];
        if self.model.is_some() && self.expired(now) {
            out = [0.0; 3];
        }
        self.output = clamp_magnitude(out, self.params.max_force);
        self.output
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

    #[test]
    fn non_finite_evaluation_renders_nothing_new() {
        let mut f = ForceFilter::new(fast());
        f.set_model(model([f32::MAX, f32::MAX, 0.0], 0.0, [0.0; 3]), Duration::ZERO);
        let out = f.update([0.0; 3], MS, 0.001);
        assert!(out.iter().all(|c| c.is_finite()) && norm(out) <= 5.0 + 1e-4);
    }
}
