//! The failsafe rules (docs/safety.md): which input went missing, how long the daemon
//! holds on, and what it does then. Pure: the core feeds it one observation per flying
//! tick, with the tick's time in microseconds (simulated time in lockstep), and the
//! rules it detects elsewhere (heartbeat silences, a lost quadrant) as triggers.
//!
//! | rule              | detected when                                   | hold                      | then            |
//! |-------------------|-------------------------------------------------|---------------------------|-----------------|
//! | `mocap_stale`     | no mocap pose younger than `max_input_age`       | PX4's estimate, `mocap_hold` | `mocap_action` |
//! | `pose_lost`       | no current pose at all (mocap nor PX4 estimate)  | last good error, `pose_hold` | cut            |
//! | `gcs_link`        | ground-station heartbeat silent `gcs_timeout`    | (the timeout)             | `gcs_action`    |
//! | `quadrant_failed` | every robot of a quadrant failed                 | none                      | `quadrant_action` |
//! | `px4_heartbeat`   | PX4 heartbeat silent `px4_timeout`               | (the timeout)             | cut             |
//! | `attitude`        | roll or pitch beyond `max_tilt_deg`              | none                      | cut             |
//! | `stop_signal`     | a stop request (SIGTERM/SIGINT) while flying     | none                      | descend         |
//! | `land`            | MAV_CMD_NAV_LAND from the ground station         | none                      | descend         |
//!
//! A controlled descent, once started, lasts until the payload is down (then cut), the
//! descent has taken 10 s longer than its height needs (then cut), or a cut rule fires.

use std::time::{Duration, Instant};

use control::Reference;
use team::{FailsafeAction, FailsafeConfig};

/// Extra time a descent may take beyond height / rate before the motors are cut [s].
pub const DESCENT_GRACE_S: f64 = 10.0;
/// The descent reference stops this far below the ground, pressing the team onto it [m].
pub const DESCENT_OVERSHOOT_M: f64 = 0.1;
/// Landed: within `land_height` of the ground and slower than this vertically [m/s] ...
pub const LANDED_SPEED: f64 = 0.1;
/// ... for this long [s].
pub const LANDED_TIME_S: f64 = 0.3;

/// A failsafe rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    MocapStale,
    PoseLost,
    GcsLink,
    QuadrantFailed,
    Px4Heartbeat,
    Attitude,
    /// A stop request (SIGTERM, SIGINT) while flying: land, then stop.
    StopSignal,
    /// The operator's landing (MAV_CMD_NAV_LAND): the same descent, then disarm. Not a
    /// fault: its descent is not critical.
    Land,
}

impl Rule {
    pub fn name(self) -> &'static str {
        match self {
            Rule::MocapStale => "mocap_stale",
            Rule::PoseLost => "pose_lost",
            Rule::GcsLink => "gcs_link",
            Rule::QuadrantFailed => "quadrant_failed",
            Rule::Px4Heartbeat => "px4_heartbeat",
            Rule::Attitude => "attitude",
            Rule::StopSignal => "stop_signal",
            Rule::Land => "land",
        }
    }
}

/// What a failsafe rule did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Flying on a fallback (PX4's estimate, the last error) for the rule's hold time.
    Hold,
    /// The input is back before the hold ran out.
    Recovered,
    /// The controlled descent started.
    Descend,
    /// Motors off.
    Cut,
    /// The rule fired and is configured to fly on.
    Continue,
    /// The descent touched down: motors off.
    Landed,
}

impl Action {
    pub fn name(self) -> &'static str {
        match self {
            Action::Hold => "hold",
            Action::Recovered => "recovered",
            Action::Descend => "descend",
            Action::Cut => "cut",
            Action::Continue => "continue",
            Action::Landed => "landed",
        }
    }
}

/// What the failsafe did, for the log, the STATUSTEXT and the flight report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FailsafeEvent {
    /// Daemon time of the event [s] (simulated time in lockstep).
    pub time_s: f64,
    pub rule: Rule,
    pub action: Action,
    pub text: String,
}

