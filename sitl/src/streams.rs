//! Stream rates in realtime mode: when each outbound stream is due (wall clock).

use std::time::Duration;

use link::MessageInterval;
use tokio::time::Instant;

/// PX4's rate for a stream nobody asked about (and for MAV_CMD_SET_MESSAGE_INTERVAL with
/// param2 = 0, "default").
pub const DEFAULT_INTERVAL: Duration = Duration::from_millis(20);

/// One periodic stream.
#[derive(Debug, Clone, Copy)]
pub struct Rate {
    interval: Option<Duration>,
    next: Instant,
}

impl Rate {
    pub fn new(interval: Option<Duration>, now: Instant) -> Self {
        Self {
            interval,
            next: now,
        }
    }

    /// A stream at `hz` (disabled if `hz` is not positive).
    pub fn hz(hz: f64, now: Instant) -> Self {
        let interval = (hz.is_finite() && hz > 0.0).then(|| Duration::from_secs_f64(1.0 / hz));
        Self::new(interval, now)
    }

    /// Apply a MAV_CMD_SET_MESSAGE_INTERVAL.
    pub fn set(&mut self, interval: MessageInterval, now: Instant) {
        self.interval = match interval {
            MessageInterval::Default => Some(DEFAULT_INTERVAL),
            MessageInterval::Disabled => None,
            MessageInterval::Micros(us) => Some(Duration::from_micros(u64::from(us.max(1)))),
        };
        self.next = now;
    }

    pub fn enabled(&self) -> bool {
        self.interval.is_some()
    }

    /// Whether the stream is due at `now`; if so, schedules the next one. A stream that
    /// fell behind by more than one interval is not sent in a burst.
    pub fn due(&mut self, now: Instant) -> bool {
        let Some(interval) = self.interval else {
            return false;
        };
        if now < self.next {
            return false;
        }
        self.next += interval;
        if self.next <= now {
            self.next = now + interval;
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_schedules_and_can_be_changed() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut r = Rate::new(Some(DEFAULT_INTERVAL), t0);
        assert!(r.due(t0));
        assert!(!r.due(t0 + ms(10)));
        assert!(r.due(t0 + ms(20)));
        // Far behind: one message, not a burst.
        assert!(r.due(t0 + ms(200)));
        assert!(!r.due(t0 + ms(201)));
        r.set(MessageInterval::Disabled, t0);
        assert!(!r.enabled() && !r.due(t0 + ms(1000)));
        r.set(MessageInterval::Micros(5000), t0 + ms(1000));
        assert!(r.due(t0 + ms(1000)));
        assert!(r.due(t0 + ms(1005)));
        assert!(!Rate::hz(0.0, t0).enabled());
    }
}
