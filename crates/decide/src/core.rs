//! The decision core: the one place that decides. A sans-IO state machine:
//! [`Core::handle`] takes one [`Input`] (a tick with the latest sensor values, PX4's
//! heartbeat or ACK, a ground-station command or reference, a stop request, the
//! housekeeping beat) and the instant it is handled at, and returns what to do as
//! [`Output`] values: messages for a link, STATUSTEXT, the tick's snapshot for the robot
//! tasks and the writer, requests to a robot task, log records. It never awaits, sends or
//! reads a clock; the shell (`shell.rs`) does, in the order given.
//!
//! Everything that changes state arrives in order through the shell's one loop (in
//! link-clock mode the ticks too, so PX4's ARM ACK is always handled before the next
//! step's tick). The offboard/arm handshake and the disarm retries are `handshake.rs`, the
//! failsafe rules `failsafe.rs`.
//!
//! Stop requests ([`StopRequest`], docs/safety.md): `Land` while flying starts the
//! failsafe's controlled descent (rule `stop_signal`); the core stops once the motors are
//! off (touchdown, a cut rule, a disarm), cutting them `stop_descent_max` after the request
//! at the latest. `Now`, or a second request, cuts at once. Not flying, it stops at once.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use control::{BroadcastError, Reference};
use link::{
    Addressed, Command, CommandAck, CommandResult, DecodeError, Endpoint, Heartbeat, ReferenceCmd,
    Severity, encode, mav::MavMessage,
};

use crate::failsafe::{
    Armed, DISARM_CONFIRM, DisarmConfirm, Failsafe, FailsafeEvent, PoseObservation, Rule, State,
    Verdict,
};
use crate::handshake::{Disarm, Handshake};
use crate::metrics::Metrics;
use crate::options::{Clock, HandshakeOptions};
use crate::rate_limit::RateLimited;
use crate::recorder_fault::RecorderFault;
use crate::snapshot::{RobotCmd, Snapshot};
use crate::state::{Estimator, Freshness, Latest, PositionSource};
use crate::tick::Tick;

/// After arming, a PX4 heartbeat saying "disarmed" is believed only after this long
/// (heartbeats are 1 Hz and may predate the ARM).
pub const ARM_HEARTBEAT_GRACE: Duration = Duration::from_millis(1500);
/// The daemon's own heartbeat period.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);
/// A valid command or reference is logged (INFO) at most once per cause in this long;
/// the next line says how many were not (a flood of valid commands is not a flood of log
/// lines). Every command is still counted and answered.
pub const COMMAND_LOG_INTERVAL: Duration = Duration::from_secs(1);
/// A link's "peer moved" alert goes out at most once in this long, with the count of the
/// moves since (a sender flipping the peer twice a second is not two critical messages a
/// second to every ground station).
pub const PEER_ALERT_INTERVAL: Duration = Duration::from_secs(10);

/// What an INFO line about a ground-station input is about, for its rate limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LogCause {
    /// COMMAND_LONG of this MAV_CMD.
    Command(u16),
    /// SET_POSITION_TARGET_LOCAL_NED.
    Reference,
    /// SET_POSITION_TARGET_LOCAL_NED ignored in HOLD.
    HeldReference,
}

/// One [`RateLimited`] per [`LogCause`].
struct CauseLimits(BTreeMap<LogCause, RateLimited>);

impl CauseLimits {
    /// `Some(lines suppressed since the last one)` when a line about `cause` is due.
    fn due(&mut self, cause: LogCause, now: Instant) -> Option<u64> {
        self.0
            .entry(cause)
            .or_insert_with(|| RateLimited::new(COMMAND_LOG_INTERVAL))
            .due(now)
    }
}

/// " (+k suppressed)" after a rate-limited line, nothing for k = 0.
fn suppressed(k: u64) -> String {
    if k == 0 {
        String::new()
    } else {
        format!(" (+{k} suppressed)")
    }
}

