//! Dead motors: a hosted robot whose motor output PX4's ESC telemetry (ESC_STATUS) reports
//! at 0 rpm while the daemon commands it thrust. The daemon cannot stop a motor from
//! failing, but it must not go on believing the robot flies: each such robot is reported
//! (warning log line, STATUSTEXT, `dead_motor_reports` in the flight report) once per
//! episode. Pure: the caller gives the ESC readings and the time.

use std::time::{Duration, Instant};

/// How long a motor must read 0 rpm while commanded before it is reported (ESC telemetry
/// comes at 10 Hz; one zero reading may be a motor spinning up).
pub const DEAD_AFTER: Duration = Duration::from_millis(300);
/// An ESC reading older than this is no evidence either way.
pub const READING_MAX_AGE: Duration = Duration::from_millis(500);
/// Below this commanded thrust [N] a motor at 0 rpm is not a surprise.
pub const COMMANDED_N: f64 = 0.1;

/// The latest ESC reading per output channel (`rpm`, when it came).
#[derive(Debug, Default, Clone)]
pub struct EscReadings {
    by_channel: Vec<Option<(i32, Instant)>>,
}

impl EscReadings {
    /// The rpm of the channels `first .. first + 4` (one ESC_STATUS), received at `at`.
    pub fn put(&mut self, first: u8, rpm: [i32; 4], at: Instant) {
        let first = usize::from(first);
        if self.by_channel.len() < first + 4 {
            self.by_channel.resize(first + 4, None);
        }
        for (k, r) in rpm.into_iter().enumerate() {
            self.by_channel[first + k] = Some((r, at));
        }
    }

    /// The reading of `channel` if it is younger than [`READING_MAX_AGE`] at `now`.
    pub fn fresh(&self, channel: u32, now: Instant) -> Option<i32> {
        self.by_channel
            .get(channel as usize)
            .copied()
            .flatten()
            .filter(|(_, at)| now.saturating_duration_since(*at) <= READING_MAX_AGE)
            .map(|(r, _)| r)
    }
}

/// Per hosted robot: since when it has read 0 rpm while commanded, and whether that
/// episode was reported.
#[derive(Debug, Clone)]
pub struct MotorCheck {
    zero_since: Vec<Option<Instant>>,
    reported: Vec<bool>,
}

impl MotorCheck {
    pub fn new(robots: usize) -> Self {
        Self {
            zero_since: vec![None; robots],
            reported: vec![false; robots],
        }
    }

    /// One look at the hosted robots' (`channel`, commanded thrust [N]) against the ESC
    /// readings at `now`: the indices of the robots found dead this time (each episode
    /// once; a robot whose motor spins again, or is no longer commanded, starts over).
    pub fn observe(
        &mut self,
        commands: &[(u32, f64)],
        esc: &EscReadings,
        now: Instant,
    ) -> Vec<usize> {
        let mut dead = Vec::new();
        for (k, &(channel, thrust)) in commands.iter().enumerate() {
            let zero = thrust > COMMANDED_N && esc.fresh(channel, now) == Some(0);
            if !zero {
                self.zero_since[k] = None;
                self.reported[k] = false;
                continue;
            }
            let since = *self.zero_since[k].get_or_insert(now);
            if !self.reported[k] && now.saturating_duration_since(since) >= DEAD_AFTER {
                self.reported[k] = true;
                dead.push(k);
            }
        }
        dead
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_motor_at_zero_rpm_while_commanded_is_reported_once_per_episode() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut esc = EscReadings::default();
        let mut check = MotorCheck::new(2);
        let cmds = [(0, 4.0), (5, 4.0)];
        esc.put(0, [5000, 0, 0, 0], t0);
        esc.put(4, [0, 0, 0, 0], t0);
        assert!(check.observe(&cmds, &esc, t0).is_empty(), "not yet");
        esc.put(4, [0, 0, 0, 0], t0 + ms(200));
        assert!(check.observe(&cmds, &esc, t0 + ms(200)).is_empty());
        esc.put(0, [5000, 0, 0, 0], t0 + ms(300));
        esc.put(4, [0, 0, 0, 0], t0 + ms(300));
        assert_eq!(check.observe(&cmds, &esc, t0 + ms(300)), [1]);
        assert!(check.observe(&cmds, &esc, t0 + ms(400)).is_empty(), "once");
        // Spinning again, then dead again: a new episode.
        esc.put(4, [0, 4000, 0, 0], t0 + ms(500));
        assert!(check.observe(&cmds, &esc, t0 + ms(500)).is_empty());
        esc.put(4, [0, 0, 0, 0], t0 + ms(600));
        check.observe(&cmds, &esc, t0 + ms(600));
        esc.put(4, [0, 0, 0, 0], t0 + ms(900));
        assert_eq!(check.observe(&cmds, &esc, t0 + ms(900)), [1]);
    }

    #[test]
    fn no_report_without_a_command_or_a_fresh_reading() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut esc = EscReadings::default();
        let mut check = MotorCheck::new(1);
        esc.put(0, [0; 4], t0);
        // Commanded 0 N (disarmed, or failed by the daemon itself): 0 rpm is expected.
        check.observe(&[(0, 0.0)], &esc, t0);
        assert!(check.observe(&[(0, 0.0)], &esc, t0 + ms(400)).is_empty());
        // Commanded, but the reading is stale: no evidence.
        check.observe(&[(0, 4.0)], &esc, t0 + ms(600));
        assert!(check.observe(&[(0, 4.0)], &esc, t0 + ms(1000)).is_empty());
        assert_eq!(esc.fresh(9, t0), None, "a channel no ESC reported");
    }
}
