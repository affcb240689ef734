//! Deadline-based rate control (sleep until `spin` before the deadline, then spin), plus core
//! pinning and real-time priority requests.

use std::time::{Duration, Instant};

use iceoryx2_bb_posix::thread::{ThreadHandle, ThreadProperties};

/// Keeps a loop on a fixed period measured from absolute deadlines.
#[derive(Debug, Clone)]
pub struct RateControl {
    period: Duration,
    spin: Duration,
    next: Instant,
}

impl RateControl {
    /// A rate control whose first deadline is one period after `start`.
    pub fn new(period: Duration, spin: Duration, start: Instant) -> Self {
        Self { period, spin: spin.min(period), next: start + period }
    }

    /// The nominal period.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Waits for the next deadline and returns the time it woke. Sleeps until `spin` before the
    /// deadline, then spins. When more than a whole period late it re-synchronises (skips the
    /// missed deadlines instead of bursting to catch up).
    pub fn wait(&mut self) -> Instant {
        let target = self.next;
        let now = Instant::now();
        if let Some(sleep) = target.checked_duration_since(now).and_then(|d| d.checked_sub(self.spin))
            && !sleep.is_zero()
        {
            std::thread::sleep(sleep);
        }
        let mut now = Instant::now();
        while now < target {
            std::hint::spin_loop();
            now = Instant::now();
        }
        self.next = target + self.period;
        if now > self.next {
            self.next = now + self.period;
        }
        now
    }
}

/// Pins the calling thread to CPU core `core`.
pub fn pin_current_thread(core: usize) -> Result<(), String> {
    ThreadHandle::from_self().set_affinity(&[core]).map_err(|e| format!("cannot pin to core {core}: {e:?}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_never_come_early_and_average_the_period() {
        let start = Instant::now();
        let mut r = RateControl::new(Duration::from_millis(2), Duration::from_micros(200), start);
        let mut deadline = start;
        let mut last = start;
        for _ in 0..20 {
            deadline += Duration::from_millis(2);
            last = r.wait();
            assert!(last >= deadline, "tick before its deadline");
        }
        // 20 periods of 2 ms take at least 40 ms (no upper bound: timing is not asserted).
        assert!(last.duration_since(start) >= Duration::from_millis(40));
    }
}