/// One thing for the core to decide on.
#[derive(Debug, Clone)]
pub enum Input<'a> {
    /// A control tick, with the latest sensor values at the moment it is handled.
    Tick {
        tick: Tick,
        latest: &'a Latest,
    },
    Px4Heartbeat {
        link: usize,
        hb: Heartbeat,
    },
    Reference(Addressed<ReferenceCmd>),
    Command {
        link: usize,
        cmd: Addressed<Command>,
    },
    Ack(Addressed<CommandAck>),
    /// A HEARTBEAT of a ground station from an allowed system.
    GcsHeartbeat {
        system: u8,
    },
    /// The reply peer of `link` moved to `to` (`moves` in all since the link opened): where
    /// the motor stream or the ACKs go changed.
    PeerMoved {
        link: usize,
        to: std::net::SocketAddr,
        moves: u64,
    },
    /// A message failed `link::decode` on `link` (`suppressed` more since the last one).
    Malformed {
        link: usize,
        from: Endpoint,
        error: DecodeError,
        suppressed: u64,
    },
    /// A flight record (tlog, controller CSV) failed to write or dropped records.
    RecorderFault(RecorderFault),
    /// The periodic beat (every 20 ms): own heartbeat, timeouts, retries, the stats line.
    Housekeeping,
    /// A stop request (SIGTERM, SIGINT).
    Stop(StopRequest),
    /// Every input is gone (the links' tasks or the tick source ended): stop now.
    InputsClosed,
}

/// A request to stop the daemon (`fly`'s stop channel; the CLI sends `Land` for the first
/// SIGTERM/SIGINT and `Now` for the next).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopRequest {
    /// Flying: the controlled descent, then stop at touchdown (or after the maximum, cut).
    /// Not flying: stop at once. A second `Land` acts as `Now`.
    Land,
    /// Stop at once: the motors are cut if flying.
    Now,
}

/// Level of a log record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warn,
    Error,
}

/// One thing for the shell to do.
#[derive(Debug, Clone)]
pub enum Output {
    /// This message on this link.
    Send {
        link: usize,
        msg: Box<MavMessage>,
    },
    /// The daemon's heartbeat: `onboard` (MAV_TYPE_ONBOARD_CONTROLLER) on PX4's link, or
    /// on every link while PX4 is unheard, `vehicle` (the team as one PX4 vehicle, its
    /// mode) on every other link: a ground station sees one vehicle, and PX4 does not
    /// hear a second autopilot of its own system.
    Heartbeat {
        px4_link: Option<usize>,
        onboard: Box<MavMessage>,
        vehicle: Box<MavMessage>,
    },
    /// COMMAND_LONG to PX4.
    Px4Command {
        link: usize,
        to: Endpoint,
        command: Command,
    },
    /// COMMAND_ACK to a ground station.
    Ack {
        link: usize,
        to: Endpoint,
        command: u16,
        result: CommandResult,
    },
    /// STATUSTEXT on every link.
    Status {
        severity: Severity,
        text: String,
    },
    /// A critical event (motors off, a failsafe descent or cut): STATUSTEXT to every
    /// authenticated ground station heard recently, not only a link's current peer.
    Alert {
        severity: Severity,
        text: String,
    },
    /// The tick's snapshot for the robot tasks and the writer; `last` closes the channel.
    Snapshot(Arc<Snapshot>),
    /// A request to the robot task of this hosted index, applied before its next tick.
    Robot {
        robot: usize,
        cmd: RobotCmd,
    },
    Log {
        level: Level,
        text: String,
    },
    /// The periodic self-measurement line (metrics window) is due.
    LogStats,
}

#[derive(Debug, Clone, Copy)]
struct Px4 {
    endpoint: Endpoint,
    link: usize,
    last_heard: Instant,
    lost: bool,
}

