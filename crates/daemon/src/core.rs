//! The snapshot task: the one place that decides. It handles ticks (builds the broadcast
//! snapshot and hands it to every robot task and the writer), PX4's heartbeat, ground
//! station commands, references and the offboard/arm handshake, and the housekeeping
//! (own heartbeat, PX4 heartbeat loss, timeouts, the periodic self-measurement log).
//!
//! Everything that changes state arrives here in order through one channel (in link-clock
//! mode the ticks too, so PX4's ARM ACK is always handled before the next step's tick).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use control::{BroadcastError, Reference};
use link::{
    Addressed, Command, CommandAck, CommandResult, Endpoint, Heartbeat, Link, ReferenceCmd,
    Severity, encode,
};
use tokio::sync::{broadcast, mpsc, watch};

use crate::clock::Tick;
use crate::failsafe::{Failsafe, FailsafeEvent, PoseObservation, Rule, State, Verdict};
use crate::options::{Clock, HandshakeOptions};
use crate::report::Metrics;
use crate::robot::{RobotCmd, Snapshot};
use crate::rx::{Event, Shared};
use crate::state::{Estimator, Freshness, PositionSource};
/// After arming, a PX4 heartbeat saying "disarmed" is believed only after this long
/// (heartbeats are 1 Hz and may predate the ARM).
pub(crate) const ARM_HEARTBEAT_GRACE: Duration = Duration::from_millis(1500);
/// The daemon's own heartbeat period.
pub(crate) const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);

