//! Link faults per stream (docs/sitl.md, "Link faults"): packet loss, latency with jitter,
//! duplicates, reordering and drop-out windows, from a TOML faults file or built in code.
//!
//! Pure: no IO besides reading the file, no clock. A [`FaultChannel`] is fed the packets of
//! one stream with two times in microseconds: `now_us`, the clock delays run on (simulated
//! time in lockstep, wall time since the first step in realtime), and `sim_us`, the plant's
//! time that drop-out windows are given in. Its random draws come from a ChaCha8 generator
//! seeded with the file's `seed` and the stream's index, so a run is repeatable and the
//! draws of one stream do not depend on what is configured for another.

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use team::diagnostics::{ConfigError, Diagnostic, FieldPath, SourceMap, field_at};

/// What a faults file is called in error messages.
const KIND: &str = "faults file";

/// The streams faults can be put on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    /// ODOMETRY from the mocap bridge.
    Mocap,
    /// ATTITUDE_QUATERNION.
    Attitude,
    /// LOCAL_POSITION_NED.
    LocalPosition,
    /// HIGHRES_IMU (the lockstep step marker).
    Imu,
    /// The daemon's motor messages (SET_ACTUATOR_CONTROL_TARGET / HIL_ACTUATOR_CONTROLS),
    /// faulted on receipt.
    Motors,
}

impl Stream {
    pub const ALL: [Stream; 5] = [
        Stream::Mocap,
        Stream::Attitude,
        Stream::LocalPosition,
        Stream::Imu,
        Stream::Motors,
    ];

    /// The table name in the faults file.
    pub fn name(self) -> &'static str {
        match self {
            Stream::Mocap => "mocap",
            Stream::Attitude => "attitude",
            Stream::LocalPosition => "local_position",
            Stream::Imu => "imu",
            Stream::Motors => "motors",
        }
    }

    fn index(self) -> u64 {
        Stream::ALL.iter().position(|&s| s == self).unwrap_or(0) as u64
    }
}

/// A faults file: one optional table per stream and the generator's seed.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    /// Seed of the random draws (default 0); `scratchteam sitl --fault-seed` overrides it.
    #[serde(default)]
    pub seed: u64,
    pub mocap: Option<StreamFaults>,
    pub attitude: Option<StreamFaults>,
    pub local_position: Option<StreamFaults>,
    pub imu: Option<StreamFaults>,
    pub motors: Option<StreamFaults>,
    /// PX4's 1 Hz HEARTBEAT on every face: drop-out windows only.
    pub heartbeat: Option<HeartbeatFaults>,
}

/// `[heartbeat]`: windows of simulated time in which the PX4 face sends no HEARTBEAT
/// (its other streams go on), as when a flood makes the kernel drop the 1 Hz heartbeats
/// but not all of the 50-250 Hz telemetry.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeartbeatFaults {
    #[serde(default)]
    pub dropout: Vec<Dropout>,
}

impl HeartbeatFaults {
    /// Whether no HEARTBEAT goes out at simulated time `sim_us`.
    pub fn silent(&self, sim_us: u64) -> bool {
        self.dropout.iter().any(|d| d.contains(sim_us))
    }
}

/// The faults of one stream. Every field is optional; the default passes every packet
/// through at once.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamFaults {
    /// Probability that a packet is lost [0, 1].
    #[serde(default)]
    pub loss: f64,
    /// Fixed delay of every packet [ms].
    #[serde(default)]
    pub latency_ms: f64,
    /// Extra delay per packet, uniform in [0, jitter_ms] [ms]; a jitter larger than the
    /// stream's period reorders packets by itself.
    #[serde(default)]
    pub jitter_ms: f64,
    /// Probability that a packet arrives twice (the copy right after the original) [0, 1].
    #[serde(default)]
    pub duplicate: f64,
    /// Probability that a packet is held back and delivered right after the next packet
    /// of the same stream [0, 1].
    #[serde(default)]
    pub reorder: f64,
    /// Windows of simulated time in which no packet of the stream gets through.
    #[serde(default)]
    pub dropout: Vec<Dropout>,
}

/// `[[STREAM.dropout]]`: nothing gets through for `start_s <= t < start_s + duration_s`
/// (simulated time of the plant).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dropout {
    pub start_s: f64,
    pub duration_s: f64,
}

impl Dropout {
    fn contains(&self, sim_us: u64) -> bool {
        let start = us(self.start_s);
        let end = us(self.start_s + self.duration_s);
        (start..end).contains(&sim_us)
    }
}