pub struct CoreConfig {
    pub clock: Clock,
    pub metrics: Arc<Mutex<Metrics>>,
    pub team_ids: Vec<u32>,
    pub hosted_ids: Vec<u32>,
    /// 0-based quadrant of every robot of the team, by id (the quadrant-loss rule).
    pub quadrants: Vec<(u32, usize)>,
    pub estimator: Estimator,
    pub freshness: Freshness,
    pub failsafe: Failsafe,
    pub handshake: HandshakeOptions,
    pub stats_interval: Duration,
    /// How long a stop request may fly the descent before the motors are cut.
    pub stop_descent_max: Duration,
}

/// A ground station whose heartbeat the link-loss rule watches.
#[derive(Debug, Clone, Copy)]
struct Gcs {
    system: u8,
    last_heard: Instant,
    lost: bool,
}

pub struct Core {
    c: CoreConfig,
    out: Vec<Output>,
    failed: u64,
    reference: Option<Reference>,
    last_error: Option<BroadcastError>,
    last_yaw: Option<f64>,
    pose_ok: bool,
    px4: Option<Px4>,
    gcs: Option<Gcs>,
    /// Failed robots of the whole team (injections for robots of other daemons too).
    team_failed: BTreeSet<u32>,
    flying: bool,
    /// A flying snapshot went out since the last arming (lockstep: the shim's first step
    /// after arming repeats the frozen stamp 0 and must be answered once).
    stepped_since_arm: bool,
    armed_at: Option<Instant>,
    handshake: Option<Handshake>,
    disarm: Option<Disarm>,
    px4_armed_by_us: bool,
    /// Since when PX4 gets the motor stream (its offboard signal); `None` while idle.
    stream_since: Option<Instant>,
    /// The last snapshot was flying: the next one still goes to PX4 (its zeros).
    zeros_owed: bool,
    last_tick: Option<Tick>,
    last_heartbeat: Option<Instant>,
    last_stats: Instant,
    /// When the first stop request arrived.
    stop_requested: Option<Instant>,
    /// The last snapshot went out: the shell ends its loop.
    finished: bool,
    /// Rate limits of the INFO lines about valid commands and references.
    command_logs: CauseLimits,
    /// A take-off in progress (MAV_CMD_NAV_TAKEOFF).
    climb: Option<profiles::Climb>,
    /// HOLD (DO_SET_MODE AUTO/LOITER): the team holds where it was; references are
    /// ignored until OFFBOARD, as PX4 ignores setpoints outside offboard.
    hold: bool,
    /// The last pose as a reference (position, yaw): where HOLD holds.
    last_pose: Option<Reference>,
    /// Height of the last pose [m] (paper frame): airborne or on the floor.
    last_z: Option<f64>,
    /// PX4's "disarmed" as the core may believe it (burst-proof, any backend).
    disarm_confirm: DisarmConfirm,
    /// The log line about a held "disarmed", at most once a second.
    disarm_held_log: RateLimited,
    /// Per link, the rate limit of its "peer moved" alert.
    peer_alerts: BTreeMap<usize, RateLimited>,
}

fn lock(m: &Mutex<Metrics>) -> std::sync::MutexGuard<'_, Metrics> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn ids(v: &[u32]) -> String {
    v.iter().map(u32::to_string).collect::<Vec<_>>().join(",")
}

impl Core {
    pub fn new(c: CoreConfig, now: Instant) -> Self {
        Self {
            c,
            out: Vec::new(),
            failed: 0,
            reference: None,
            last_error: None,
            last_yaw: None,
            pose_ok: false,
            px4: None,
            gcs: None,
            team_failed: BTreeSet::new(),
            flying: false,
            stepped_since_arm: false,
            armed_at: None,
            handshake: None,
            disarm: None,
            px4_armed_by_us: false,
            stream_since: None,
            zeros_owed: false,
            last_tick: None,
            last_heartbeat: None,
            last_stats: now,
            stop_requested: None,
            finished: false,
            command_logs: CauseLimits(BTreeMap::new()),
            climb: None,
            hold: false,
            last_pose: None,
            last_z: None,
            disarm_confirm: DisarmConfirm::default(),
            disarm_held_log: RateLimited::new(COMMAND_LOG_INTERVAL),
            peer_alerts: BTreeMap::new(),
        }
    }

