//! Waiting between retries while the server is unreachable: a jittered exponential back-off
//! with a cap ([`Backoff`], used by the lease loop and by the retries of a batch's end), and
//! one log line when the server goes away and one when it is back ([`Link`]), not one per
//! retry.

use std::sync::Mutex;
use std::time::{Duration, Instant};

/// A jittered exponential back-off: each delay is drawn uniformly in `[d/2, d]`, then `d`
/// doubles, up to `cap`; [`Backoff::reset`] (on a success) starts again from the first delay.
/// The jitter spreads the retries of many workers cut off at once, so that they do not all
/// come back at the same instant.
#[derive(Clone, Debug)]
pub struct Backoff {
    first: Duration,
    cap: Duration,
    next: Duration,
}

impl Backoff {
    /// Delays from about `first` up to `cap` (`first` is raised to at least 1 ms and `cap` to
    /// at least `first`).
    pub fn new(first: Duration, cap: Duration) -> Backoff {
        let first = first.max(Duration::from_millis(1));
        let cap = cap.max(first);
        Backoff {
            first,
            cap,
            next: first,
        }
    }

    /// The next delay to wait, in `[d/2, d]` for the current `d`; doubles `d` (up to the cap).
    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        self.next = (d * 2).min(self.cap);
        let high = d.as_nanos() as u64;
        Duration::from_nanos(rand::random_range(high / 2..=high))
    }

    /// Starts again from the first delay (after a success).
    pub fn reset(&mut self) {
        self.next = self.first;
    }

    /// The longest delay this back-off waits.
    pub fn cap(&self) -> Duration {
        self.cap
    }
}

/// Whether the server answers, shared by a worker's threads: the first failure after a
/// success logs one warning, the first success after failures one info line; the failures in
/// between are logged at debug level only.
#[derive(Debug)]
pub struct Link {
    url: String,
    cap: Duration,
    down_since: Mutex<Option<Instant>>,
}

impl Link {
    /// The link to the server at `url`, whose retries back off up to `cap`.
    pub fn new(url: &str, cap: Duration) -> Link {
        Link {
            url: url.to_string(),
            cap,
            down_since: Mutex::new(None),
        }
    }

    /// A request could not reach the server (`error`); `what` names the request.
    pub fn unreachable(&self, what: &str, error: &dyn std::fmt::Display) {
        let mut down = self.down_since.lock().unwrap_or_else(|p| p.into_inner());
        if down.is_none() {
            *down = Some(Instant::now());
            tracing::warn!(
                target: "csm_worker::link",
                "server unreachable at {}: {error}; retrying with back-off up to {:.0} s",
                self.url,
                self.cap.as_secs_f64()
            );
        } else {
            tracing::debug!(target: "csm_worker::link", error = %error, "{what} failed; retrying");
        }
    }

    /// The server answered (any status: it is reachable).
    pub fn reachable(&self) {
        let mut down = self.down_since.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(since) = down.take() {
            tracing::info!(
                target: "csm_worker::link",
                "server reachable again after {:.1} s",
                since.elapsed().as_secs_f64()
            );
        }
    }

    /// Whether the last request failed to reach the server.
    pub fn is_down(&self) -> bool {
        self.down_since
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_are_jittered_doubling_and_capped() {
        let mut b = Backoff::new(Duration::from_millis(100), Duration::from_millis(700));
        let highs = [100u64, 200, 400, 700, 700, 700];
        for high in highs {
            let d = b.next_delay();
            let high = Duration::from_millis(high);
            assert!(
                d >= high / 2 && d <= high,
                "{d:?} not in [{:?}, {high:?}]",
                high / 2
            );
        }
        b.reset();
        let d = b.next_delay();
        assert!(d >= Duration::from_millis(50) && d <= Duration::from_millis(100));
        assert_eq!(b.cap(), Duration::from_millis(700));
    }

    #[test]
    fn jitter_spreads_the_delays() {
        let draws: Vec<Duration> = (0..50)
            .map(|_| Backoff::new(Duration::from_secs(1), Duration::from_secs(1)).next_delay())
            .collect();
        assert!(draws.iter().any(|d| *d != draws[0]), "no jitter: {draws:?}");
    }

    #[test]
    fn a_cap_below_the_first_delay_is_raised() {
        let mut b = Backoff::new(Duration::from_millis(200), Duration::from_millis(10));
        assert!(b.next_delay() <= Duration::from_millis(200));
        assert_eq!(b.cap(), Duration::from_millis(200));
    }

    #[test]
    fn the_link_remembers_an_outage_until_an_answer() {
        let link = Link::new("http://x", Duration::from_secs(1));
        assert!(!link.is_down());
        link.unreachable("lease", &"refused");
        link.unreachable("lease", &"refused");
        assert!(link.is_down());
        link.reachable();
        assert!(!link.is_down());
    }
}