impl FailsafeEvent {
    /// Actions that end or change the flight are critical (but for the operator's own
    /// landing descent); holds and recoveries warnings.
    pub fn critical(&self) -> bool {
        match self.action {
            Action::Cut => true,
            Action::Descend => self.rule != Rule::Land,
            _ => false,
        }
    }
}

/// One flying tick's pose, as far as the failsafe needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseObservation {
    /// The pose came from the mocap (not from PX4's estimate).
    pub from_mocap: bool,
    /// Height of the body reference point [m] (paper frame, z up).
    pub z: f64,
    /// Vertical velocity [m/s].
    pub vz: f64,
    /// The larger of |roll| and |pitch| [rad].
    pub tilt: f64,
}

/// How to fly this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Fly on this tick's measurement against this reference.
    Fly(Reference),
    /// No current pose: fly on the last good error.
    HoldLastError,
    /// Stop the motors now.
    Cut(Rule),
}

/// The state shown to operators (heartbeat MAV_STATE and `scratchteam status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    Normal,
    /// A rule is holding (on PX4's estimate or the last error).
    Holding,
    Descending,
}

impl State {
    pub fn name(self) -> &'static str {
        match self {
            State::Normal => "normal",
            State::Holding => "holding",
            State::Descending => "descending",
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Descent {
    rule: Rule,
    started_us: u64,
    from: Reference,
    low_since_us: Option<u64>,
}

/// The failsafe state machine of one flight (reset at each arming).
#[derive(Debug, Clone)]
pub struct Failsafe {
    cfg: FailsafeConfig,
    mocap_stale_since: Option<u64>,
    /// `mocap_action` already taken in this mocap outage.
    mocap_acted: bool,
    pose_lost_since: Option<u64>,
    descent: Option<Descent>,
    pending: Vec<Rule>,
    /// Rules reported as `continue` (once per flight).
    continued: Vec<Rule>,
    events: Vec<FailsafeEvent>,
    /// Index of the first event not yet taken by [`Failsafe::take_new`].
    reported: usize,
    /// The largest tick time seen [us]: the failsafe's clock never runs backwards (a
    /// reordered HIGHRES_IMU in lockstep carries an older stamp).
    now_us: u64,
}

fn secs(us: u64) -> f64 {
    us as f64 * 1e-6
}

fn us(s: f64) -> u64 {
    (s * 1e6).round() as u64
}

impl Failsafe {
    pub fn new(cfg: FailsafeConfig) -> Self {
        Self {
            cfg,
            mocap_stale_since: None,
            mocap_acted: false,
            pose_lost_since: None,
            descent: None,
            pending: Vec::new(),
            continued: Vec::new(),
            events: Vec::new(),
            reported: 0,
            now_us: 0,
        }
    }

    pub fn config(&self) -> &FailsafeConfig {
        &self.cfg
    }

    /// A new flight: forget the last one's holds and descent (not its events).
    pub fn arm(&mut self) {
        self.mocap_stale_since = None;
        self.mocap_acted = false;
        self.pose_lost_since = None;
        self.descent = None;
        self.pending.clear();
        self.continued.clear();
    }

    pub fn state(&self) -> State {
        if self.descent.is_some() {
            State::Descending
        } else if self.mocap_stale_since.is_some() || self.pose_lost_since.is_some() {
            State::Holding
        } else {
            State::Normal
        }
    }

    /// The rule whose descent is flying, if any.
    pub fn descent_rule(&self) -> Option<Rule> {
        self.descent.map(|d| d.rule)
    }

    /// A rule detected outside the tick (heartbeat silence, a lost quadrant): acted on
    /// at the next tick.
    pub fn trigger(&mut self, rule: Rule) {
        if !self.pending.contains(&rule) {
            self.pending.push(rule);
        }
    }

    /// Record a cut the core made itself outside a tick (PX4 heartbeat loss), at the time
    /// of the last tick.
    pub fn record_cut(&mut self, rule: Rule, text: String) {
        self.push(self.now_us, rule, Action::Cut, text);
    }

    /// Events since the last call (for the log and STATUSTEXT).
    pub fn take_new(&mut self) -> &[FailsafeEvent] {
        let new = &self.events[self.reported..];
        self.reported = self.events.len();
        new
    }

    /// Every event of the run, in order.
    pub fn events(&self) -> &[FailsafeEvent] {
        &self.events
    }

    fn push(&mut self, now_us: u64, rule: Rule, action: Action, text: String) {
        self.events.push(FailsafeEvent {
            time_s: secs(now_us),
            rule,
            action,
            text,
        });
    }

    /// One flying tick at `now_us` with this tick's pose (`None`: no current pose) and
    /// the operator's reference.
    pub fn tick(
        &mut self,
        now_us: u64,
        pose: Option<PoseObservation>,
        reference: Reference,
    ) -> Verdict {
        self.now_us = self.now_us.max(now_us);
        let now_us = self.now_us;
        let c = self.cfg;
        // Mocap outage: counts from the first tick without a current mocap pose.
        if pose.is_some_and(|p| p.from_mocap) {
            if let Some(since) = self.mocap_stale_since.take() {
                let text = format!(
                    "mocap back after {:.2} s",
                    secs(now_us.saturating_sub(since))
                );
                self.push(now_us, Rule::MocapStale, Action::Recovered, text);
            }
            self.mocap_acted = false;
        } else if self.mocap_stale_since.is_none() {
            self.mocap_stale_since = Some(now_us);
            let text = format!(
                "mocap stale (> {:.2} s): flying on PX4's estimate for up to {:.2} s, then {}",
                c.max_input_age,
                c.mocap_hold,
                c.mocap_action.name()
            );
            self.push(now_us, Rule::MocapStale, Action::Hold, text);
        }

        let Some(p) = pose else {
            let since = match self.pose_lost_since {
                Some(s) => s,
                None => {
                    self.pose_lost_since = Some(now_us);
                    let text = format!(
                        "no current pose (mocap nor PX4 estimate): holding the last error for {:.2} s, then cut",
                        c.pose_hold
                    );
                    self.push(now_us, Rule::PoseLost, Action::Hold, text);
                    now_us
                }
            };
            if now_us.saturating_sub(since) >= us(c.pose_hold) {
                let text = format!(
                    "no current pose for {:.2} s: motors off",
                    secs(now_us.saturating_sub(since))
                );
                self.push(now_us, Rule::PoseLost, Action::Cut, text);
                return Verdict::Cut(Rule::PoseLost);
            }
            return Verdict::HoldLastError;
        };
        if let Some(since) = self.pose_lost_since.take() {
            let text = format!(
                "pose back after {:.2} s",
                secs(now_us.saturating_sub(since))
            );
            self.push(now_us, Rule::PoseLost, Action::Recovered, text);
        }
        if p.tilt.to_degrees() > c.max_tilt_deg {
            let text = format!(
                "tilt {:.0} deg beyond {:.0} deg: motors off",
                p.tilt.to_degrees(),
                c.max_tilt_deg
            );
            self.push(now_us, Rule::Attitude, Action::Cut, text);
            return Verdict::Cut(Rule::Attitude);
        }

        if let Some(since) = self.mocap_stale_since
            && !self.mocap_acted
            && now_us.saturating_sub(since) >= us(c.mocap_hold)
        {
            self.mocap_acted = true;
            self.trigger(Rule::MocapStale);
        }
        for rule in std::mem::take(&mut self.pending) {
            let action = match rule {
                Rule::MocapStale => c.mocap_action,
                Rule::GcsLink => c.gcs_action,
                Rule::QuadrantFailed => c.quadrant_action,
                Rule::PoseLost | Rule::Px4Heartbeat | Rule::Attitude => FailsafeAction::Cut,
                Rule::StopSignal | Rule::Land => FailsafeAction::Descend,
            };
            if let Some(v) = self.act(now_us, rule, action, reference) {
                return v;
            }
        }
        self.fly_descent(now_us, p, reference)
    }

    fn act(
        &mut self,
        now_us: u64,
        rule: Rule,
        action: FailsafeAction,
        reference: Reference,
    ) -> Option<Verdict> {
        match action {
            FailsafeAction::Cut => {
                self.push(now_us, rule, Action::Cut, "motors off".to_string());
                Some(Verdict::Cut(rule))
            }
            FailsafeAction::Continue => {
                if !self.continued.contains(&rule) {
                    self.continued.push(rule);
                    let text = "continuing (configured)".to_string();
                    self.push(now_us, rule, Action::Continue, text);
                }
                None
            }
            FailsafeAction::Descend => {
                if self.descent.is_none() {
                    self.descent = Some(Descent {
                        rule,
                        started_us: now_us,
                        from: reference,
                        low_since_us: None,
                    });
                    let text = format!(
                        "controlled descent at {:.2} m/s from z {:.2} m",
                        self.cfg.descent_rate, reference.position.z
                    );
                    self.push(now_us, rule, Action::Descend, text);
                }
                None
            }
        }
    }

    /// The descent reference, the land detector and the descent timeout; the operator's
    /// reference when not descending.
    fn fly_descent(&mut self, now_us: u64, p: PoseObservation, reference: Reference) -> Verdict {
        let Some(d) = &mut self.descent else {
            return Verdict::Fly(reference);
        };
        let c = &self.cfg;
        let t = secs(now_us.saturating_sub(d.started_us));
        let floor = c.ground_z - DESCENT_OVERSHOOT_M;
        let mut r = d.from;
        r.position.z = (d.from.position.z - c.descent_rate * t).max(floor);
        let low = p.z <= c.ground_z + c.land_height && p.vz.abs() <= LANDED_SPEED;
        if !low {
            d.low_since_us = None;
        }
        let low_since = if low {
            *d.low_since_us.get_or_insert(now_us)
        } else {
            now_us
        };
        let rule = d.rule;
        let allowed = (d.from.position.z - c.ground_z).max(0.0) / c.descent_rate + DESCENT_GRACE_S;
        if low && now_us.saturating_sub(low_since) >= us(LANDED_TIME_S) {
            let text = format!("landed at z {:.2} m after {t:.1} s: motors off", p.z);
            self.push(now_us, rule, Action::Landed, text);
            return Verdict::Cut(rule);
        }
        if t > allowed {
            let text = format!(
                "descent not down after {t:.1} s (z {:.2} m): motors off",
                p.z
            );
            self.push(now_us, rule, Action::Cut, text);
            return Verdict::Cut(rule);
        }
        Verdict::Fly(r)
    }
}

/// How long PX4 must keep saying "disarmed", with no "armed" in between, before the core
/// believes it (docs/security.md, docs/safety.md): longer than two of PX4's 1 Hz
/// heartbeat periods, so that genuine heartbeats fall inside it, and any "armed" among
/// them starts it over. A burst of forged "disarmed" reports, however fast, cannot
/// outlast PX4's own next "armed". The same for every source of PX4's armed state
/// (MAVLink heartbeats, signed or not, and DDS vehicle_status): PX4 has stopped its motors
/// itself by the time the core follows.
pub const DISARM_CONFIRM: Duration = Duration::from_millis(2500);
/// ... and over at least this many reports.
pub const DISARM_REPORTS: u32 = 3;

/// The armed flag of PX4's reports as the decision core may act on it: "disarmed" after
/// "armed" is held back (the report goes on as armed) until PX4 has said so for
/// [`DISARM_CONFIRM`] over [`DISARM_REPORTS`] reports without an "armed" between.
#[derive(Debug, Clone, Copy, Default)]
pub struct DisarmConfirm {
    /// What the core was last told.
    armed: bool,
    /// The first unconfirmed "disarmed" since the last "armed", and the reports since.
    disarmed_since: Option<(Instant, u32)>,
}

/// What [`DisarmConfirm::judge`] made of one report of PX4's armed state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Armed {
    /// Pass the report's flag on.
    AsReported(bool),
    /// A "disarmed" not yet confirmed: pass it on as armed.
    Held,
}

impl DisarmConfirm {
    pub fn judge(&mut self, armed: bool, now: Instant) -> Armed {
        if armed || !self.armed {
            self.armed = armed;
            self.disarmed_since = None;
            return Armed::AsReported(armed);
        }
        let (since, reports) = self.disarmed_since.get_or_insert((now, 0));
        *reports += 1;
        if now.saturating_duration_since(*since) >= DISARM_CONFIRM && *reports >= DISARM_REPORTS {
            self.armed = false;
            self.disarmed_since = None;
            Armed::AsReported(false)
        } else {
            Armed::Held
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    const TICK: u64 = 5_000;

    fn reference(z: f64) -> Reference {
        Reference {
            position: Vector3::new(1.0, 2.0, z),
            yaw: 0.3,
        }
    }

    fn at(z: f64, from_mocap: bool) -> Option<PoseObservation> {
        Some(PoseObservation {
            from_mocap,
            z,
            vz: 0.0,
            tilt: 0.1,
        })
    }

    #[test]
    fn tilt_beyond_the_limit_cuts_at_once() {
        let mut f = Failsafe::new(cfg());
        let r = reference(2.0);
        let tilted = |deg: f64| {
            Some(PoseObservation {
                tilt: deg.to_radians(),
                ..at(2.0, true).unwrap()
            })
        };
        assert_eq!(f.tick(0, tilted(59.0), r), Verdict::Fly(r));
        assert_eq!(f.tick(TICK, tilted(61.0), r), Verdict::Cut(Rule::Attitude));
        assert!(f.events()[0].text.starts_with("tilt 61 deg beyond 60 deg"));
    }

    fn cfg() -> FailsafeConfig {
        FailsafeConfig::default()
    }

    #[test]
    fn mocap_outage_shorter_than_the_hold_recovers() {
        let mut f = Failsafe::new(cfg());
        let r = reference(2.0);
        assert_eq!(f.tick(0, at(2.0, true), r), Verdict::Fly(r));
        for k in 1..=80 {
            // 0.4 s on PX4's estimate
            assert_eq!(f.tick(k * TICK, at(2.0, false), r), Verdict::Fly(r));
        }
        assert_eq!(f.state(), State::Holding);
        assert_eq!(f.tick(81 * TICK, at(2.0, true), r), Verdict::Fly(r));
        assert_eq!(f.state(), State::Normal);
        let actions: Vec<_> = f.events().iter().map(|e| e.action).collect();
        assert_eq!(actions, [Action::Hold, Action::Recovered]);
    }

    #[test]
    fn mocap_outage_descends_after_the_hold_then_lands() {
        let mut f = Failsafe::new(cfg());
        let r = reference(2.0);
        f.tick(0, at(2.0, true), r);
        let mut k = 1;
        // Stale from tick 1: the descent starts exactly mocap_hold later.
        while f.state() != State::Descending {
            f.tick(k * TICK, at(2.0, false), r);
            k += 1;
        }
        let e = f.events().last().unwrap();
        assert_eq!((e.rule, e.action), (Rule::MocapStale, Action::Descend));
        assert!(
            (e.time_s - (TICK as f64 * 1e-6 + 0.5)).abs() < 1e-9,
            "{}",
            e.time_s
        );
        // One second later the reference is 0.4 m lower; x, y, yaw unchanged.
        let t0 = k * TICK;
        let Verdict::Fly(d) = f.tick(t0 + 1_000_000, at(1.6, false), r) else {
            panic!()
        };
        assert!((d.position.z - (2.0 - 0.4 * (1.0 + TICK as f64 * 1e-6))).abs() < 1e-9);
        assert_eq!((d.position.x, d.position.y, d.yaw), (1.0, 2.0, 0.3));
        // On the ground, still: cut after LANDED_TIME_S.
        let mut now = t0 + 6_000_000;
        let Verdict::Fly(d) = f.tick(now, at(0.01, false), r) else {
            panic!()
        };
        assert_eq!(d.position.z, -DESCENT_OVERSHOOT_M);
        let mut verdict = Verdict::Fly(d);
        while matches!(verdict, Verdict::Fly(_)) {
            now += TICK;
            verdict = f.tick(now, at(0.01, false), r);
        }
        assert_eq!(verdict, Verdict::Cut(Rule::MocapStale));
        let e = f.events().last().unwrap();
        assert_eq!(e.action, Action::Landed);
    }

    #[test]
    fn pose_loss_holds_then_cuts_and_recovers_if_short() {
        let mut f = Failsafe::new(cfg());
        let r = reference(2.0);
        f.tick(0, at(2.0, true), r);
        for k in 1..100 {
            assert_eq!(
                f.tick(k * TICK, None, r),
                Verdict::HoldLastError,
                "tick {k}"
            );
        }
        assert_eq!(f.tick(101 * TICK, None, r), Verdict::Cut(Rule::PoseLost));
        let mut g = Failsafe::new(cfg());
        g.tick(0, at(2.0, true), r);
        g.tick(TICK, None, r);
        assert_eq!(g.tick(2 * TICK, at(2.0, true), r), Verdict::Fly(r));
        let actions: Vec<_> = g.events().iter().map(|e| (e.rule, e.action)).collect();
        assert!(
            actions.contains(&(Rule::PoseLost, Action::Recovered)),
            "{actions:?}"
        );
        assert!(
            actions.contains(&(Rule::MocapStale, Action::Recovered)),
            "{actions:?}"
        );
    }

    #[test]
    fn triggers_take_their_configured_action_at_the_next_tick() {
        let mut f = Failsafe::new(FailsafeConfig {
            gcs_action: FailsafeAction::Continue,
            ..cfg()
        });
        let r = reference(2.0);
        f.trigger(Rule::GcsLink);
        assert_eq!(f.tick(0, at(2.0, true), r), Verdict::Fly(r));
        f.trigger(Rule::GcsLink);
        f.tick(TICK, at(2.0, true), r);
        assert_eq!(f.events().len(), 1, "continue is reported once");
        f.trigger(Rule::QuadrantFailed);
        assert_eq!(
            f.tick(2 * TICK, at(2.0, true), r),
            Verdict::Cut(Rule::QuadrantFailed)
        );
    }

    #[test]
    fn a_descent_that_never_lands_is_cut() {
        let mut f = Failsafe::new(FailsafeConfig {
            quadrant_action: FailsafeAction::Descend,
            ..cfg()
        });
        let r = reference(2.0);
        f.trigger(Rule::QuadrantFailed);
        f.tick(0, at(2.0, true), r);
        let limit = 2.0 / 0.4 + DESCENT_GRACE_S;
        assert!(matches!(
            f.tick(us(limit - 0.01), at(1.0, true), r),
            Verdict::Fly(_)
        ));
        assert_eq!(
            f.tick(us(limit + 0.01), at(1.0, true), r),
            Verdict::Cut(Rule::QuadrantFailed)
        );
    }

    #[test]
    fn a_burst_of_disarmed_reports_between_two_armed_ones_is_not_believed() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let mut d = DisarmConfirm::default();
        assert_eq!(
            d.judge(false, at(0)),
            Armed::AsReported(false),
            "pre-flight"
        );
        assert_eq!(d.judge(true, at(100)), Armed::AsReported(true));
        // 20 Hz of forged "disarmed" for 10 s, PX4's own "armed" every second.
        for k in 1..200u64 {
            let t = 100 + k * 50;
            let armed = k % 20 == 0;
            let expect = if armed {
                Armed::AsReported(true)
            } else {
                Armed::Held
            };
            assert_eq!(d.judge(armed, at(t)), expect, "at {t} ms");
        }
        assert_eq!(d.judge(true, at(10_100)), Armed::AsReported(true));
        // PX4's own disarm: its heartbeats say so for DISARM_CONFIRM.
        for k in 0..3u64 {
            assert_eq!(d.judge(false, at(11_000 + k * 1_000)), Armed::Held);
        }
        assert_eq!(d.judge(false, at(13_500)), Armed::AsReported(false));
        assert_eq!(d.judge(false, at(14_500)), Armed::AsReported(false));
    }
}