fn us(seconds: f64) -> u64 {
    (seconds * 1e6).round().max(0.0) as u64
}

impl StreamFaults {
    /// Whether every packet passes at once, unchanged.
    pub fn is_clean(&self) -> bool {
        self.loss == 0.0
            && self.latency_ms == 0.0
            && self.jitter_ms == 0.0
            && self.duplicate == 0.0
            && self.reorder == 0.0
            && self.dropout.is_empty()
    }

    fn check(&self, path: &FieldPath, diags: &mut Vec<Diagnostic>) {
        let mut err = |field: FieldPath, message: String| {
            diags.push(Diagnostic::error(field, message));
        };
        for (name, p) in [
            ("loss", self.loss),
            ("duplicate", self.duplicate),
            ("reorder", self.reorder),
        ] {
            if !(0.0..=1.0).contains(&p) {
                err(
                    path.key(name),
                    format!("must be a probability in [0, 1], got {p}"),
                );
            }
        }
        for (name, ms) in [
            ("latency_ms", self.latency_ms),
            ("jitter_ms", self.jitter_ms),
        ] {
            if !(ms >= 0.0 && ms.is_finite()) {
                err(
                    path.key(name),
                    format!("must be a finite, non-negative time in ms, got {ms}"),
                );
            }
        }
        check_dropouts(&self.dropout, path, diags);
    }
}

/// Each window's start (finite, >= 0) and duration (finite, > 0), under `path.dropout[k]`.
fn check_dropouts(dropout: &[Dropout], path: &FieldPath, diags: &mut Vec<Diagnostic>) {
    for (k, d) in dropout.iter().enumerate() {
        let at = path.key("dropout").index(k);
        if !(d.start_s >= 0.0 && d.start_s.is_finite()) {
            diags.push(Diagnostic::error(
                at.key("start_s"),
                format!(
                    "must be a finite, non-negative time in s, got {}",
                    d.start_s
                ),
            ));
        }
        if !(d.duration_s > 0.0 && d.duration_s.is_finite()) {
            diags.push(Diagnostic::error(
                at.key("duration_s"),
                format!("must be a finite, positive time in s, got {}", d.duration_s),
            ));
        }
    }
}

impl FaultConfig {
    /// Reads, parses and validates a faults file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = ConfigError::read(path, KIND)?;
        Self::from_toml(&text, path)
    }

    /// Parses and validates faults-file text; `file` names it in messages.
    pub fn from_toml(text: &str, file: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let file = file.as_ref().to_path_buf();
        let map = SourceMap::new(text);
        let config: Self = toml::from_str(text).map_err(|e| {
            let offset = e.span().map(|s| s.start);
            let mut d = Diagnostic::error(
                offset.map_or_else(FieldPath::root, |o| field_at(text, o)),
                e.message().trim().to_string(),
            );
            d.line = offset.map(|o| map.line_of(o));
            ConfigError {
                file: file.clone(),
                kind: KIND,
                diagnostics: vec![d],
            }
        })?;
        let mut diagnostics = config.diagnostics();
        if diagnostics.is_empty() {
            return Ok(config);
        }
        map.locate(&mut diagnostics);
        Err(ConfigError {
            file,
            kind: KIND,
            diagnostics,
        })
    }

    /// Checks the ranges of a config built in code (`SitlOptions::faults`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let diagnostics = self.diagnostics();
        if diagnostics.is_empty() {
            Ok(())
        } else {
            Err(ConfigError {
                file: PathBuf::from("(faults)"),
                kind: KIND,
                diagnostics,
            })
        }
    }

    fn diagnostics(&self) -> Vec<Diagnostic> {
        let mut diags = Vec::new();
        for s in Stream::ALL {
            if let Some(f) = self.stream(s) {
                f.check(&FieldPath::root().key(s.name()), &mut diags);
            }
        }
        if let Some(h) = &self.heartbeat {
            check_dropouts(&h.dropout, &FieldPath::root().key("heartbeat"), &mut diags);
        }
        diags
    }

    /// The faults of one stream, if it has a table.
    pub fn stream(&self, s: Stream) -> Option<&StreamFaults> {
        match s {
            Stream::Mocap => self.mocap.as_ref(),
            Stream::Attitude => self.attitude.as_ref(),
            Stream::LocalPosition => self.local_position.as_ref(),
            Stream::Imu => self.imu.as_ref(),
            Stream::Motors => self.motors.as_ref(),
        }
    }

    /// Whether the stream passes every packet at once.
    pub fn is_clean(&self, s: Stream) -> bool {
        self.stream(s).is_none_or(StreamFaults::is_clean)
    }
}