    /// Decide on `input`, handled at `now`; what to do, in order.
    pub fn handle(&mut self, input: Input<'_>, now: Instant) -> Vec<Output> {
        if !self.finished {
            match input {
                Input::Tick { tick, latest } => self.on_tick(tick, latest, now),
                Input::Px4Heartbeat { link, hb } => self.on_px4_heartbeat(link, hb, now),
                Input::Reference(r) => self.on_reference(r, now),
                Input::Command { link, cmd } => self.on_command(link, cmd, now),
                Input::Ack(a) => self.on_ack(a, now),
                Input::GcsHeartbeat { system } => self.on_gcs_heartbeat(system, now),
                Input::PeerMoved { link, to, moves } => self.on_peer_moved(link, to, moves, now),
                Input::Malformed {
                    link,
                    from,
                    error,
                    suppressed,
                } => {
                    let more = if suppressed > 0 {
                        format!(" (+{suppressed} more)")
                    } else {
                        String::new()
                    };
                    let text = format!(
                        "input dropped: {error} from {}/{} link {link}{more}",
                        from.system, from.component
                    );
                    self.status(Severity::Warning, text);
                }
                Input::RecorderFault(f) => self.on_recorder_fault(f),
                Input::Housekeeping => self.housekeeping(now),
                Input::Stop(r) => self.on_stop(r, now),
                Input::InputsClosed => self.stop_for_shutdown(now),
            }
            if self.stop_requested.is_some() && !self.flying && !self.finished {
                self.stop_for_shutdown(now);
            }
        }
        std::mem::take(&mut self.out)
    }

    /// The last snapshot went out: nothing more to decide.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Flying: controllers run and PX4 is told "armed".
    #[cfg(test)]
    pub fn flying(&self) -> bool {
        self.flying
    }

    /// Every failsafe event of the run.
    pub fn failsafe_events(&self) -> &[FailsafeEvent] {
        self.c.failsafe.events()
    }

    /// After the writer sent its zeros: disarm PX4 if we armed it, say goodbye.
    pub fn finish(&mut self) -> Vec<Output> {
        if self.px4_armed_by_us {
            if let Some(p) = self.px4 {
                self.send_to_px4(p, Command::ForceDisarm);
            }
            self.px4_armed_by_us = false;
        }
        self.alert(
            Severity::Notice,
            "scratchteam daemon stopped: motors off".into(),
        );
        std::mem::take(&mut self.out)
    }

    // ---- stop requests --------------------------------------------------------------

    fn on_stop(&mut self, request: StopRequest, now: Instant) {
        let first = self.stop_requested.is_none();
        self.stop_requested.get_or_insert(now);
        if !self.flying {
            return; // stopped at the end of `handle`
        }
        if request == StopRequest::Land && first {
            let text = format!(
                "stop requested: controlled descent, motors off at touchdown or after {:.0} s",
                self.c.stop_descent_max.as_secs_f64()
            );
            self.log(Level::Warn, text.clone());
            self.alert(Severity::Critical, text);
            self.c.failsafe.trigger(Rule::StopSignal);
        } else {
            self.log(Level::Error, "stop requested again: motors off now".into());
            self.alert(
                Severity::Critical,
                "stop requested again: motors off now".into(),
            );
            self.stop_for_shutdown(now);
        }
    }

    /// A stop descent that has run `stop_descent_max`: cut.
    fn poll_stop(&mut self, now: Instant) {
        let Some(at) = self.stop_requested else {
            return;
        };
        let max = self.c.stop_descent_max;
        if self.flying && now.saturating_duration_since(at) >= max {
            let text = format!(
                "not down {:.0} s after the stop request: motors off",
                max.as_secs_f64()
            );
            self.c.failsafe.record_cut(Rule::StopSignal, text);
            self.failsafe_cut(Rule::StopSignal, now);
        }
    }

