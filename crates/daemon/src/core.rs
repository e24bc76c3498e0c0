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

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use control::{BroadcastError, Reference};
use link::{
    Addressed, Command, CommandAck, CommandResult, DecodeError, Endpoint, Heartbeat, ReferenceCmd,
    Severity, encode, mav::MavMessage,
};

use crate::clock::Tick;
use crate::failsafe::{Failsafe, FailsafeEvent, PoseObservation, Rule, State, Verdict};
use crate::handshake::{Disarm, DisarmStep, Handshake, Step};
use crate::options::{Clock, HandshakeOptions};
use crate::report::Metrics;
use crate::robot::{RobotCmd, Snapshot};
use crate::state::{Estimator, Freshness, Latest, PositionSource};

/// After arming, a PX4 heartbeat saying "disarmed" is believed only after this long
/// (heartbeats are 1 Hz and may predate the ARM).
pub(crate) const ARM_HEARTBEAT_GRACE: Duration = Duration::from_millis(1500);
/// The daemon's own heartbeat period.
pub(crate) const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);

/// One thing for the core to decide on.
#[derive(Debug, Clone)]
pub(crate) enum Input<'a> {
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
    /// A message failed `link::decode` on `link` (`suppressed` more since the last one).
    Malformed {
        link: usize,
        from: Endpoint,
        error: DecodeError,
        suppressed: u64,
    },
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
pub(crate) enum Level {
    Info,
    Warn,
    Error,
}

/// One thing for the shell to do.
#[derive(Debug, Clone)]
pub(crate) enum Output {
    /// This message on this link.
    Send {
        link: usize,
        msg: Box<MavMessage>,
    },
    /// This message on every link (the daemon's heartbeat).
    SendAll(Box<MavMessage>),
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

pub(crate) struct CoreConfig {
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

pub(crate) struct Core {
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
    stream_since: Option<Instant>,
    last_tick: Option<Tick>,
    last_heartbeat: Option<Instant>,
    last_stats: Instant,
    /// When the first stop request arrived.
    stop_requested: Option<Instant>,
    /// The last snapshot went out: the shell ends its loop.
    finished: bool,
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
            last_tick: None,
            last_heartbeat: None,
            last_stats: now,
            stop_requested: None,
            finished: false,
        }
    }