#[derive(Debug, Clone, Copy)]
struct Px4 {
    endpoint: Endpoint,
    link: usize,
    last_heard: Instant,
    lost: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum HsStep {
    /// Waiting until the motor stream has run for `warmup`.
    Warmup,
    /// MAV_CMD_DO_SET_MODE (offboard) sent.
    SetMode,
    /// MAV_CMD_COMPONENT_ARM_DISARM (arm) sent.
    Arm,
}

impl HsStep {
    fn name(self) -> &'static str {
        match self {
            HsStep::Warmup => "motor stream warm-up",
            HsStep::SetMode => "DO_SET_MODE offboard",
            HsStep::Arm => "ARM",
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Handshake {
    /// Who asked (link, ground station): gets the final COMMAND_ACK.
    requester: (usize, Endpoint),
    step: HsStep,
    attempt: u32,
    sent: Option<Instant>,
    retry_at: Option<Instant>,
    started: Instant,
}

#[derive(Debug, Clone, Copy)]
struct PendingDisarm {
    attempt: u32,
    sent: Instant,
}

pub(crate) struct CoreConfig {
    pub clock: Clock,
    pub links: Vec<Arc<Link>>,
    pub shared: Arc<Shared>,
    pub metrics: Arc<Mutex<Metrics>>,
    pub team_ids: Vec<u32>,
    pub hosted_ids: Vec<u32>,
    pub robot_cmds: Vec<mpsc::UnboundedSender<RobotCmd>>,
    /// 0-based quadrant of every robot of the team, by id (the quadrant-loss rule).
    pub quadrants: Vec<(u32, usize)>,
    pub estimator: Estimator,
    pub freshness: Freshness,
    pub failsafe: Failsafe,
    pub handshake: HandshakeOptions,
    pub stats_interval: Duration,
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
    snapshots: Option<broadcast::Sender<Arc<Snapshot>>>,
    failed: u64,
    reference: Option<Reference>,
    last_error: Option<BroadcastError>,
    last_yaw: Option<f64>,
    pose_ok: bool,
    px4: Option<Px4>,
    gcs: Option<Gcs>,
    /// Failed robots of the whole team (injections for robots of other daemons too).
    team_failed: std::collections::BTreeSet<u32>,
    flying: bool,
    /// A flying snapshot went out since the last arming (lockstep: the shim's first step
    /// after arming repeats the frozen stamp 0 and must be answered once).
    stepped_since_arm: bool,
    armed_at: Option<Instant>,
    handshake: Option<Handshake>,
    disarm: Option<PendingDisarm>,
    px4_armed_by_us: bool,
    stream_since: Option<Instant>,
    last_tick: Option<Tick>,
    last_heartbeat: Option<Instant>,
    last_stats: Instant,
}

fn lock(m: &Mutex<Metrics>) -> std::sync::MutexGuard<'_, Metrics> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

async fn next_tick(rx: &mut Option<watch::Receiver<Option<Tick>>>) -> Option<Tick> {
    match rx {
        Some(rx) => loop {
            rx.changed().await.ok()?;
            if let Some(t) = *rx.borrow_and_update() {
                return Some(t);
            }
        },
        None => std::future::pending().await,
    }
}

impl Core {
    /// `snapshots` is the only sender of the snapshot channel: dropping it at shutdown
    /// ends the robot tasks and the writer.
    pub fn new(c: CoreConfig, snapshots: broadcast::Sender<Arc<Snapshot>>) -> Self {
        Self {
            c,
            snapshots: Some(snapshots),
            failed: 0,
            reference: None,
            last_error: None,
            last_yaw: None,
            pose_ok: false,
            px4: None,
            gcs: None,
            team_failed: std::collections::BTreeSet::new(),
            flying: false,
            stepped_since_arm: false,
            armed_at: None,
            handshake: None,
            disarm: None,
            px4_armed_by_us: false,
            stream_since: None,
            last_tick: None,
            last_heartbeat: None,
            last_stats: Instant::now(),
        }
    }

    /// Run until `shutdown` resolves (or every input is gone); then send the last
    /// snapshot (motors 0, disarmed) and close the snapshot channel.
    pub async fn run(
        mut self,
        mut events: mpsc::Receiver<Event>,
        mut ticks: Option<watch::Receiver<Option<Tick>>>,
        shutdown: impl std::future::Future<Output = ()>,
    ) -> Self {
        tokio::pin!(shutdown);
        let mut housekeeping = tokio::time::interval(Duration::from_millis(20));
        housekeeping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tokio::select! {
                biased;
                _ = &mut shutdown => break,
                t = next_tick(&mut ticks) => match t {
                    Some(t) => self.on_tick(t).await,
                    None => break,
                },
                ev = events.recv() => match ev {
                    Some(ev) => self.on_event(ev).await,
                    None => break,
                },
                _ = housekeeping.tick() => self.housekeeping(Instant::now()).await,
            }
        }
        self.stop_for_shutdown().await;
        self
    }

    /// Every failsafe event of the run.
    pub fn failsafe_events(&self) -> &[FailsafeEvent] {
        self.c.failsafe.events()
    }

    /// After the writer sent its zeros: disarm PX4 if we armed it, say goodbye.
    pub async fn finish(&mut self) {
        if self.px4_armed_by_us {
            if let Some(p) = self.px4 {
                self.send_to_px4(p, Command::Arm(false)).await;
            }
            self.px4_armed_by_us = false;
        }
        self.status(Severity::Notice, "scratchteam daemon stopped: motors off")
            .await;
    }

    async fn stop_for_shutdown(&mut self) {
        if let Some(hs) = self.handshake.take() {
            self.fail_handshake(hs, "the daemon is stopping").await;
        }
        self.flying = false;
        let now = Instant::now();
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
        if let Some(tx) = self.snapshots.take() {
            let _ = tx.send(Arc::new(Snapshot {
                tick,
                flying: false,
                error: None,
                reference: self.reference,
                failed: self.failed,
                px4: self.px4.map(|p| (p.link, p.endpoint)),
                built: now,
                last: true,
            }));
        }
    }

    async fn on_event(&mut self, ev: Event) {
        match ev {
            Event::Tick(t) => self.on_tick(t).await,
            Event::Px4Heartbeat { link, hb } => self.on_px4_heartbeat(link, hb).await,
            Event::Reference(r) => self.on_reference(r),
            Event::Command { link, cmd } => self.on_command(link, cmd).await,
            Event::Ack(a) => self.on_ack(a).await,
            Event::GcsHeartbeat { system } => self.on_gcs_heartbeat(system).await,
            Event::PeerMoved {
                link,
                change,
                moves,
            } => {
                let text = format!("link {link} peer moved to {} ({} moves)", change.to, moves);
                self.status(Severity::Critical, &text).await;
            }
            Event::BadInput {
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
                self.status(Severity::Warning, &text).await;
            }
        }
    }

    // ---- failsafe -------------------------------------------------------------------

    /// Log and announce what the failsafe did since the last call.
    async fn report_failsafe(&mut self) {
        let events: Vec<FailsafeEvent> = self.c.failsafe.take_new().to_vec();
        for e in events {
            let sev = if e.critical() {
                Severity::Critical
            } else {
                Severity::Warning
            };
            let text = format!("failsafe {}: {}", e.rule.name(), e.text);
            if e.critical() {
                tracing::error!("{text} (t = {:.3} s)", e.time_s);
            } else {
                tracing::warn!("{text} (t = {:.3} s)", e.time_s);
            }
            self.status(sev, &text).await;
        }
    }

    async fn on_gcs_heartbeat(&mut self, system: u8) {
        let now = Instant::now();
        let back = self.gcs.is_some_and(|g| g.lost);
        match &mut self.gcs {
            Some(g) if g.system == system || g.lost => {
                g.system = system;
                g.last_heard = now;
                g.lost = false;
            }
            Some(_) => {}
            None => {
                tracing::info!(
                    "ground station {system} heard: link-loss failsafe after {:.1} s of silence",
                    self.c.failsafe.config().gcs_timeout
                );
                self.gcs = Some(Gcs {
                    system,
                    last_heard: now,
                    lost: false,
                });
            }
        }
        if back {
            let text = format!("ground station {system} heartbeat back");
            self.status(Severity::Notice, &text).await;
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

    async fn on_tick(&mut self, t: Tick) {
        let now = Instant::now();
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

        let inputs = {
            let latest = self.c.shared.latest();
            self.c
                .estimator
                .measure(&latest, &self.c.freshness, now, t.time_us)
        };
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
                        tracing::info!(
                            "initial reference: first pose ({:.3}, {:.3}, {:.3}) m, yaw {:.3} rad",
                            r.position.x,
                            r.position.y,
                            r.position.z,
                            r.yaw
                        );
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
                    Verdict::Cut(rule) => self.failsafe_cut(rule).await,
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
                        Some(Verdict::Cut(rule)) => self.failsafe_cut(rule).await,
                        Some(Verdict::Fly(_)) | None => {
                            self.stop_flying("no pose and no reference").await;
                        }
                    }
                }
            }
        }
        self.report_failsafe().await;
        let flying = self.flying;
        self.stepped_since_arm |= flying;
        let px4 = self.px4.map(|p| (p.link, p.endpoint));
        if px4.is_some() {
            self.stream_since.get_or_insert(now);
        }
        if let Some(tx) = &self.snapshots {
            let _ = tx.send(Arc::new(Snapshot {
                tick: t,
                flying,
                error: if flying { error } else { None },
                reference,
                failed: self.failed,
                px4,
                built: Instant::now(),
                last: false,
            }));
        }
        let mut m = lock(&self.c.metrics);
        m.ticks += 1;
        if flying {
            m.flying_ticks += 1;
        }
    }