    /// The last snapshot (motors 0, disarmed), the handshake (if any) failed.
    fn stop_for_shutdown(&mut self, now: Instant) {
        let signal = self.offboard_signal();
        if let Some(hs) = self.handshake.take() {
            self.fail_handshake(hs, "the daemon is stopping");
        }
        self.flying = false;
        let tick = self.last_tick.map_or(
            Tick {
                index: 0,
                deadline: now,
                lateness: Duration::ZERO,
                time_us: 0,
                fresh: false,
                by_pose: false,
            },
            |t| Tick {
                deadline: now,
                lateness: Duration::ZERO,
                by_pose: false,
                ..t
            },
        );
        self.out.push(Output::Snapshot(Arc::new(Snapshot {
            tick,
            flying: false,
            error: None,
            reference: self.reference,
            failed: self.failed,
            px4: self.px4.filter(|_| signal).map(|p| (p.link, p.endpoint)),
            built: now,
            last: true,
        })));
        self.finished = true;
    }

    // ---- failsafe -------------------------------------------------------------------

    /// Log and announce what the failsafe did since the last call.
    fn report_failsafe(&mut self) {
        let events: Vec<FailsafeEvent> = self.c.failsafe.take_new().to_vec();
        for e in events {
            let text = if e.rule == Rule::Land {
                format!("landing: {}", e.text)
            } else {
                format!("failsafe {}: {}", e.rule.name(), e.text)
            };
            let logged = format!("{text} (t = {:.3} s)", e.time_s);
            if e.critical() {
                self.log(Level::Error, logged);
                self.alert(Severity::Critical, text);
            } else {
                self.log(Level::Warn, logged);
                self.status(Severity::Warning, text);
            }
        }
    }

    fn on_gcs_heartbeat(&mut self, system: u8, now: Instant) {
        let back = self.gcs.is_some_and(|g| g.lost);
        match &mut self.gcs {
            Some(g) if g.system == system || g.lost => {
                g.system = system;
                g.last_heard = now;
                g.lost = false;
            }
            Some(_) => {}
            None => {
                let text = format!(
                    "ground station {system} heard: link-loss failsafe after {:.1} s of silence",
                    self.c.failsafe.config().gcs_timeout
                );
                self.log(Level::Info, text);
                self.gcs = Some(Gcs {
                    system,
                    last_heard: now,
                    lost: false,
                });
            }
        }
        if back {
            self.status(
                Severity::Notice,
                format!("ground station {system} heartbeat back"),
            );
        }
    }

    /// The quadrant number (1..4) whose robots have all failed, if any.
    fn lost_quadrant(&self) -> Option<usize> {
        (0..4usize)
            .find(|&q| {
                let mut robots = self.c.quadrants.iter().filter(|(_, rq)| *rq == q);
                robots.clone().next().is_some()
                    && robots.all(|(id, _)| self.team_failed.contains(id))
            })
            .map(|q| q + 1)
    }

    // ---- ticks ----------------------------------------------------------------------