/// What the faults did to one stream (sitl_report.json `faults.STREAM`), from the first
/// step on. `offered + duplicated = sent + dropped_random + dropped_dropout + pending`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StreamCounts {
    /// Packets the shim produced (or, for `motors`, received from the daemon).
    pub offered: u64,
    /// Packets that went out (or, for `motors`, were handed to the motor input), copies
    /// included.
    pub sent: u64,
    /// Lost at random (`loss`).
    pub dropped_random: u64,
    /// Lost in a drop-out window.
    pub dropped_dropout: u64,
    /// Extra copies made (`duplicate`).
    pub duplicated: u64,
    /// Held back behind the next packet (`reorder`).
    pub reordered: u64,
    /// Given a positive delay (`latency_ms` + jitter).
    pub delayed: u64,
    /// Still queued or held back when the run ended.
    pub pending: u64,
}

/// sitl_report.json `faults`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FaultReport {
    /// The seed in use (null: no faults configured).
    pub seed: Option<u64>,
    pub mocap: StreamCounts,
    pub attitude: StreamCounts,
    pub local_position: StreamCounts,
    pub imu: StreamCounts,
    pub motors: StreamCounts,
    /// PX4 HEARTBEATs not sent (one per face) in a `[heartbeat]` drop-out window.
    pub heartbeats_dropped: u64,
    /// Lockstep steps at which no HIGHRES_IMU went out (dropped, delayed or held back):
    /// flown with the last commands at once, without waiting for an answer.
    pub steps_without_imu: u64,
    /// Lockstep steps flown (armed in offboard) with at least one robot's command older
    /// than the step, whatever the reason (delayed IMU or motors, lost packets, missed
    /// steps).
    pub stale_command_steps: u64,
}

impl FaultReport {
    pub fn stream_mut(&mut self, s: Stream) -> &mut StreamCounts {
        match s {
            Stream::Mocap => &mut self.mocap,
            Stream::Attitude => &mut self.attitude,
            Stream::LocalPosition => &mut self.local_position,
            Stream::Imu => &mut self.imu,
            Stream::Motors => &mut self.motors,
        }
    }
}

/// One stream's packets through its faults.
#[derive(Debug, Clone)]
pub struct FaultChannel<T> {
    faults: StreamFaults,
    clean: bool,
    rng: ChaCha8Rng,
    /// (release time [us], sequence number, packet), in release order.
    queue: Vec<(u64, u64, T)>,
    seq: u64,
    /// A packet held back until the next one is released.
    held: Option<T>,
    counts: StreamCounts,
}