    // ---- PX4 ------------------------------------------------------------------------

    async fn on_px4_heartbeat(&mut self, link: usize, hb: Heartbeat) {
        let now = Instant::now();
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
            tracing::info!(
                "PX4 {}/{} heard on link {link}{}: requesting its streams",
                hb.system,
                hb.component,
                if back { " again" } else { "" }
            );
            if back {
                self.status(Severity::Notice, "PX4 heartbeat back").await;
            }
            let p = self.px4.expect("just set");
            for m in encode::request_streams(p.endpoint, encode::DEFAULT_STREAM_RATE_HZ) {
                self.send(p.link, &m).await;
            }
        }
        if self.flying
            && !hb.armed
            && self
                .armed_at
                .is_some_and(|t| now.saturating_duration_since(t) > ARM_HEARTBEAT_GRACE)
        {
            self.px4_armed_by_us = false;
            self.stop_flying("PX4 reports disarmed").await;
        }
    }

    async fn send_to_px4(&self, p: Px4, cmd: Command) {
        match encode::command_long(p.endpoint, cmd) {
            Ok(m) => self.send(p.link, &m).await,
            Err(e) => tracing::error!("cannot encode {cmd:?}: {e}"),
        }
    }

    // ---- references and commands ----------------------------------------------------

    fn on_reference(&mut self, r: Addressed<ReferenceCmd>) {
        if self.flying && self.c.failsafe.state() == State::Descending {
            tracing::warn!(
                "reference from {}/{} ignored: failsafe descent",
                r.from.system,
                r.from.component
            );
            return;
        }
        let yaw = r
            .body
            .yaw
            .or(self.reference.map(|x| x.yaw))
            .or(self.last_yaw)
            .unwrap_or(0.0);
        let p = r.body.position;
        tracing::info!(
            "reference from {}/{}: ({:.3}, {:.3}, {:.3}) m, yaw {yaw:.3} rad",
            r.from.system,
            r.from.component,
            p.x,
            p.y,
            p.z
        );
        self.reference = Some(Reference { position: p, yaw });
    }

    async fn on_command(&mut self, link: usize, cmd: Addressed<Command>) {
        lock(&self.c.metrics).commands += 1;
        let from = cmd.from;
        let id = cmd.body.id();
        tracing::info!(
            "command {:?} from {}/{} on link {link}",
            cmd.body,
            from.system,
            from.component
        );
        match cmd.body {
            Command::Arm(true) => self.arm_request(link, from).await,
            Command::Arm(false) => self.disarm_request(link, from).await,
            Command::LatchU0 => {
                for tx in &self.c.robot_cmds {
                    let _ = tx.send(RobotCmd::LatchU0);
                }
                self.ack(link, from, id, CommandResult::Accepted).await;
                let text = format!("u0 latched: robots {}", ids(&self.c.hosted_ids));
                self.status(Severity::Info, &text).await;
            }
            Command::InjectFailure { instance, off } => {
                self.inject_failure(link, from, instance, off).await;
            }
            Command::SetOffboard | Command::SetMessageInterval { .. } | Command::Other(_) => {
                self.ack(link, from, id, CommandResult::Unsupported).await;
            }
        }
    }

    async fn inject_failure(&mut self, link: usize, from: Endpoint, instance: u32, off: bool) {
        let targets: Vec<usize> = if instance == 0 {
            (0..self.c.hosted_ids.len()).collect()
        } else if let Some(k) = self.c.hosted_ids.iter().position(|&id| id == instance) {
            vec![k]
        } else if self.c.team_ids.contains(&instance) {
            tracing::info!("failure injection for robot {instance}: hosted by another daemon");
            self.note_team_failures(&[instance], off).await;
            return; // its daemon answers
        } else {
            tracing::warn!("failure injection for robot {instance}: not in the team");
            self.ack(
                link,
                from,
                link::MAV_CMD_INJECT_FAILURE,
                CommandResult::Denied,
            )
            .await;
            return;
        };
        for &k in &targets {
            if off {
                self.failed |= 1 << k;
            } else {
                self.failed &= !(1 << k);
            }
            let _ = self.c.robot_cmds[k].send(RobotCmd::SetFailed(off));
        }
        self.ack(
            link,
            from,
            link::MAV_CMD_INJECT_FAILURE,
            CommandResult::Accepted,
        )
        .await;
        let which: Vec<u32> = targets.iter().map(|&k| self.c.hosted_ids[k]).collect();
        let text = if off {
            format!("failure injected: robot {} motor off", ids(&which))
        } else {
            format!("failure cleared: robot {} motor ok", ids(&which))
        };
        self.status(Severity::Warning, &text).await;
        self.note_team_failures(&which, off).await;
    }

    /// Keep the team-wide failure set; a quadrant with every robot failed triggers the
    /// quadrant-loss rule.
    async fn note_team_failures(&mut self, ids: &[u32], off: bool) {
        for &id in ids {
            if off {
                self.team_failed.insert(id);
            } else {
                self.team_failed.remove(&id);
            }
        }
        if let (true, Some(q)) = (off, self.lost_quadrant()) {
            let text = format!("every robot of quadrant {q} has failed");
            tracing::error!("{text}");
            self.status(Severity::Critical, &text).await;
            if self.flying {
                self.c.failsafe.trigger(Rule::QuadrantFailed);
            }
        }
    }

    // ---- handshake ------------------------------------------------------------------

    async fn arm_request(&mut self, link: usize, from: Endpoint) {
        let id = link::MAV_CMD_COMPONENT_ARM_DISARM;
        if self.flying {
            self.ack(link, from, id, CommandResult::Accepted).await;
            return;
        }
        if self.handshake.is_some() {
            self.ack(link, from, id, CommandResult::InProgress).await;
            return;
        }
        let refuse = if self.px4.is_none_or(|p| p.lost) {
            Some("arm refused: no PX4 heartbeat")
        } else if !self.pose_ok || self.reference.is_none() {
            Some("arm refused: no current pose (mocap)")
        } else {
            None
        };
        if let Some(text) = refuse {
            self.ack(link, from, id, CommandResult::Failed).await;
            self.status(Severity::Error, text).await;
            lock(&self.c.metrics).handshakes_failed += 1;
            return;
        }
        self.disarm = None;
        self.handshake = Some(Handshake {
            requester: (link, from),
            step: HsStep::Warmup,
            attempt: 0,
            sent: None,
            retry_at: None,
            started: Instant::now(),
        });
        self.status(Severity::Info, "arming: offboard handshake with PX4")
            .await;
        self.poll_handshake(Instant::now()).await;
    }

    async fn send_step(&mut self, hs: &mut Handshake, now: Instant) {
        hs.attempt += 1;
        hs.sent = Some(now);
        hs.retry_at = None;
        tracing::info!("handshake: {} (attempt {})", hs.step.name(), hs.attempt);
        let cmd = match hs.step {
            HsStep::SetMode => Command::SetOffboard,
            HsStep::Arm => Command::Arm(true),
            HsStep::Warmup => return,
        };
        if let Some(p) = self.px4 {
            self.send_to_px4(p, cmd).await;
        }
    }

    async fn poll_handshake(&mut self, now: Instant) {
        let Some(mut hs) = self.handshake.take() else {
            return;
        };
        let o = self.c.handshake;
        match hs.step {
            HsStep::Warmup => {
                if self
                    .stream_since
                    .is_some_and(|t| now.saturating_duration_since(t) >= o.warmup)
                {
                    hs.step = HsStep::SetMode;
                    self.send_step(&mut hs, now).await;
                } else if now.saturating_duration_since(hs.started) > o.warmup + o.step_timeout {
                    self.fail_handshake(hs, "motor stream to PX4 did not start")
                        .await;
                    return;
                }
            }
            HsStep::SetMode | HsStep::Arm => {
                let due = match (hs.retry_at, hs.sent) {
                    (Some(at), _) => now >= at,
                    (None, Some(sent)) => now.saturating_duration_since(sent) >= o.step_timeout,
                    (None, None) => true,
                };
                if due {
                    if hs.attempt < o.attempts {
                        self.send_step(&mut hs, now).await;
                    } else {
                        let why = format!(
                            "no ACK from PX4 for {} after {} attempts",
                            hs.step.name(),
                            hs.attempt
                        );
                        self.fail_handshake(hs, &why).await;
                        return;
                    }
                }
            }
        }
        self.handshake = Some(hs);
    }

    async fn on_ack(&mut self, a: Addressed<CommandAck>) {
        let Some(p) = self.px4 else { return };
        if a.from != p.endpoint {
            return;
        }
        let now = Instant::now();
        if a.body.command == link::MAV_CMD_COMPONENT_ARM_DISARM && self.disarm.is_some() {
            if a.body.result == CommandResult::Accepted {
                self.disarm = None;
                self.px4_armed_by_us = false;
                tracing::info!("PX4 acknowledged the disarm");
            }
            return;
        }
        let Some(mut hs) = self.handshake.take() else {
            return;
        };
        let expected = match hs.step {
            HsStep::SetMode => link::MAV_CMD_DO_SET_MODE,
            HsStep::Arm => link::MAV_CMD_COMPONENT_ARM_DISARM,
            HsStep::Warmup => 0,
        };
        if a.body.command != expected {
            self.handshake = Some(hs);
            return;
        }
        match a.body.result {
            CommandResult::Accepted => match hs.step {
                HsStep::SetMode => {
                    hs.step = HsStep::Arm;
                    hs.attempt = 0;
                    self.send_step(&mut hs, now).await;
                }
                _ => {
                    self.complete_handshake(hs, now).await;
                    return;
                }
            },
            CommandResult::InProgress => hs.sent = Some(now),
            other => {
                tracing::warn!(
                    "handshake: PX4 answered {other:?} to {} (attempt {})",
                    hs.step.name(),
                    hs.attempt
                );
                if hs.attempt < self.c.handshake.attempts {
                    hs.sent = None;
                    hs.retry_at = Some(now + self.c.handshake.step_timeout / 4);
                } else {
                    let why = format!("PX4 answered {other:?} to {}", hs.step.name());
                    self.fail_handshake(hs, &why).await;
                    return;
                }
            }
        }
        self.handshake = Some(hs);
    }

    async fn complete_handshake(&mut self, hs: Handshake, now: Instant) {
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
        )
        .await;
        let text = format!("armed in offboard: robots {}", ids(&self.c.hosted_ids));
        self.status(Severity::Info, &text).await;
    }

    async fn fail_handshake(&mut self, hs: Handshake, why: &str) {
        lock(&self.c.metrics).handshakes_failed += 1;
        let (link, gcs) = hs.requester;
        self.ack(
            link,
            gcs,
            link::MAV_CMD_COMPONENT_ARM_DISARM,
            CommandResult::Failed,
        )
        .await;
        tracing::warn!("arm failed at {}: {why}", hs.step.name());
        self.status(
            Severity::Error,
            &format!("arm failed at {}: {why}", hs.step.name()),
        )
        .await;
    }

    async fn disarm_request(&mut self, link: usize, from: Endpoint) {
        if let Some(hs) = self.handshake.take() {
            self.fail_handshake(hs, "cancelled by a disarm").await;
        }
        self.flying = false;
        self.ack(
            link,
            from,
            link::MAV_CMD_COMPONENT_ARM_DISARM,
            CommandResult::Accepted,
        )
        .await;
        self.status(Severity::Info, "disarmed: motors off").await;
        self.start_disarm().await;
    }

    async fn start_disarm(&mut self) {
        if let Some(p) = self.px4.filter(|p| !p.lost) {
            self.send_to_px4(p, Command::Arm(false)).await;
            self.disarm = Some(PendingDisarm {
                attempt: 1,
                sent: Instant::now(),
            });
        }
    }

    async fn poll_disarm(&mut self, now: Instant) {
        let Some(mut d) = self.disarm else { return };
        if now.saturating_duration_since(d.sent) < self.c.handshake.step_timeout {
            return;
        }
        match self.px4 {
            Some(p) if d.attempt < self.c.handshake.attempts => {
                self.send_to_px4(p, Command::Arm(false)).await;
                d.attempt += 1;
                d.sent = now;
                self.disarm = Some(d);
            }
            _ => {
                self.disarm = None;
                self.status(Severity::Warning, "PX4 did not acknowledge the disarm")
                    .await;
            }
        }
    }

    /// Safe state: motors 0 from the next tick, the handshake (if any) failed.
    async fn stop_flying(&mut self, why: &str) {
        if self.flying {
            tracing::error!("{why}: motors off");
            self.status(Severity::Critical, &format!("{why}: motors off"))
                .await;
        }
        self.stop_motors(why).await;
    }

    /// A failsafe cut: its events (which say "motors off") announced, then the safe state.
    async fn failsafe_cut(&mut self, rule: Rule) {
        self.report_failsafe().await;
        self.stop_motors(&format!("failsafe {}", rule.name())).await;
    }

    async fn stop_motors(&mut self, why: &str) {
        if let Some(hs) = self.handshake.take() {
            self.fail_handshake(hs, why).await;
        }
        if !self.flying {
            return;
        }
        self.flying = false;
        if self.px4_armed_by_us {
            self.start_disarm().await;
        }
    }

    // ---- housekeeping ---------------------------------------------------------------

    async fn housekeeping(&mut self, now: Instant) {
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
            for k in 0..self.c.links.len() {
                self.send(k, &hb).await;
            }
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
                    self.failsafe_cut(Rule::Px4Heartbeat).await;
                } else {
                    tracing::warn!("PX4 heartbeat lost");
                    self.status(Severity::Warning, "PX4 heartbeat lost").await;
                }
            }
        }
        self.poll_gcs(now).await;
        self.poll_handshake(now).await;
        self.poll_disarm(now).await;
        if now.saturating_duration_since(self.last_stats) >= self.c.stats_interval {
            self.last_stats = now;
            let decode_errors = self
                .c
                .shared
                .decode_errors
                .load(std::sync::atomic::Ordering::Relaxed);
            lock(&self.c.metrics).log_window(self.c.clock == Clock::Monotonic, decode_errors);
        }
    }

    /// Ground-station link loss while flying: the failsafe's `gcs_action` at the next tick.
    async fn poll_gcs(&mut self, now: Instant) {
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
        tracing::warn!("{text}");
        self.status(Severity::Warning, &text).await;
    }

    // ---- output ---------------------------------------------------------------------

    async fn send(&self, link: usize, msg: &link::mav::MavMessage) {
        if let Err(e) = self.c.links[link].send(msg).await {
            tracing::warn!("link {link}: send failed: {e}");
        }
    }

    async fn ack(&self, link: usize, to: Endpoint, command: u16, result: CommandResult) {
        match encode::command_ack(to, command, result) {
            Ok(m) => self.send(link, &m).await,
            Err(e) => tracing::warn!("cannot ACK command {command}: {e}"),
        }
    }

    /// STATUSTEXT on every link.
    async fn status(&self, sev: Severity, text: &str) {
        tracing::info!("STATUSTEXT {sev:?}: {text}");
        for m in encode::statustext(sev, text) {
            for k in 0..self.c.links.len() {
                self.send(k, &m).await;
            }
        }
    }
}

fn ids(v: &[u32]) -> String {
    v.iter().map(u32::to_string).collect::<Vec<_>>().join(",")
}