    fn on_tick(&mut self, t: Tick, latest: &Latest, now: Instant) {
        {
            let mut m = lock(&self.c.metrics);
            if self.c.clock.real_time() {
                // A pose tick has no deadline to be late for (`Clock::Pose`).
                if !t.by_pose {
                    m.lateness.record_duration(t.lateness);
                }
                m.dispatch
                    .record_duration(now.saturating_duration_since(t.deadline));
                if let Some(last) = self.last_tick
                    && t.index > last.index + 1
                {
                    m.skipped_ticks += t.index - last.index - 1;
                }
            }
        }
        if !t.fresh && self.flying && self.stepped_since_arm {
            return; // lockstep: a repeated stamp is not a new step
        }
        self.last_tick = Some(t);
        self.px4_streams_heard(latest);
        self.poll_stop(now);

        let inputs = self
            .c
            .estimator
            .measure(latest, &self.c.freshness, now, t.time_us);
        let mut error = None;
        let mut reference = self.reference;
        match inputs {
            Some(i) => {
                self.last_yaw = Some(i.yaw);
                let operator = match self.reference {
                    Some(r) => r,
                    None => {
                        let r = Reference {
                            position: i.measurement.position,
                            yaw: i.yaw,
                        };
                        let text = format!(
                            "initial reference: first pose ({:.3}, {:.3}, {:.3}) m, yaw {:.3} rad",
                            r.position.x, r.position.y, r.position.z, r.yaw
                        );
                        self.log(Level::Info, text);
                        self.reference = Some(r);
                        r
                    }
                };
                self.last_z = Some(i.measurement.position.z);
                self.last_pose = Some(Reference {
                    position: i.measurement.position,
                    yaw: i.yaw,
                });
                let operator = self.climb_reference(t.time_us, operator);
                let verdict = if self.flying {
                    let pose = PoseObservation {
                        from_mocap: i.position_source == PositionSource::Mocap,
                        z: i.measurement.position.z,
                        vz: i.measurement.velocity.z,
                        tilt: i.measurement.euler.x.abs().max(i.measurement.euler.y.abs()),
                    };
                    self.c.failsafe.tick(t.time_us, Some(pose), operator)
                } else {
                    Verdict::Fly(operator)
                };
                match verdict {
                    Verdict::Fly(r) => {
                        reference = Some(r);
                        let e = BroadcastError::new(&i.measurement, &r);
                        error = Some(e);
                        self.last_error = error;
                    }
                    Verdict::HoldLastError => error = self.last_error,
                    Verdict::Cut(rule) => self.failsafe_cut(rule, now),
                }
                self.pose_ok = true;
                let mut m = lock(&self.c.metrics);
                m.pose_age
                    .record_duration(now.saturating_duration_since(i.pose_received));
                if let Some(rx) = i.imu_received {
                    m.imu_age.record_duration(now.saturating_duration_since(rx));
                }
                if i.position_source == PositionSource::LocalPosition {
                    m.fallback_ticks += 1;
                }
            }
            None => {
                self.pose_ok = false;
                if self.flying {
                    lock(&self.c.metrics).stale_ticks += 1;
                    // Arming needs a reference, so a flying core has one.
                    let verdict = self
                        .reference
                        .map(|r| self.c.failsafe.tick(t.time_us, None, r));
                    match verdict {
                        Some(Verdict::HoldLastError) => error = self.last_error,
                        Some(Verdict::Cut(rule)) => self.failsafe_cut(rule, now),
                        Some(Verdict::Fly(_)) | None => {
                            self.stop_flying("no pose and no reference", now);
                        }
                    }
                }
            }
        }
        self.report_failsafe();
        let flying = self.flying;
        self.stepped_since_arm |= flying;
        let signal = self.offboard_signal();
        self.zeros_owed = flying;
        let px4 = self.px4.filter(|_| signal).map(|p| (p.link, p.endpoint));
        if px4.is_some() {
            self.stream_since.get_or_insert(now);
        } else {
            self.stream_since = None;
        }
        self.out.push(Output::Snapshot(Arc::new(Snapshot {
            tick: t,
            flying,
            error: if flying { error } else { None },
            reference,
            failed: self.failed,
            px4,
            built: now,
            last: false,
        })));
        let mut m = lock(&self.c.metrics);
        m.ticks += 1;
        if flying {
            m.flying_ticks += 1;
        }
    }

    /// Whether this tick's motor stream goes to PX4. The stream is PX4's offboard signal
    /// (PX4 refuses OFFBOARD, and arming in it, without one), so an idle daemon sends
    /// none: only from an arm request on (the handshake's warm-up), while flying, for the
    /// first snapshot after a flight (its zeros) and until PX4 has taken the disarm. Nobody
    /// else can then put PX4 in offboard behind the daemon's back (docs/daemon.md).
    fn offboard_signal(&self) -> bool {
        self.handshake.is_some() || self.flying || self.zeros_owed || self.disarm.is_some()
    }

    // ---- PX4 ------------------------------------------------------------------------

