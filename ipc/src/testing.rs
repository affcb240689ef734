//! Test support for the integration tests of the workspace (this crate's, the haptic loop's and
//! the `incise` tool's): [`wait_until`], the one way their tests wait for an event.
//!
//! No test waits for a fixed time: each polls for the event it needs under a [`WaitBound`]
//! whose limit only a hung process reaches.

use std::time::{Duration, Instant};

/// How long [`wait_until`] may wait, and how long it sleeps between two polls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WaitBound {
    /// The longest wait; reaching it fails the test as hung.
    pub limit: Duration,
    /// The sleep between two polls.
    pub poll_every: Duration,
}

/// Calls `poll` until it returns `Some` and returns its value, sleeping
/// [`bound.poll_every`](WaitBound::poll_every) between calls; panics naming `what` after
/// [`bound.limit`](WaitBound::limit).
///
/// # Examples
///
/// ```
/// use std::time::Duration;
/// use incise_ipc::testing::{WaitBound, wait_until};
/// let bound = WaitBound { limit: Duration::from_secs(5), poll_every: Duration::from_millis(1) };
/// let mut n = 0;
/// let at = wait_until("the third poll", bound, || {
///     n += 1;
///     (n == 3).then_some(n)
/// });
/// assert_eq!(at, 3);
/// ```
pub fn wait_until<T>(what: &str, bound: WaitBound, mut poll: impl FnMut() -> Option<T>) -> T {
    let end = Instant::now() + bound.limit;
    loop {
        if let Some(v) = poll() {
            return v;
        }
        assert!(Instant::now() < end, "hung: no {what} within {:?}", bound.limit);
        std::thread::sleep(bound.poll_every);
    }
}