    /// Decide on `input`, handled at `now`; what to do, in order.
    pub fn handle(&mut self, input: Input<'_>, now: Instant) -> Vec<Output> {
        if !self.finished {
            match input {
                Input::Tick { tick, latest } => self.on_tick(tick, latest, now),
                Input::Px4Heartbeat { link, hb } => self.on_px4_heartbeat(link, hb, now),
                Input::Reference(r) => self.on_reference(r),
                Input::Command { link, cmd } => self.on_command(link, cmd, now),
                Input::Ack(a) => self.on_ack(a, now),
                Input::GcsHeartbeat { system } => self.on_gcs_heartbeat(system, now),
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
                self.send_to_px4(p, Command::Arm(false));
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
            },
            |t| Tick {
                deadline: now,
                lateness: Duration::ZERO,
                ..t
            },
        );
        self.out.push(Output::Snapshot(Arc::new(Snapshot {
            tick,
            flying: false,
            error: None,
            reference: self.reference,
            failed: self.failed,
            px4: self.px4.map(|p| (p.link, p.endpoint)),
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
            let text = format!("failsafe {}: {}", e.rule.name(), e.text);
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
            if self.c.clock == Clock::Monotonic {
                m.lateness.record_duration(t.lateness);
                m.dispatch
                    .record_duration(now.saturating_duration_since(t.deadline));
                if let Some(last) = self.last_tick {
                    if t.index > last.index + 1 {
                        m.skipped_ticks += t.index - last.index - 1;
                    }
                }
            }
        }
        if !t.fresh && self.flying && self.stepped_since_arm {
            return; // lockstep: a repeated stamp is not a new step
        }
        self.last_tick = Some(t);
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
        let px4 = self.px4.map(|p| (p.link, p.endpoint));
        if px4.is_some() {
            self.stream_since.get_or_insert(now);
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

    // ---- PX4 ------------------------------------------------------------------------

    fn on_px4_heartbeat(&mut self, link: usize, hb: Heartbeat, now: Instant) {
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

    // ---- references and commands ----------------------------------------------------

    fn on_reference(&mut self, r: Addressed<ReferenceCmd>) {
        if self.flying && self.c.failsafe.state() == State::Descending {
            let text = format!(
                "reference from {}/{} ignored: failsafe descent",
                r.from.system, r.from.component
            );
            self.log(Level::Warn, text);
            return;
        }
        let yaw = r
            .body
            .yaw
            .or(self.reference.map(|x| x.yaw))
            .or(self.last_yaw)
            .unwrap_or(0.0);
        let p = r.body.position;
        let text = format!(
            "reference from {}/{}: ({:.3}, {:.3}, {:.3}) m, yaw {yaw:.3} rad",
            r.from.system, r.from.component, p.x, p.y, p.z
        );
        self.log(Level::Info, text);
        self.reference = Some(Reference { position: p, yaw });
    }

    fn on_command(&mut self, link: usize, cmd: Addressed<Command>, now: Instant) {
        lock(&self.c.metrics).commands += 1;
        let from = cmd.from;
        let id = cmd.body.id();
        let text = format!(
            "command {:?} from {}/{} on link {link}",
            cmd.body, from.system, from.component
        );
        self.log(Level::Info, text);
        match cmd.body {
            Command::Arm(true) => self.arm_request(link, from, now),
            Command::Arm(false) => self.disarm_request(link, from, now),
            Command::LatchU0 => {
                for robot in 0..self.c.hosted_ids.len() {
                    self.out.push(Output::Robot {
                        robot,
                        cmd: RobotCmd::LatchU0,
                    });
                }
                self.ack(link, from, id, CommandResult::Accepted);
                let text = format!("u0 latched: robots {}", ids(&self.c.hosted_ids));
                self.status(Severity::Info, text);
            }
            Command::InjectFailure { instance, off } => {
                self.inject_failure(link, from, instance, off);
            }
            Command::SetOffboard | Command::SetMessageInterval { .. } | Command::Other(_) => {
                self.ack(link, from, id, CommandResult::Unsupported);
            }
        }
    }

    fn inject_failure(&mut self, link: usize, from: Endpoint, instance: u32, off: bool) {
        let targets: Vec<usize> = if instance == 0 {
            (0..self.c.hosted_ids.len()).collect()
        } else if let Some(k) = self.c.hosted_ids.iter().position(|&id| id == instance) {
            vec![k]
        } else if self.c.team_ids.contains(&instance) {
            let text = format!("failure injection for robot {instance}: hosted by another daemon");
            self.log(Level::Info, text);
            self.note_team_failures(&[instance], off);
            return; // its daemon answers
        } else {
            let text = format!("failure injection for robot {instance}: not in the team");
            self.log(Level::Warn, text);
            self.ack(
                link,
                from,
                link::MAV_CMD_INJECT_FAILURE,
                CommandResult::Denied,
            );
            return;
        };
        for &k in &targets {
            if off {
                self.failed |= 1 << k;
            } else {
                self.failed &= !(1 << k);
            }
            self.out.push(Output::Robot {
                robot: k,
                cmd: RobotCmd::SetFailed(off),
            });
        }
        self.ack(
            link,
            from,
            link::MAV_CMD_INJECT_FAILURE,
            CommandResult::Accepted,
        );
        let which: Vec<u32> = targets.iter().map(|&k| self.c.hosted_ids[k]).collect();
        let text = if off {
            format!("failure injected: robot {} motor off", ids(&which))
        } else {
            format!("failure cleared: robot {} motor ok", ids(&which))
        };
        self.status(Severity::Warning, text);
        self.note_team_failures(&which, off);
    }

    /// Keep the team-wide failure set; a quadrant with every robot failed triggers the
    /// quadrant-loss rule.
    fn note_team_failures(&mut self, ids: &[u32], off: bool) {
        for &id in ids {
            if off {
                self.team_failed.insert(id);
            } else {
                self.team_failed.remove(&id);
            }
        }
        if let (true, Some(q)) = (off, self.lost_quadrant()) {
            let text = format!("every robot of quadrant {q} has failed");
            self.log(Level::Error, text.clone());
            self.alert(Severity::Critical, text);
            if self.flying {
                self.c.failsafe.trigger(Rule::QuadrantFailed);
            }
        }
    }

    // ---- handshake ------------------------------------------------------------------

    fn arm_request(&mut self, link: usize, from: Endpoint, now: Instant) {
        let id = link::MAV_CMD_COMPONENT_ARM_DISARM;
        if self.flying {
            self.ack(link, from, id, CommandResult::Accepted);
            return;
        }
        if self.handshake.is_some() {
            self.ack(link, from, id, CommandResult::InProgress);
            return;
        }
        let refuse = if self.stop_requested.is_some() {
            Some("arm refused: the daemon is stopping")
        } else if self.px4.is_none_or(|p| p.lost) {
            Some("arm refused: no PX4 heartbeat")
        } else if !self.pose_ok || self.reference.is_none() {
            Some("arm refused: no current pose (mocap)")
        } else {
            None
        };
        if let Some(text) = refuse {
            self.ack(link, from, id, CommandResult::Failed);
            self.status(Severity::Error, text.into());
            lock(&self.c.metrics).handshakes_failed += 1;
            return;
        }
        self.disarm = None;
        self.handshake = Some(Handshake::start((link, from), now));
        self.status(Severity::Info, "arming: offboard handshake with PX4".into());
        self.poll_handshake(now);
    }

    /// Act on what the handshake says; it stays in progress unless it armed or failed.
    fn handshake_step(&mut self, hs: Handshake, step: Step, now: Instant) {
        match step {
            Step::Wait => self.handshake = Some(hs),
            Step::Send { command, attempt } => {
                let text = format!("handshake: {} (attempt {attempt})", hs.step().name());
                self.log(Level::Info, text);
                if let Some(p) = self.px4 {
                    self.send_to_px4(p, command);
                }
                self.handshake = Some(hs);
            }
            Step::Refused { result, attempt } => {
                let text = format!(
                    "handshake: PX4 answered {result:?} to {} (attempt {attempt})",
                    hs.step().name()
                );
                self.log(Level::Warn, text);
                self.handshake = Some(hs);
            }
            Step::Armed => self.complete_handshake(hs, now),
            Step::Failed(why) => self.fail_handshake(hs, &why),
        }
    }

    fn poll_handshake(&mut self, now: Instant) {
        let Some(mut hs) = self.handshake.take() else {
            return;
        };
        let step = hs.poll(now, self.stream_since, &self.c.handshake);
        self.handshake_step(hs, step, now);
    }

    fn on_ack(&mut self, a: Addressed<CommandAck>, now: Instant) {
        let Some(p) = self.px4 else { return };
        if a.from != p.endpoint {
            return;
        }
        if a.body.command == link::MAV_CMD_COMPONENT_ARM_DISARM && self.disarm.is_some() {
            if a.body.result == CommandResult::Accepted {
                self.disarm = None;
                self.px4_armed_by_us = false;
                self.log(Level::Info, "PX4 acknowledged the disarm".into());
            }
            return;
        }
        let Some(mut hs) = self.handshake.take() else {
            return;
        };
        let step = hs.on_ack(a.body.command, a.body.result, now, &self.c.handshake);
        self.handshake_step(hs, step, now);
    }

    fn complete_handshake(&mut self, hs: Handshake, now: Instant) {
        self.flying = true;
        self.stepped_since_arm = false;
        self.armed_at = Some(now);
        self.px4_armed_by_us = true;
        self.c.failsafe.arm();
        lock(&self.c.metrics).handshakes_completed += 1;
        let (link, gcs) = hs.requester;
        self.ack(
            link,
            gcs,
            link::MAV_CMD_COMPONENT_ARM_DISARM,
            CommandResult::Accepted,
        );
        let text = format!("armed in offboard: robots {}", ids(&self.c.hosted_ids));
        self.status(Severity::Info, text);
    }

    fn fail_handshake(&mut self, hs: Handshake, why: &str) {
        lock(&self.c.metrics).handshakes_failed += 1;
        let (link, gcs) = hs.requester;
        self.ack(
            link,
            gcs,
            link::MAV_CMD_COMPONENT_ARM_DISARM,
            CommandResult::Failed,
        );
        let text = format!("arm failed at {}: {why}", hs.step().name());
        self.log(Level::Warn, text.clone());
        self.status(Severity::Error, text);
    }

    fn disarm_request(&mut self, link: usize, from: Endpoint, now: Instant) {
        if let Some(hs) = self.handshake.take() {
            self.fail_handshake(hs, "cancelled by a disarm");
        }
        self.flying = false;
        self.ack(
            link,
            from,
            link::MAV_CMD_COMPONENT_ARM_DISARM,
            CommandResult::Accepted,
        );
        self.alert(Severity::Info, "disarmed: motors off".into());
        self.start_disarm(now);
    }

    fn start_disarm(&mut self, now: Instant) {
        if let Some(p) = self.px4.filter(|p| !p.lost) {
            self.send_to_px4(p, Command::Arm(false));
            self.disarm = Some(Disarm::sent(now));
        }
    }

    fn poll_disarm(&mut self, now: Instant) {
        let Some(mut d) = self.disarm else { return };
        match d.poll(now, self.px4.is_some(), &self.c.handshake) {
            DisarmStep::Wait => {}
            DisarmStep::Resend => {
                if let Some(p) = self.px4 {
                    self.send_to_px4(p, Command::Arm(false));
                }
                self.disarm = Some(d);
            }
            DisarmStep::GiveUp => {
                self.disarm = None;
                self.status(
                    Severity::Warning,
                    "PX4 did not acknowledge the disarm".into(),
                );
            }
        }
    }

    /// Safe state: motors 0 from the next tick, the handshake (if any) failed.
    fn stop_flying(&mut self, why: &str, now: Instant) {
        if self.flying {
            self.log(Level::Error, format!("{why}: motors off"));
            self.alert(Severity::Critical, format!("{why}: motors off"));
        }
        self.stop_motors(why, now);
    }

    /// A failsafe cut: its events (which say "motors off") announced, then the safe state.
    fn failsafe_cut(&mut self, rule: Rule, now: Instant) {
        self.report_failsafe();
        self.stop_motors(&format!("failsafe {}", rule.name()), now);
    }

    fn stop_motors(&mut self, why: &str, now: Instant) {
        if let Some(hs) = self.handshake.take() {
            self.fail_handshake(hs, why);
        }
        if !self.flying {
            return;
        }
        self.flying = false;
        if self.px4_armed_by_us {
            self.start_disarm(now);
        }
    }

    // ---- housekeeping ---------------------------------------------------------------

    fn housekeeping(&mut self, now: Instant) {
        if self
            .last_heartbeat
            .is_none_or(|t| now.saturating_duration_since(t) >= HEARTBEAT_PERIOD)
        {
            self.last_heartbeat = Some(now);
            let state = if self.flying && self.c.failsafe.state() != State::Normal {
                link::mav::MavState::MAV_STATE_CRITICAL
            } else {
                link::mav::MavState::MAV_STATE_ACTIVE
            };
            let hb = encode::heartbeat_onboard_in(state);
            self.out.push(Output::SendAll(Box::new(hb)));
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
mod tests {
    //! The core on a fake clock: instants are `t0 + ms`, every input is handed in by the
    //! test, and the outputs are inspected as values.

    use super::*;
    use crate::state::Pose;
    use nalgebra::{UnitQuaternion, Vector3};
    use team::FailsafeConfig;

    const PX4_LINK: usize = 0;
    const GCS_LINK: usize = 1;
    /// Tick period of the bench [ms].
    const TICK_MS: u64 = 5;
    const ARM: u16 = link::MAV_CMD_COMPONENT_ARM_DISARM;
    const SET_MODE: u16 = link::MAV_CMD_DO_SET_MODE;

    fn px4() -> Endpoint {
        Endpoint::new(1, 1)
    }

    fn gcs() -> Endpoint {
        Endpoint::new(255, 190)
    }

    fn hs_options() -> HandshakeOptions {
        HandshakeOptions {
            warmup: Duration::from_millis(100),
            step_timeout: Duration::from_millis(200),
            attempts: 3,
        }
    }

    /// A core hosting robots 1 and 2 (both in quadrant 1) of a team of 1, 2, 3.
    struct Bench {
        core: Core,
        metrics: Arc<Mutex<Metrics>>,
        t0: Instant,
        now_ms: u64,
        tick: u64,
        /// Height of the simulated pose; `follow` makes it track the snapshot reference.
        z: f64,
        follow: bool,
        px4_alive: bool,
        px4_armed: bool,
        gcs_alive: bool,
        /// Every output so far.
        log: Vec<Output>,
    }

    impl Bench {
        fn new() -> Self {
            let t0 = Instant::now();
            let metrics = Arc::new(Mutex::new(Metrics::default()));
            let core = Core::new(
                CoreConfig {
                    clock: Clock::Monotonic,
                    metrics: metrics.clone(),
                    team_ids: vec![1, 2, 3],
                    hosted_ids: vec![1, 2],
                    quadrants: vec![(1, 0), (2, 0), (3, 1)],
                    estimator: Estimator::new(30.0, TICK_MS as f64 * 1e-3, 9.81),
                    freshness: Freshness {
                        clock: Clock::Monotonic,
                        max_age: Duration::from_millis(100),
                    },
                    failsafe: Failsafe::new(FailsafeConfig::default()),
                    handshake: hs_options(),
                    stats_interval: Duration::from_secs(3600),
                    stop_descent_max: Duration::from_secs(30),
                },
                t0,
            );
            Self {
                core,
                metrics,
                t0,
                now_ms: 0,
                tick: 0,
                z: 2.0,
                follow: false,
                px4_alive: true,
                px4_armed: false,
                gcs_alive: true,
                log: Vec::new(),
            }
        }

        fn now(&self) -> Instant {
            self.t0 + Duration::from_millis(self.now_ms)
        }

        fn input(&mut self, input: Input<'_>) -> Vec<Output> {
            let out = self.core.handle(input, self.now());
            self.log.extend(out.iter().cloned());
            out
        }

        fn tick(&mut self) -> Vec<Output> {
            let now = self.now();
            let mut latest = Latest::default();
            latest.put_mocap(
                Pose {
                    time_us: self.now_ms * 1000,
                    position: Vector3::new(0.0, 0.0, self.z),
                    velocity: Some(Vector3::zeros()),
                    attitude: UnitQuaternion::identity(),
                    body_rates: Some(Vector3::zeros()),
                },
                now,
            );
            let tick = Tick {
                index: self.tick,
                deadline: now,
                lateness: Duration::ZERO,
                time_us: self.now_ms * 1000,
                fresh: true,
            };
            self.tick += 1;
            let out = self.input(Input::Tick {
                tick,
                latest: &latest,
            });
            if self.follow {
                for o in &out {
                    if let Output::Snapshot(s) = o {
                        if let Some(r) = s.reference {
                            self.z = r.position.z.max(0.0);
                        }
                    }
                }
            }
            out
        }

        fn px4_heartbeat(&mut self) -> Vec<Output> {
            let hb = Heartbeat {
                system: 1,
                component: 1,
                autopilot: link::MAV_AUTOPILOT_PX4,
                mav_type: 2,
                base_mode: 0,
                custom_mode: 0,
                system_status: 4,
                armed: self.px4_armed,
            };
            self.input(Input::Px4Heartbeat { link: PX4_LINK, hb })
        }

        fn ack(&mut self, command: u16, result: CommandResult) -> Vec<Output> {
            self.input(Input::Ack(Addressed {
                from: px4(),
                target: Endpoint::new(1, 191),
                body: CommandAck { command, result },
            }))
        }

        fn command(&mut self, body: Command) -> Vec<Output> {
            self.input(Input::Command {
                link: GCS_LINK,
                cmd: Addressed {
                    from: gcs(),
                    target: Endpoint::new(1, 191),
                    body,
                },
            })
        }

        /// Advance the fake clock by `ms`: a tick every 5 ms, housekeeping every 20 ms,
        /// heartbeats of PX4 and the ground station every 500 ms while they are alive.
        fn run(&mut self, ms: u64) -> Vec<Output> {
            let mut out = Vec::new();
            let end = self.now_ms + ms;
            while self.now_ms < end && !self.core.finished() {
                self.now_ms += TICK_MS;
                if self.now_ms % 500 == 0 {
                    if self.px4_alive {
                        out.extend(self.px4_heartbeat());
                    }
                    if self.gcs_alive {
                        out.extend(self.input(Input::GcsHeartbeat { system: 255 }));
                    }
                }
                out.extend(self.tick());
                if self.now_ms % 20 == 0 {
                    out.extend(self.input(Input::Housekeeping));
                }
            }
            out
        }

        /// Heartbeats and a pose, then ARM from the ground station; through the warm-up
        /// until DO_SET_MODE goes out.
        fn start_arming(&mut self) {
            self.px4_heartbeat();
            self.input(Input::GcsHeartbeat { system: 255 });
            self.run(20);
            let out = self.command(Command::Arm(true));
            assert!(acks(&out).is_empty(), "{out:?}");
            let out = self.run(120);
            assert_eq!(px4_commands(&out), [Command::SetOffboard], "{out:?}");
        }

        /// Armed and flying.
        fn fly(&mut self) {
            self.start_arming();
            let out = self.ack(SET_MODE, CommandResult::Accepted);
            assert_eq!(px4_commands(&out), [Command::Arm(true)]);
            let out = self.ack(ARM, CommandResult::Accepted);
            assert_eq!(acks(&out), [(ARM, CommandResult::Accepted)]);
            assert!(self.core.flying());
            self.px4_armed = true;
        }

        fn metrics(&self) -> std::sync::MutexGuard<'_, Metrics> {
            lock(&self.metrics)
        }

        fn events(&self) -> Vec<(Rule, crate::failsafe::Action)> {
            self.core
                .failsafe_events()
                .iter()
                .map(|e| (e.rule, e.action))
                .collect()
        }
    }

    fn px4_commands(out: &[Output]) -> Vec<Command> {
        out.iter()
            .filter_map(|o| match o {
                Output::Px4Command { link, to, command } => {
                    assert_eq!((*link, *to), (PX4_LINK, px4()));
                    Some(*command)
                }
                _ => None,
            })
            .collect()
    }

    fn acks(out: &[Output]) -> Vec<(u16, CommandResult)> {
        out.iter()
            .filter_map(|o| match o {
                Output::Ack {
                    link,
                    to,
                    command,
                    result,
                } => {
                    assert_eq!((*link, *to), (GCS_LINK, gcs()));
                    Some((*command, *result))
                }
                _ => None,
            })
            .collect()
    }

    fn alerts(out: &[Output]) -> Vec<String> {
        out.iter()
            .filter_map(|o| match o {
                Output::Alert { text, .. } => Some(text.clone()),
                _ => None,
            })
            .collect()
    }

    fn snapshots(out: &[Output]) -> Vec<Snapshot> {
        out.iter()
            .filter_map(|o| match o {
                Output::Snapshot(s) => Some(**s),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn arm_waits_for_the_warmup_then_sets_offboard_and_arms() {
        let mut b = Bench::new();
        b.start_arming();
        // DO_SET_MODE went out once the motor stream had run 100 ms, not before.
        let sent_at = b.now_ms;
        assert!((100..=160).contains(&sent_at), "{sent_at}");
        b.ack(SET_MODE, CommandResult::Accepted);
        let out = b.ack(ARM, CommandResult::Accepted);
        assert_eq!(acks(&out), [(ARM, CommandResult::Accepted)]);
        let s = snapshots(&b.run(5));
        assert!(s[0].flying && s[0].error.is_some());
        assert_eq!(b.metrics().handshakes_completed, 1);
    }

    #[test]
    fn an_unanswered_step_is_retried_then_the_arm_fails() {
        let mut b = Bench::new();
        b.start_arming();
        // No ACK: a retry every step_timeout (200 ms), 3 attempts, then FAILED.
        let out = b.run(200);
        assert_eq!(px4_commands(&out), [Command::SetOffboard]);
        let out = b.run(200);
        assert_eq!(px4_commands(&out), [Command::SetOffboard]);
        assert!(acks(&out).is_empty());
        let out = b.run(200);
        assert!(px4_commands(&out).is_empty());
        assert_eq!(acks(&out), [(ARM, CommandResult::Failed)]);
        assert!(!b.core.flying());
        assert_eq!(b.metrics().handshakes_failed, 1);
    }

    #[test]
    fn a_second_arm_during_the_handshake_is_in_progress() {
        let mut b = Bench::new();
        b.start_arming();
        let out = b.command(Command::Arm(true));
        assert_eq!(acks(&out), [(ARM, CommandResult::InProgress)]);
    }

    #[test]
    fn px4_in_progress_restarts_the_attempt_timeout() {
        let mut b = Bench::new();
        b.start_arming();
        b.ack(SET_MODE, CommandResult::Accepted);
        b.run(150);
        // IN_PROGRESS 150 ms into the ARM attempt: no retry until 200 ms after it.
        assert!(px4_commands(&b.ack(ARM, CommandResult::InProgress)).is_empty());
        assert!(px4_commands(&b.run(190)).is_empty());
        assert_eq!(px4_commands(&b.run(20)), [Command::Arm(true)]);
        let out = b.ack(ARM, CommandResult::Accepted);
        assert_eq!(acks(&out), [(ARM, CommandResult::Accepted)]);
    }

    #[test]
    fn a_refusal_is_retried_after_a_quarter_of_the_step_timeout() {
        let mut b = Bench::new();
        b.start_arming();
        assert!(px4_commands(&b.ack(SET_MODE, CommandResult::TemporarilyRejected)).is_empty());
        assert!(px4_commands(&b.run(40)).is_empty());
        assert_eq!(px4_commands(&b.run(20)), [Command::SetOffboard]);
        // The last attempt refused: the arm fails at once.
        b.ack(SET_MODE, CommandResult::Denied);
        b.run(60);
        let out = b.ack(SET_MODE, CommandResult::Denied);
        assert_eq!(acks(&out), [(ARM, CommandResult::Failed)]);
    }

    #[test]
    fn px4_lost_mid_handshake_fails_the_arm() {
        let mut b = Bench::new();
        // Attempts long enough (3 x 1 s) for the heartbeat loss to come first.
        b.core.c.handshake.step_timeout = Duration::from_secs(1);
        b.start_arming();
        b.ack(SET_MODE, CommandResult::Accepted);
        b.px4_alive = false;
        let out = b.run(2000);
        // PX4's last heartbeat was at 0 ms; px4_timeout 1.5 s.
        assert!(
            acks(&out).contains(&(ARM, CommandResult::Failed)),
            "{out:?}"
        );
        assert_eq!(b.metrics().px4_heartbeat_losses, 1);
        assert_eq!(
            b.events(),
            [(Rule::Px4Heartbeat, crate::failsafe::Action::Cut)]
        );
        // Refused while PX4 is silent.
        let out = b.command(Command::Arm(true));
        assert_eq!(acks(&out), [(ARM, CommandResult::Failed)]);
    }

    #[test]
    fn ground_station_silence_in_flight_starts_the_descent() {
        let mut b = Bench::new();
        b.fly();
        b.follow = true;
        b.gcs_alive = false;
        // Last ground-station heartbeat at 0 ms; gcs_timeout 5 s; gcs_action descend.
        b.run(4800);
        assert!(b.events().is_empty(), "{:?}", b.events());
        let out = b.run(400);
        assert_eq!(b.metrics().gcs_losses, 1);
        assert_eq!(
            b.events(),
            [(Rule::GcsLink, crate::failsafe::Action::Descend)]
        );
        assert!(
            alerts(&out)
                .iter()
                .any(|t| t.contains("controlled descent"))
        );
        // The reference sinks at 0.4 m/s.
        let z0 = b.z;
        b.run(1000);
        assert!((z0 - b.z - 0.4).abs() < 0.01, "{z0} -> {}", b.z);
    }

    #[test]
    fn every_robot_of_a_quadrant_failed_cuts_and_disarms() {
        let mut b = Bench::new();
        b.fly();
        let inject = |instance| Command::InjectFailure {
            instance,
            off: true,
        };
        let out = b.command(inject(1));
        assert_eq!(
            acks(&out),
            [(link::MAV_CMD_INJECT_FAILURE, CommandResult::Accepted)]
        );
        assert!(out.iter().any(|o| matches!(
            o,
            Output::Robot {
                robot: 0,
                cmd: RobotCmd::SetFailed(true)
            }
        )));
        b.run(10);
        assert!(b.core.flying());
        let out = b.command(inject(2));
        assert_eq!(alerts(&out), ["every robot of quadrant 1 has failed"]);
        let out = b.run(5);
        assert!(!b.core.flying());
        assert_eq!(px4_commands(&out), [Command::Arm(false)]);
        assert_eq!(
            b.events(),
            [(Rule::QuadrantFailed, crate::failsafe::Action::Cut)]
        );
        assert!(snapshots(&out).iter().all(|s| !s.flying));
    }

    #[test]
    fn an_unacknowledged_disarm_is_retried_then_given_up() {
        let mut b = Bench::new();
        b.fly();
        let out = b.command(Command::Arm(false));
        assert_eq!(acks(&out), [(ARM, CommandResult::Accepted)]);
        assert_eq!(px4_commands(&out), [Command::Arm(false)]);
        assert_eq!(alerts(&out), ["disarmed: motors off"]);
        assert_eq!(px4_commands(&b.run(200)), [Command::Arm(false)]);
        assert_eq!(px4_commands(&b.run(200)), [Command::Arm(false)]);
        let out = b.run(200);
        assert!(px4_commands(&out).is_empty());
        assert!(out.iter().any(|o| matches!(o, Output::Status { text, .. }
            if text == "PX4 did not acknowledge the disarm")));
        assert!(px4_commands(&b.run(1000)).is_empty());
    }

    #[test]
    fn an_acknowledged_disarm_is_not_retried() {
        let mut b = Bench::new();
        b.fly();
        b.command(Command::Arm(false));
        b.ack(ARM, CommandResult::Accepted);
        assert!(px4_commands(&b.run(1000)).is_empty());
    }

    #[test]
    fn a_stop_request_in_flight_lands_then_stops() {
        let mut b = Bench::new();
        b.fly();
        b.follow = true;
        b.run(100);
        let out = b.input(Input::Stop(StopRequest::Land));
        assert!(!b.core.finished());
        assert!(alerts(&out)[0].starts_with("stop requested: controlled descent"));
        // 2 m at 0.4 m/s: down in about 5 s, landed 0.3 s later; the motors run meanwhile.
        b.stop_at_touchdown();
    }

    impl Bench {
        fn stop_at_touchdown(&mut self) {
            let start = self.now_ms;
            let out = self.run(8000);
            assert!(self.core.finished());
            let s = snapshots(&out);
            let flying = s.iter().filter(|s| s.flying).count() as u64;
            let took = flying * TICK_MS;
            assert!((5000..=5800).contains(&took), "flew {took} ms of descent");
            assert!(s.last().unwrap().last && !s.last().unwrap().flying);
            let z: Vec<f64> = s
                .iter()
                .filter(|s| s.flying)
                .filter_map(|s| s.reference.map(|r| r.position.z))
                .collect();
            assert!(
                z.windows(2).all(|w| w[1] <= w[0] + 1e-12),
                "the reference only sinks"
            );
            assert_eq!(
                self.events(),
                [
                    (Rule::StopSignal, crate::failsafe::Action::Descend),
                    (Rule::StopSignal, crate::failsafe::Action::Landed)
                ]
            );
            assert!(self.now_ms - start < 6000);
            let out = self.core.finish();
            assert_eq!(px4_commands(&out), [Command::Arm(false)]);
        }
    }

    #[test]
    fn a_second_stop_request_cuts_at_once() {
        let mut b = Bench::new();
        b.fly();
        b.follow = true;
        b.input(Input::Stop(StopRequest::Land));
        b.run(1000);
        assert!(b.core.flying() && b.z < 1.7);
        let out = b.input(Input::Stop(StopRequest::Land));
        assert!(b.core.finished());
        let s = snapshots(&out);
        assert_eq!(s.len(), 1);
        assert!(s[0].last && !s[0].flying);
    }

    #[test]
    fn a_descent_not_down_by_the_maximum_is_cut() {
        let mut b = Bench::new();
        b.core.c.stop_descent_max = Duration::from_secs(2);
        b.fly();
        // The pose stays at 2 m (a team that does not sink): cut 2 s after the request.
        b.input(Input::Stop(StopRequest::Land));
        b.run(1990);
        assert!(b.core.flying());
        b.run(40);
        assert!(b.core.finished());
        assert_eq!(
            b.events(),
            [
                (Rule::StopSignal, crate::failsafe::Action::Descend),
                (Rule::StopSignal, crate::failsafe::Action::Cut)
            ]
        );
    }

    #[test]
    fn a_stop_request_on_the_ground_stops_at_once() {
        let mut b = Bench::new();
        b.px4_heartbeat();
        b.run(50);
        let out = b.input(Input::Stop(StopRequest::Land));
        assert!(b.core.finished());
        assert!(snapshots(&out)[0].last);
        assert!(b.events().is_empty());
        // Nothing more is decided.
        assert!(b.input(Input::Housekeeping).is_empty());
    }

    #[test]
    fn a_stop_request_mid_handshake_fails_the_arm_and_stops() {
        let mut b = Bench::new();
        b.start_arming();
        let out = b.input(Input::Stop(StopRequest::Land));
        assert_eq!(acks(&out), [(ARM, CommandResult::Failed)]);
        assert!(b.core.finished());
    }
}
