//! A fixed-size latency histogram in microseconds: 1 us buckets below 2 ms, 100 us buckets
//! up to 102 ms, one overflow bucket. Recording never allocates.

use serde::Serialize;

const FINE: u64 = 2_000;
const COARSE_STEP: u64 = 100;
const COARSE_END: u64 = 102_000;
const BUCKETS: usize = (FINE + (COARSE_END - FINE) / COARSE_STEP + 1) as usize;

#[derive(Debug, Clone)]
pub struct Histogram {
    counts: Box<[u64; BUCKETS]>,
    n: u64,
    max: u64,
    sum: u128,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

/// Percentiles of a histogram (upper edge of the bucket; exact below 2 ms).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    pub count: u64,
    pub p50_us: u64,
    pub p99_us: u64,
    pub max_us: u64,
    pub mean_us: f64,
}

impl std::fmt::Display for Stats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "p50 {} us, p99 {} us, max {} us (n {})",
            self.p50_us, self.p99_us, self.max_us, self.count
        )
    }
}

fn bucket(us: u64) -> usize {
    if us < FINE {
        us as usize
    } else if us < COARSE_END {
        (FINE + (us - FINE) / COARSE_STEP) as usize
    } else {
        BUCKETS - 1
    }
}

fn upper_edge(b: usize) -> u64 {
    let b = b as u64;
    if b < FINE {
        b
    } else {
        FINE + (b - FINE + 1) * COARSE_STEP - 1
    }
}

impl Histogram {
    pub fn new() -> Self {
        Self {
            counts: Box::new([0; BUCKETS]),
            n: 0,
            max: 0,
            sum: 0,
        }
    }

    pub fn record(&mut self, us: u64) {
        self.counts[bucket(us)] += 1;
        self.n += 1;
        self.max = self.max.max(us);
        self.sum += u128::from(us);
    }

    pub fn record_duration(&mut self, d: std::time::Duration) {
        self.record(u64::try_from(d.as_micros()).unwrap_or(u64::MAX));
    }

    pub fn count(&self) -> u64 {
        self.n
    }

    /// The `q` quantile (0..=1): the smallest bucket edge below which at least `q n`
    /// samples lie, never above the maximum seen.
    pub fn quantile(&self, q: f64) -> u64 {
        if self.n == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.n as f64).ceil() as u64).max(1);
        let mut cum = 0;
        for (b, &c) in self.counts.iter().enumerate() {
            cum += c;
            if cum >= rank {
                if b == BUCKETS - 1 {
                    return self.max; // overflow bucket
                }
                return upper_edge(b).min(self.max);
            }
        }
        self.max
    }

    pub fn stats(&self) -> Stats {
        Stats {
            count: self.n,
            p50_us: self.quantile(0.5),
            p99_us: self.quantile(0.99),
            max_us: self.max,
            mean_us: if self.n == 0 {
                0.0
            } else {
                self.sum as f64 / self.n as f64
            },
        }
    }

    pub fn reset(&mut self) {
        self.counts.fill(0);
        self.n = 0;
        self.max = 0;
        self.sum = 0;
    }
}

/// A histogram for the whole run and one for the current log window.
#[derive(Debug, Clone, Default)]
pub struct Windowed {
    pub total: Histogram,
    pub window: Histogram,
}

impl Windowed {
    pub fn record_duration(&mut self, d: std::time::Duration) {
        self.total.record_duration(d);
        self.window.record_duration(d);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_exact_below_two_ms() {
        let mut h = Histogram::new();
        for us in 1..=100 {
            h.record(us);
        }
        let s = h.stats();
        assert_eq!(s.count, 100);
        assert_eq!(s.p50_us, 50);
        assert_eq!(s.p99_us, 99);
        assert_eq!(s.max_us, 100);
        assert!((s.mean_us - 50.5).abs() < 1e-9);
    }

    #[test]
    fn coarse_buckets_and_overflow() {
        let mut h = Histogram::new();
        h.record(5_050);
        assert_eq!(h.quantile(0.5), 5_050, "capped at the maximum");
        h.record(10);
        h.record(1_000_000);
        assert_eq!(h.quantile(1.0), 1_000_000);
        assert_eq!(h.quantile(0.0), 10);
        h.reset();
        assert_eq!(h.stats().count, 0);
        assert_eq!(h.quantile(0.5), 0);
    }
}
