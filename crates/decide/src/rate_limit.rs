//! A warning rate limit: the first, then at most one per interval with a count.

use std::time::{Duration, Instant};

/// Rate limit of warnings: the first, then at most one per interval with a count.
pub struct RateLimited {
    last: Option<Instant>,
    suppressed: u64,
    interval: Duration,
}

impl RateLimited {
    pub fn new(interval: Duration) -> Self {
        Self {
            last: None,
            suppressed: 0,
            interval,
        }
    }

    /// `Some(suppressed since the last report)` when a report is due now.
    pub fn due(&mut self, now: Instant) -> Option<u64> {
        match self.last {
            Some(t) if now.saturating_duration_since(t) < self.interval => {
                self.suppressed += 1;
                None
            }
            _ => {
                self.last = Some(now);
                Some(std::mem::take(&mut self.suppressed))
            }
        }
    }
}