impl<T: Clone> FaultChannel<T> {
    /// A channel with `faults` (none: pass everything), drawing from `seed` and the
    /// stream's own generator stream.
    pub fn new(faults: Option<&StreamFaults>, seed: u64, stream: Stream) -> Self {
        let faults = faults.cloned().unwrap_or_default();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream.index());
        Self {
            clean: faults.is_clean(),
            faults,
            rng,
            queue: Vec::new(),
            seq: 0,
            held: None,
            counts: StreamCounts::default(),
        }
    }

    /// A packet sent at `now_us` (the delay clock) when the plant is at `sim_us`.
    pub fn offer(&mut self, packet: T, now_us: u64, sim_us: u64) {
        self.counts.offered += 1;
        if self.clean {
            self.push(now_us, packet);
            return;
        }
        let f = &self.faults;
        if f.dropout.iter().any(|d| d.contains(sim_us)) {
            self.counts.dropped_dropout += 1;
            return;
        }
        if f.loss > 0.0 && self.rng.random_bool(f.loss) {
            self.counts.dropped_random += 1;
            return;
        }
        let mut delay_ms = f.latency_ms;
        if f.jitter_ms > 0.0 {
            delay_ms += self.rng.random::<f64>() * f.jitter_ms;
        }
        let delay_us = (delay_ms * 1e3).round() as u64;
        if delay_us > 0 {
            self.counts.delayed += 1;
        }
        let copy = f.duplicate > 0.0 && self.rng.random_bool(f.duplicate);
        if copy {
            self.counts.duplicated += 1;
            self.push(now_us + delay_us, packet.clone());
        }
        self.push(now_us + delay_us, packet);
    }

    fn push(&mut self, release_us: u64, packet: T) {
        let seq = self.seq;
        self.seq += 1;
        let at = self
            .queue
            .partition_point(|&(r, s, _)| (r, s) <= (release_us, seq));
        self.queue.insert(at, (release_us, seq, packet));
    }

    /// The packets due at `now_us` (release time <= now), in the order they arrive.
    pub fn release(&mut self, now_us: u64) -> Vec<T> {
        let due = self.queue.partition_point(|&(r, _, _)| r <= now_us);
        let mut out = Vec::with_capacity(due + 1);
        for (_, _, packet) in self.queue.drain(..due) {
            if !self.clean
                && self.held.is_none()
                && self.faults.reorder > 0.0
                && self.rng.random_bool(self.faults.reorder)
            {
                self.counts.reordered += 1;
                self.held = Some(packet);
                continue;
            }
            out.push(packet);
            out.extend(self.held.take());
        }
        self.counts.sent += out.len() as u64;
        out
    }

    /// When the next queued packet is due [us of the delay clock].
    pub fn next_release_us(&self) -> Option<u64> {
        self.queue.first().map(|&(r, _, _)| r)
    }

    pub fn counts(&self) -> StreamCounts {
        StreamCounts {
            pending: (self.queue.len() + usize::from(self.held.is_some())) as u64,
            ..self.counts
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD_US: u64 = 5000;

    fn faults(text: &str) -> StreamFaults {
        let config = FaultConfig::from_toml(&format!("[mocap]\n{text}"), "test.toml")
            .unwrap_or_else(|e| panic!("{e}"));
        config.mocap.unwrap()
    }

    /// Offers packet k at step k for `steps` steps (lockstep: now = sim time) and returns,
    /// per step, the packets released then.
    fn run(f: &StreamFaults, seed: u64, steps: u64) -> (Vec<Vec<u64>>, StreamCounts) {
        let mut ch = FaultChannel::new(Some(f), seed, Stream::Mocap);
        let out = (0..steps)
            .map(|k| {
                ch.offer(k, k * PERIOD_US, k * PERIOD_US);
                ch.release(k * PERIOD_US)
            })
            .collect();
        (out, ch.counts())
    }

    fn conserved(c: &StreamCounts) -> bool {
        c.offered + c.duplicated == c.sent + c.dropped_random + c.dropped_dropout + c.pending
    }

    #[test]
    fn no_faults_pass_every_packet_at_once_in_order() {
        let (out, c) = run(&StreamFaults::default(), 0, 100);
        for (k, got) in out.iter().enumerate() {
            assert_eq!(got, &vec![k as u64]);
        }
        assert_eq!((c.offered, c.sent, c.delayed, c.pending), (100, 100, 0, 0));
    }

    #[test]
    fn loss_of_10_percent_over_10k_packets_is_within_binomial_tolerance() {
        let f = faults("loss = 0.1");
        let n = 10_000;
        let (out, c) = run(&f, 7, n);
        let lost = c.dropped_random as f64;
        // Binomial(10000, 0.1): mean 1000, sd 30; 4 sd.
        assert!((lost - 1000.0).abs() < 120.0, "lost {lost}");
        assert_eq!(c.sent + c.dropped_random, n);
        assert_eq!(out.iter().map(Vec::len).sum::<usize>() as u64, c.sent);
        assert!(conserved(&c));
        // Deterministic: the same seed loses the same packets, another seed others.
        assert_eq!(run(&f, 7, n).0, out);
        assert_ne!(run(&f, 8, n).0, out);
    }

    #[test]
    fn latency_releases_at_the_first_step_at_or_after_send_plus_delay() {
        // 20 ms at the 5 ms period: 4 steps.
        let (out, c) = run(&faults("latency_ms = 20"), 0, 50);
        for (k, got) in out.iter().enumerate() {
            let want: Vec<u64> = if k >= 4 { vec![k as u64 - 4] } else { vec![] };
            assert_eq!(got, &want, "step {k}");
        }
        assert_eq!((c.delayed, c.pending), (50, 4));
        // 12 ms: due at 12 ms after sending, released at the step at 15 ms (3 steps).
        let (out, _) = run(&faults("latency_ms = 12"), 0, 10);
        assert!(out[2].is_empty());
        assert_eq!(out[3], vec![0]);
    }

    #[test]
    fn jitter_delays_within_latency_plus_jitter_and_reorders_when_large() {
        let f = faults("latency_ms = 10\njitter_ms = 20");
        let n = 2000;
        let (out, c) = run(&f, 3, n);
        let mut released_at = vec![None; n as usize];
        for (step, got) in out.iter().enumerate() {
            for &k in got {
                released_at[k as usize] = Some(step as u64);
            }
        }
        let mut inversions = 0;
        let mut last = 0;
        let mut spread = [0u64; 5];
        for (k, at) in released_at.iter().enumerate() {
            let Some(at) = *at else { continue };
            let lag = at - k as u64;
            // 10..30 ms at 5 ms steps: 2 to 6 steps.
            assert!((2..=6).contains(&lag), "packet {k} lag {lag}");
            spread[(lag - 2) as usize] += 1;
            if k > 0 && at < last {
                inversions += 1;
            }
            last = last.max(at);
        }
        // Uniform jitter: every lag is common, and packets overtake each other.
        assert!(spread[1..4].iter().all(|&s| s > n / 8), "{spread:?}");
        assert!(inversions > n / 10, "inversions {inversions}");
        assert_eq!(c.delayed, n);
        assert!(conserved(&c));
    }

    #[test]
    fn dropout_windows_drop_everything_inside_and_nothing_outside() {
        let f = faults(
            "[[mocap.dropout]]\nstart_s = 0.1\nduration_s = 0.05\n\
             [[mocap.dropout]]\nstart_s = 0.3\nduration_s = 0.3\n",
        );
        let (out, c) = run(&f, 0, 200);
        for (k, got) in out.iter().enumerate() {
            // 0.1 s = step 20, 0.15 s = step 30, 0.3 s = step 60, 0.6 s = step 120.
            let inside = (20..30).contains(&k) || (60..120).contains(&k);
            assert_eq!(got.is_empty(), inside, "step {k}");
        }
        assert_eq!(c.dropped_dropout, 10 + 60);
        assert_eq!(c.sent, 200 - 70);
    }

    #[test]
    fn duplicates_and_reorders_are_counted_and_conserve_packets() {
        let n = 10_000u64;
        let (out, c) = run(&faults("duplicate = 0.2"), 1, n);
        // Binomial(10000, 0.2): sd 40.
        assert!((c.duplicated as f64 - 2000.0).abs() < 160.0, "{c:?}");
        assert_eq!(c.sent, n + c.duplicated);
        let flat: Vec<u64> = out.concat();
        let twice = flat.windows(2).filter(|w| w[0] == w[1]).count() as u64;
        assert_eq!(
            twice, c.duplicated,
            "the copy comes right after the original"
        );

        let (out, c) = run(&faults("reorder = 0.1"), 1, n);
        let flat: Vec<u64> = out.concat();
        // Each held-back packet comes right after its successor: adjacent swaps only.
        let swapped = flat.windows(2).filter(|w| w[0] > w[1]).count() as u64;
        assert_eq!(swapped, c.reordered);
        for w in flat.windows(2).filter(|w| w[0] > w[1]) {
            assert_eq!(w[0], w[1] + 1);
        }
        // While one is held the next is not drawn: expected n p / (1 + p) ~ 909.
        assert!((c.reordered as f64 - 909.0).abs() < 120.0, "{c:?}");
        assert_eq!(c.sent + c.pending, n);
        assert!(conserved(&c));
        let mut sorted = flat.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), flat.len());
    }

    #[test]
    fn next_release_reports_the_earliest_queued_packet() {
        let f = faults("latency_ms = 3");
        let mut ch = FaultChannel::new(Some(&f), 0, Stream::Mocap);
        assert_eq!(ch.next_release_us(), None);
        ch.offer(1u8, 1000, 0);
        assert_eq!(ch.next_release_us(), Some(4000));
        assert!(ch.release(3999).is_empty());
        assert_eq!(ch.release(4000), vec![1]);
    }

    #[test]
    fn streams_draw_independently_of_each_other() {
        let f = faults("loss = 0.5");
        let draws = |s: Stream| {
            let mut ch = FaultChannel::new(Some(&f), 0, s);
            (0..64u64).for_each(|k| ch.offer(k, k, k));
            ch.release(u64::MAX)
        };
        assert_ne!(draws(Stream::Mocap), draws(Stream::Imu));
        assert_eq!(draws(Stream::Imu), draws(Stream::Imu));
    }

    fn error(text: &str) -> String {
        FaultConfig::from_toml(text, "bad.toml")
            .expect_err("an error")
            .to_string()
    }

    #[test]
    fn parse_errors_name_the_file_the_field_and_the_line() {
        let e = error("seed = 3\n\n[mocap]\nloss = 0.1\nlos = 0.2\n");
        assert!(
            e.contains("bad.toml:5: error: mocap.los: unknown field `los`"),
            "{e}"
        );
        let e = error("[imu]\nlatency_ms = \"20\"\n");
        assert!(
            e.contains("bad.toml:2: error: imu.latency_ms: invalid type"),
            "{e}"
        );
        let e = error("[gps]\nloss = 0.1\n");
        assert!(
            e.contains("bad.toml:1: error: gps: unknown field `gps`"),
            "{e}"
        );
        let e = error("[mocap]\n[[mocap.dropout]]\nstart_s = 1.0\nduraton_s = 0.3\n");
        assert!(
            e.contains("bad.toml:4: error: mocap.dropout[0].duraton_s: unknown field"),
            "{e}"
        );
        let e = error("[mocap]\n[[mocap.dropout]]\nstart_s = 1.0\n");
        assert!(
            e.contains("bad.toml:2: error: mocap.dropout[0]: missing field `duration_s`"),
            "{e}"
        );
        let e = error("seed = -1\n");
        assert!(e.contains("bad.toml:1: error: seed:"), "{e}");
        let e = error("[mocap\nloss = 1\n");
        assert!(e.contains("bad.toml:1: error:"), "{e}");
    }

    #[test]
    fn heartbeat_windows_silence_the_heartbeat_and_are_checked() {
        let text = "[[heartbeat.dropout]]\nstart_s = 3.0\nduration_s = 3.0\n";
        let h = FaultConfig::from_toml(text, "hb.toml")
            .unwrap()
            .heartbeat
            .unwrap();
        assert!(!h.silent(2_999_999) && h.silent(3_000_000) && h.silent(5_999_999));
        assert!(!h.silent(6_000_000));
        let e = error("[[heartbeat.dropout]]\nstart_s = 1.0\nduration_s = -2\n");
        assert!(
            e.contains(
                "bad.toml:3: error: heartbeat.dropout[0].duration_s: must be a finite, positive"
            ),
            "{e}"
        );
        let e = error("[heartbeat]\nloss = 0.5\n");
        assert!(
            e.contains("bad.toml:2: error: heartbeat.loss: unknown field `loss`"),
            "{e}"
        );
    }

    #[test]
    fn range_errors_name_every_bad_field_and_its_line() {
        let e = error(
            "[mocap]\nloss = 1.5\n\n[motors]\njitter_ms = -1.0\nreorder = nan\n\
             [[motors.dropout]]\nstart_s = 2.0\nduration_s = 0.0\n",
        );
        assert!(e.contains("4 errors"), "{e}");
        assert!(
            e.contains("bad.toml:2: error: mocap.loss: must be a probability in [0, 1], got 1.5"),
            "{e}"
        );
        assert!(
            e.contains("bad.toml:6: error: motors.reorder: must be a probability"),
            "{e}"
        );
        assert!(
            e.contains("bad.toml:5: error: motors.jitter_ms: must be a finite, non-negative"),
            "{e}"
        );
        assert!(
            e.contains(
                "bad.toml:9: error: motors.dropout[0].duration_s: must be a finite, positive"
            ),
            "{e}"
        );
        let e = error("[attitude]\n[[attitude.dropout]]\nstart_s = -1\nduration_s = inf\n");
        assert!(
            e.contains("bad.toml:3: error: attitude.dropout[0].start_s"),
            "{e}"
        );
        assert!(
            e.contains("bad.toml:4: error: attitude.dropout[0].duration_s"),
            "{e}"
        );
        // A config built in code is checked too.
        let bad = FaultConfig {
            imu: Some(StreamFaults {
                duplicate: 2.0,
                ..StreamFaults::default()
            }),
            ..FaultConfig::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("imu.duplicate")
        );
    }

    #[test]
    fn the_shipped_fault_files_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("faults");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let c = FaultConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
                assert!(
                    Stream::ALL.iter().any(|&s| !c.is_clean(s)),
                    "{}",
                    path.display()
                );
                n += 1;
            }
        }
        assert!(n >= 4, "{n} fault files in {}", dir.display());
    }
}