    /// A link's reply peer moved: a critical alert, at most once per
    /// [`PEER_ALERT_INTERVAL`] per link.
    fn on_peer_moved(&mut self, link: usize, to: std::net::SocketAddr, moves: u64, now: Instant) {
        let due = self
            .peer_alerts
            .entry(link)
            .or_insert_with(|| RateLimited::new(PEER_ALERT_INTERVAL))
            .due(now);
        if let Some(k) = due {
            let text = format!(
                "link {link} peer moved to {to} ({moves} moves){}",
                suppressed(k)
            );
            self.alert(Severity::Critical, text);
        }
    }

    /// PX4's liveness from every one of its streams, not its 1 Hz heartbeat alone: the
    /// newest attitude, IMU or local position stored from it counts as hearing it.
    fn px4_streams_heard(&mut self, latest: &Latest) {
        let Some(p) = &mut self.px4 else { return };
        let heard = [
            latest.imu.map(|s| s.received),
            latest.attitude.map(|s| s.received),
            latest.local.map(|s| s.received),
        ]
        .into_iter()
        .flatten()
        .max();
        if let Some(t) = heard
            && !p.lost
            && t > p.last_heard
        {
            p.last_heard = t;
        }
    }

    fn on_px4_heartbeat(&mut self, link: usize, mut hb: Heartbeat, now: Instant) {
        if self.disarm_confirm.judge(hb.armed, now) == Armed::Held {
            lock(&self.c.metrics).disarms_held += 1;
            if let Some(k) = self.disarm_held_log.due(now) {
                let text = format!(
                    "PX4 says disarmed; not believed before it has for {:.1} s without an armed report{}",
                    DISARM_CONFIRM.as_secs_f64(),
                    suppressed(k)
                );
                self.log(Level::Warn, text);
            }
            hb.armed = true;
        }
        let endpoint = Endpoint::new(hb.system, hb.component);
        let (first, back) = match &mut self.px4 {
            None => {
                self.px4 = Some(Px4 {
                    endpoint,
                    link,
                    last_heard: now,
                    lost: false,
                });
                (true, false)
            }
            Some(p) => {
                let back = p.lost;
                if back {
                    p.link = link;
                    p.lost = false;
                }
                p.last_heard = now;
                (false, back)
            }
        };
        if first || back {
            let text = format!(
                "PX4 {}/{} heard on link {link}{}: requesting its streams",
                hb.system,
                hb.component,
                if back { " again" } else { "" }
            );
            self.log(Level::Info, text);
            if back {
                self.status(Severity::Notice, "PX4 heartbeat back".into());
            }
            let p = self.px4.expect("just set");
            for m in encode::request_streams(p.endpoint, encode::DEFAULT_STREAM_RATE_HZ) {
                self.out.push(Output::Send {
                    link: p.link,
                    msg: Box::new(m),
                });
            }
        }
        if self.flying
            && !hb.armed
            && self
                .armed_at
                .is_some_and(|t| now.saturating_duration_since(t) > ARM_HEARTBEAT_GRACE)
        {
            self.px4_armed_by_us = false;
            self.stop_flying("PX4 reports disarmed", now);
        }
    }

    fn send_to_px4(&mut self, p: Px4, command: Command) {
        self.out.push(Output::Px4Command {
            link: p.link,
            to: p.endpoint,
            command,
        });
    }

    // ---- flight records -------------------------------------------------------------

    /// A record that cannot keep up or cannot write: the operator hears of it in flight.
    /// The flight goes on (a record is not a flight input).
    fn on_recorder_fault(&mut self, f: RecorderFault) {
        lock(&self.c.metrics).recorder_faults += 1;
        let cause = f.first_error.map_or(String::new(), |e| format!(" ({e})"));
        let text = format!(
            "{} {}: {} write errors{cause}, {} records dropped: the record is incomplete",
            f.what, f.path, f.errors, f.dropped
        );
        self.log(Level::Error, format!("{text}; the flight goes on"));
        self.status(Severity::Error, text);
    }

    // ---- housekeeping ---------------------------------------------------------------

    fn housekeeping(&mut self, now: Instant) {
        if self
            .last_heartbeat
            .is_none_or(|t| now.saturating_duration_since(t) >= HEARTBEAT_PERIOD)
        {
            self.last_heartbeat = Some(now);
            // Armed and ACTIVE while flying (CRITICAL in a failsafe's hold or descent; the
            // operator's own landing is not critical), STANDBY on the ground (after a disarm
            // or a motor cut too).
            let landing = self.c.failsafe.descent_rule() == Some(Rule::Land);
            let state = match (self.flying, self.c.failsafe.state()) {
                (true, State::Normal) => link::mav::MavState::MAV_STATE_ACTIVE,
                (true, _) if landing => link::mav::MavState::MAV_STATE_ACTIVE,
                (true, _) => link::mav::MavState::MAV_STATE_CRITICAL,
                (false, _) => link::mav::MavState::MAV_STATE_STANDBY,
            };
            let onboard = encode::heartbeat_onboard_armed(state, self.flying);
            let (main, sub) = self.px4_mode();
            let vehicle = encode::heartbeat_vehicle(
                encode::VehicleType::Multirotor(self.c.team_ids.len()),
                self.flying,
                main,
                sub,
                state,
            );
            self.out.push(Output::Heartbeat {
                px4_link: self.px4.map(|p| p.link),
                onboard: Box::new(onboard),
                vehicle: Box::new(vehicle),
            });
        }
        if let Some(p) = &mut self.px4 {
            let timeout = Duration::from_secs_f64(self.c.failsafe.config().px4_timeout);
            if !p.lost && now.saturating_duration_since(p.last_heard) > timeout {
                p.lost = true;
                lock(&self.c.metrics).px4_heartbeat_losses += 1;
                if self.flying || self.handshake.is_some() {
                    let text = format!(
                        "PX4 heartbeat lost for {:.1} s: motors off",
                        timeout.as_secs_f64()
                    );
                    self.c.failsafe.record_cut(Rule::Px4Heartbeat, text);
                    self.failsafe_cut(Rule::Px4Heartbeat, now);
                } else {
                    self.log(Level::Warn, "PX4 heartbeat lost".into());
                    self.status(Severity::Warning, "PX4 heartbeat lost".into());
                }
            }
        }
        self.poll_gcs(now);
        self.poll_handshake(now);
        self.poll_disarm(now);
        self.poll_stop(now);
        if now.saturating_duration_since(self.last_stats) >= self.c.stats_interval {
            self.last_stats = now;
            self.out.push(Output::LogStats);
        }
    }

    /// Ground-station link loss while flying: the failsafe's `gcs_action` at the next tick.
    fn poll_gcs(&mut self, now: Instant) {
        let timeout = Duration::from_secs_f64(self.c.failsafe.config().gcs_timeout);
        let Some(g) = &mut self.gcs else { return };
        if g.lost || now.saturating_duration_since(g.last_heard) <= timeout {
            return;
        }
        g.lost = true;
        let system = g.system;
        lock(&self.c.metrics).gcs_losses += 1;
        if self.flying {
            self.c.failsafe.trigger(Rule::GcsLink);
        }
        let text = format!(
            "ground station {system} heartbeat lost for {:.1} s",
            timeout.as_secs_f64()
        );
        self.log(Level::Warn, text.clone());
        self.status(Severity::Warning, text);
    }

    // ---- output ---------------------------------------------------------------------

    fn ack(&mut self, link: usize, to: Endpoint, command: u16, result: CommandResult) {
        self.out.push(Output::Ack {
            link,
            to,
            command,
            result,
        });
    }

    fn status(&mut self, severity: Severity, text: String) {
        self.out.push(Output::Status { severity, text });
    }

    fn alert(&mut self, severity: Severity, text: String) {
        self.out.push(Output::Alert { severity, text });
    }

    fn log(&mut self, level: Level, text: String) {
        self.out.push(Output::Log { level, text });
    }
}

#[cfg(test)]
mod adversary;
mod arming;
mod commands;
#[cfg(test)]
mod frame_adversary;
mod profiles;
#[cfg(test)]
mod tests;
