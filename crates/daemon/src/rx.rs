//! One receive task per link: decode every frame with `link::decode`, keep the latest
//! sensor values in the shared store, forward what needs a decision (heartbeats, commands,
//! references, ACKs, link and pose ticks) to the snapshot task in order.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use link::mav::{MavHeader, MavMessage, MavType};
use link::{
    Endpoint, Inbound, Link, LinkError, MAV_AUTOPILOT_PX4, MAV_COMP_ID_AUTOPILOT1, MAV_TYPE_GCS,
    PeerRule, PeerSender, PeerVerdict, SignatureStatus,
};
use tokio::sync::mpsc;

use crate::clock::{PoseClock, Tick};
use crate::core::Input;
use crate::inbound::{self, Sample, Stored};
use crate::motor_check::EscReadings;
use crate::options::Clock;
use crate::options::RequireSigned;
use crate::report::Rejections;
use crate::state::Latest;

pub(crate) use decide::rate_limit::RateLimited;

/// What the snapshot task decides on, in arrival order: a tick (the shell adds the
/// latest-state copy), or an input the core takes as it came. The receive side's rate
/// limits: a peer move and a decode error reach the core at most once per second per link.
#[derive(Debug, Clone)]
pub(crate) enum Event {
    Tick(Tick),
    Input(Input<'static>),
}

/// State shared by the receive tasks.
#[derive(Debug)]
pub(crate) struct Shared {
    pub latest: Mutex<Latest>,
    pub decode_errors: AtomicU64,
    /// Last HIGHRES_IMU stamp seen from PX4 on any link (u64::MAX: none yet).
    pub last_imu_stamp: AtomicU64,
    pub link_ticks: AtomicU64,
    pub rejected_unsigned: AtomicU64,
    pub rejected_bad_signature: AtomicU64,
    pub rejected_replay: AtomicU64,
    pub rejected_system: AtomicU64,
    /// PX4's identity on another link than [`PX4_LINK`], or the mocap bridge's on another
    /// than the one its poses come on.
    pub rejected_link: AtomicU64,
    /// Sensor samples a gate of `inbound::Sample::store` held, by `Stored::index`.
    pub held: [AtomicU64; 4],
    /// The link the mocap bridge's poses come on, and when it was last heard there.
    pub mocap_link: Mutex<Option<(usize, Instant)>>,
    /// PX4's ESC telemetry (ESC_STATUS), for the writer's dead-motor check.
    pub esc: Mutex<EscReadings>,
}

impl Shared {
    /// The store's stamp gate uses the receive clock of `clock`.
    pub fn new(clock: Clock) -> Self {
        Self {
            latest: Mutex::new(Latest::new(clock)),
            decode_errors: AtomicU64::new(0),
            last_imu_stamp: AtomicU64::new(u64::MAX),
            link_ticks: AtomicU64::new(0),
            rejected_unsigned: AtomicU64::new(0),
            rejected_bad_signature: AtomicU64::new(0),
            rejected_replay: AtomicU64::new(0),
            rejected_system: AtomicU64::new(0),
            rejected_link: AtomicU64::new(0),
            held: std::array::from_fn(|_| AtomicU64::new(0)),
            mocap_link: Mutex::new(None),
            esc: Mutex::new(EscReadings::default()),
        }
    }

    pub fn rejections(&self) -> Rejections {
        let n = |a: &AtomicU64| a.load(Ordering::Relaxed);
        Rejections {
            unsigned: n(&self.rejected_unsigned),
            bad_signature: n(&self.rejected_bad_signature),
            replay: n(&self.rejected_replay),
            system: n(&self.rejected_system),
            wrong_link: n(&self.rejected_link),
            overtaken: n(&self.held[0]),
            ahead_of_clock: n(&self.held[1]),
            pose_jumps: n(&self.held[2]),
            attitude_jumps: n(&self.held[3]),
        }
    }

    pub fn esc(&self) -> std::sync::MutexGuard<'_, EscReadings> {
        // Every update is one assignment per channel: a poisoned lock is still usable.
        self.esc.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn latest(&self) -> std::sync::MutexGuard<'_, Latest> {
        // A panic while holding the lock cannot leave a half-written sample (every write is
        // one assignment), so a poisoned lock is still usable.
        self.latest.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// PX4's link: the first `--mavlink` (docs/px4.md). PX4's identity is believed on no
/// other, whoever speaks first.
pub(crate) const PX4_LINK: usize = 0;
/// The mocap bridge's poses belong to the link they come on; they may move to another
/// link once none came on it for this long (a forged first pose on the wrong link does
/// not lock the bridge out for the run).
pub(crate) const MOCAP_REBIND_SILENCE: Duration = Duration::from_millis(500);

/// Repeated IMU stamps (the frozen pre-arm state) make at most one tick per this interval.
pub(crate) const REPEAT_TICK_INTERVAL: Duration = Duration::from_millis(15);

/// Which frames may move a daemon link's reply peer: PX4's (our system, component 1) and
/// the allowed ground stations' (any component), with a key only verified unless the
/// operator let that source send unsigned (`--allow-unsigned`). The mocap bridge and
/// anyone else never move it (docs/security.md). [`Rx`] judges each frame before it is
/// shown to the rule (`Link::with_judged_peer`).
pub(crate) fn peer_rule(me: Endpoint, allowed_systems: &[u8], signed: RequireSigned) -> PeerRule {
    let px4 = PeerSender {
        system: me.system,
        component: Some(MAV_COMP_ID_AUTOPILOT1),
        unsigned: !signed.px4,
    };
    let gcs = allowed_systems.iter().map(|&system| PeerSender {
        system,
        component: None,
        unsigned: !signed.gcs,
    });
    PeerRule::Senders(std::iter::once(px4).chain(gcs).collect())
}

/// How long a link's reply peer must have been silent before another address takes it
/// (`link::Peers::hold_while_heard`): on PX4's link a fraction of a second (PX4 streams at
/// 50-250 Hz; a forged PX4 frame does not divert the motor stream while PX4 speaks), on
/// the ground-station links two of a ground station's 1 Hz heartbeats.
pub(crate) fn peer_hold(link: usize) -> Duration {
    if link == PX4_LINK {
        Duration::from_millis(300)
    } else {
        Duration::from_secs(2)
    }
}

/// Per-task state of [`Rx::run`] that [`Rx::route`] updates.
struct Lanes {
    last_repeat: Option<Instant>,
    held_warn: RateLimited,
}

pub(crate) struct Rx {
    pub index: usize,
    pub link: Arc<Link>,
    pub shared: Arc<Shared>,
    pub events: mpsc::Sender<Event>,
    pub me: Endpoint,
    pub mocap_system: u8,
    pub clock: Clock,
    /// `Clock::Pose`: the tick source a stored mocap pose ticks.
    pub pose_clock: Option<Arc<PoseClock>>,
    /// Ground-station messages must be signed with the links' key (the links have one and
    /// the operator did not `--allow-unsigned gcs`).
    pub require_signed: bool,
    /// Systems whose COMMAND_LONG / SET_POSITION_TARGET_LOCAL_NED are accepted.
    pub allowed_systems: Vec<u8>,
    /// PX4's / the mocap bridge's frames must be verified (the links have a key).
    pub sources_signed: RequireSigned,
    /// Where the core's PX4 events (its armed state and command ACKs) come from.
    pub px4_events: Px4Events,
}

/// The backend that carries PX4's armed state and command ACKs to the core: with
/// [`Px4Events::Mavlink`] they are PX4's HEARTBEAT and COMMAND_ACK on this link; with
/// [`Px4Events::Dds`] they come from DDS (`dds.rs`), and PX4's MAVLink ones, which the
/// MAVLink telemetry port still sends, are not forwarded (one source for each).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Px4Events {
    Mavlink,
    Dds,
}

/// Why a frame was dropped before it reached the snapshot task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Refusal {
    Unsigned,
    BadSignature,
    Replay,
    System,
    /// PX4's or the mocap bridge's identity on another link than its own.
    WrongLink,
}

impl Refusal {
    const ALL: [Refusal; 5] = [
        Refusal::Unsigned,
        Refusal::BadSignature,
        Refusal::Replay,
        Refusal::System,
        Refusal::WrongLink,
    ];

    fn index(self) -> usize {
        self as usize
    }

    fn reason(self) -> &'static str {
        match self {
            Refusal::Unsigned => "unsigned, a signing key is set",
            Refusal::BadSignature => "bad signature",
            Refusal::Replay => "replayed signature timestamp",
            Refusal::System => "system not in --allow-system",
            Refusal::WrongLink => "PX4's or the mocap bridge's id on another link than its own",
        }
    }
}

/// The MAVLink name of a refused frame's message, for the log line.
fn refused_name(msg: &MavMessage) -> &'static str {
    match msg {
        MavMessage::COMMAND_LONG(_) => "a COMMAND_LONG",
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) => "a SET_POSITION_TARGET_LOCAL_NED",
        MavMessage::HEARTBEAT(_) => "a ground-station HEARTBEAT",
        _ => "a signed frame",
    }
}

impl Rx {
    pub async fn run(self) {
        let mut decode_warn = RateLimited::new(Duration::from_secs(1));
        let mut io_warn = RateLimited::new(Duration::from_secs(1));
        let mut peer_warn = RateLimited::new(Duration::from_secs(1));
        let mut auth_warn = Refusal::ALL.map(|_| RateLimited::new(Duration::from_secs(1)));
        let mut lanes = Lanes {
            last_repeat: None,
            held_warn: RateLimited::new(Duration::from_secs(1)),
        };
        let mut peer_moves = self.link.peer_changes();
        loop {
            let frame = match self.link.recv_frame().await {
                Ok(r) => r,
                Err(LinkError::Closed) => {
                    tracing::warn!("link {}: closed by the peer", self.index);
                    return;
                }
                Err(e) => {
                    if let Some(n) = io_warn.due(Instant::now()) {
                        tracing::warn!("link {}: receive error: {e} (+{n} suppressed)", self.index);
                    }
                    tokio::time::sleep(Duration::from_millis(10)).await;
                    continue;
                }
            };
            let (header, signature) = (frame.header, frame.signature);
            let msg = &frame.message;
            let received = Instant::now();
            let moves = self.link.peer_changes();
            if moves != peer_moves {
                peer_moves = moves;
                if let (Some(change), Some(_)) =
                    (self.link.last_peer_change(), peer_warn.due(received))
                {
                    let ev = Event::Input(Input::PeerMoved {
                        link: self.index,
                        to: change.to,
                        moves,
                    });
                    if self.events.send(ev).await.is_err() {
                        return;
                    }
                }
            }
            // Authentication before decoding: a refused frame is counted as refused, never
            // as a decode error, and never echoed.
            if let Some(why) = self.refuse(&header, msg, signature, received) {
                self.count(why);
                if let Some(n) = auth_warn[why.index()].due(received) {
                    tracing::warn!(
                        "link {}: dropped {} from {}/{}: {} (+{n} suppressed)",
                        self.index,
                        refused_name(msg),
                        header.system_id,
                        header.component_id,
                        why.reason()
                    );
                }
                continue;
            }
            if !self.uses(&header, msg) {
                if self.index != PX4_LINK && self.allowed_systems.contains(&header.system_id) {
                    self.link.judge_peer(&frame, PeerVerdict::Listener);
                }
                continue;
            }
            match link::decode(&header, msg) {
                Ok(inbound) => {
                    // Judged good (identity, signature, decoded content): only now may
                    // the frame's sender become the link's reply peer.
                    if let Some(verdict) = self.peer_verdict(&header, msg) {
                        self.link.judge_peer(&frame, verdict);
                    }
                    if !self.route(&header, inbound, received, &mut lanes).await {
                        return;
                    }
                }
                Err(e) => {
                    self.shared.decode_errors.fetch_add(1, Ordering::Relaxed);
                    if let Some(n) = decode_warn.due(received) {
                        tracing::warn!(
                            "link {}: rejected a message from {}/{}: {e} (+{n} suppressed)",
                            self.index,
                            header.system_id,
                            header.component_id
                        );
                        let ev = Event::Input(Input::Malformed {
                            link: self.index,
                            from: Endpoint::new(header.system_id, header.component_id),
                            error: e,
                            suppressed: n,
                        });
                        if self.events.send(ev).await.is_err() {
                            return;
                        }
                    }
                }
            }
        }
    }

    /// Whether the target fields of a message name us (exact id or broadcast 0).
    fn addressed_to_me(&self, system: u8, component: u8) -> bool {
        (system == 0 || system == self.me.system)
            && (component == 0 || component == self.me.component)
    }

    /// Frames with a bad or replayed signature are dropped whatever they carry. Ground
    /// station messages addressed to us (COMMAND_LONG, SET_POSITION_TARGET_LOCAL_NED) and
    /// ground-station heartbeats must come from an allowed system and, with a key, be
    /// signed with it. Judged on the frame header and the message's addressing alone,
    /// before any field is decoded.
    fn refuse(
        &self,
        header: &MavHeader,
        msg: &MavMessage,
        signature: SignatureStatus,
        received: Instant,
    ) -> Option<Refusal> {
        match signature {
            SignatureStatus::Rejected => return Some(Refusal::BadSignature),
            SignatureStatus::Replayed => return Some(Refusal::Replay),
            SignatureStatus::Unsigned | SignatureStatus::Verified | SignatureStatus::Unchecked => {}
        }
        if let Some(why) = self.bind(header, msg, signature, received) {
            return Some(why);
        }
        let gated = match msg {
            MavMessage::COMMAND_LONG(d) => {
                self.addressed_to_me(d.target_system, d.target_component)
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) => {
                self.addressed_to_me(d.target_system, d.target_component)
            }
            // A spoofed ground-station heartbeat would hide a link loss (docs/safety.md).
            MavMessage::HEARTBEAT(d) => d.mavtype == MavType::MAV_TYPE_GCS,
            _ => false,
        };
        if !gated {
            return None;
        }
        if !self.allowed_systems.contains(&header.system_id) {
            return Some(Refusal::System);
        }
        if self.require_signed && signature != SignatureStatus::Verified {
            return Some(Refusal::Unsigned);
        }
        None
    }

    /// Each identity on its own link: PX4's frames only on [`PX4_LINK`], the mocap
    /// bridge's poses only on the link they come on, which may change after
    /// [`MOCAP_REBIND_SILENCE`] without a pose there (docs/security.md).
    fn bind(
        &self,
        header: &MavHeader,
        msg: &MavMessage,
        signature: SignatureStatus,
        received: Instant,
    ) -> Option<Refusal> {
        let verified = signature == SignatureStatus::Verified;
        if inbound::is_px4(header, self.me) {
            if self.sources_signed.px4 && !verified {
                return Some(Refusal::Unsigned);
            }
            return (self.index != PX4_LINK).then_some(Refusal::WrongLink);
        }
        if header.system_id != self.mocap_system
            || !matches!(msg, MavMessage::ODOMETRY(_) | MavMessage::ATT_POS_MOCAP(_))
        {
            return None;
        }
        if self.sources_signed.mocap && !verified {
            return Some(Refusal::Unsigned);
        }
        let mut bound = self
            .shared
            .mocap_link
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        if let Some((own, heard)) = *bound
            && own != self.index
        {
            if received.saturating_duration_since(heard) < MOCAP_REBIND_SILENCE {
                return Some(Refusal::WrongLink);
            }
            tracing::warn!(
                "link {}: the mocap bridge's poses now come on this link (none on link {own} for {:?})",
                self.index,
                MOCAP_REBIND_SILENCE
            );
        }
        *bound = Some((self.index, received));
        None
    }

    /// Whether a good frame's sender may become this link's reply peer: PX4 on its link
    /// (where nobody else does); an allowed ground station on another link when it
    /// commands or heartbeats as one (anything else it sends, `scratchteam status`'s
    /// heartbeat for one, makes it a listener: it hears the alerts and the telemetry, it
    /// does not take the replies). The mocap bridge and strangers never do. The link's
    /// peer rule applies on top.
    fn peer_verdict(&self, header: &MavHeader, msg: &MavMessage) -> Option<PeerVerdict> {
        if inbound::is_px4(header, self.me) {
            return Some(PeerVerdict::Move);
        }
        if !self.allowed_systems.contains(&header.system_id) {
            return None;
        }
        if self.index == PX4_LINK {
            return None;
        }
        let operator = match msg {
            MavMessage::COMMAND_LONG(_) | MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) => true,
            MavMessage::HEARTBEAT(d) => d.mavtype == MavType::MAV_TYPE_GCS,
            _ => false,
        };
        Some(if operator {
            PeerVerdict::Move
        } else {
            PeerVerdict::Listener
        })
    }

    /// Whether the daemon uses this message from this sender at all (anything else is
    /// ignored undecoded): PX4's messages, the mocap bridge's poses, what is addressed to
    /// us (commands, references, ACKs) and ground-station heartbeats (both past
    /// [`Rx::refuse`]).
    fn uses(&self, header: &MavHeader, msg: &MavMessage) -> bool {
        let from = Endpoint::new(header.system_id, header.component_id);
        match msg {
            _ if inbound::is_px4(header, self.me) => true,
            MavMessage::ODOMETRY(_) | MavMessage::ATT_POS_MOCAP(_) => {
                from.system == self.mocap_system
            }
            MavMessage::COMMAND_LONG(d) => {
                self.addressed_to_me(d.target_system, d.target_component)
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) => {
                self.addressed_to_me(d.target_system, d.target_component)
            }
            MavMessage::COMMAND_ACK(d) => self.addressed_to_me(d.target_system, d.target_component),
            MavMessage::HEARTBEAT(d) => d.mavtype == MavType::MAV_TYPE_GCS,
            _ => false,
        }
    }

    fn count(&self, why: Refusal) {
        let c = match why {
            Refusal::Unsigned => &self.shared.rejected_unsigned,
            Refusal::BadSignature => &self.shared.rejected_bad_signature,
            Refusal::Replay => &self.shared.rejected_replay,
            Refusal::System => &self.shared.rejected_system,
            Refusal::WrongLink => &self.shared.rejected_link,
        };
        c.fetch_add(1, Ordering::Relaxed);
    }

    /// Returns false when the snapshot task is gone.
    async fn route(
        &self,
        h: &MavHeader,
        inbound: Inbound,
        received: Instant,
        lanes: &mut Lanes,
    ) -> bool {
        if let Some(sample) = inbound::sensor_sample(h, &inbound, self.me, self.mocap_system) {
            let stored = sample.store(&mut self.shared.latest(), received);
            if let Some(k) = stored.index() {
                self.shared.held[k].fetch_add(1, Ordering::Relaxed);
                if stored != Stored::Overtaken
                    && let Some(n) = lanes.held_warn.due(received)
                {
                    tracing::warn!(
                        "link {}: held a sample from {}/{}: {} (+{n} suppressed)",
                        self.index,
                        h.system_id,
                        h.component_id,
                        stored.reason()
                    );
                }
            }
            let tick = match sample {
                // Every IMU stamp not refused as ahead of the clock ticks (a held one
                // too, so that lockstep never waits on a gate).
                Sample::Imu(s) if stored != Stored::AheadOfClock => {
                    self.link_tick(s.time_us, received, &mut lanes.last_repeat)
                }
                Sample::Mocap(_) if stored == Stored::Yes => self.pose_tick(received),
                _ => None,
            };
            return match tick {
                Some(ev) => self.events.send(ev).await.is_ok(),
                None => true,
            };
        }
        let event = match inbound {
            Inbound::Heartbeat(hb) if hb.mav_type == MAV_TYPE_GCS => {
                Some(Input::GcsHeartbeat { system: hb.system })
            }
            // Its armed flag is judged by the core (`failsafe::DisarmConfirm`), as DDS's.
            Inbound::Heartbeat(hb)
                if self.px4_events == Px4Events::Mavlink
                    && hb.autopilot == MAV_AUTOPILOT_PX4
                    && hb.component == MAV_COMP_ID_AUTOPILOT1
                    && hb.system == self.me.system =>
            {
                Some(Input::Px4Heartbeat {
                    link: self.index,
                    hb,
                })
            }
            Inbound::EscRpm(e) if inbound::is_px4(h, self.me) => {
                self.shared.esc().put(e.first, e.rpm, received);
                None
            }
            Inbound::Reference(r) if r.is_for(self.me) => Some(Input::Reference(r)),
            Inbound::Command(c) if c.is_for(self.me) => Some(Input::Command {
                link: self.index,
                cmd: c,
            }),
            Inbound::CommandAck(a)
                if self.px4_events == Px4Events::Mavlink && a.is_for(self.me) =>
            {
                Some(Input::Ack(a))
            }
            _ => None,
        };
        match event {
            Some(input) => self.events.send(Event::Input(input)).await.is_ok(),
            None => true,
        }
    }

    /// `Clock::Pose`: a tick for a stored mocap pose, at its receive instant (unless the
    /// last tick was too recent, `clock::PoseClock::on_pose`).
    fn pose_tick(&self, received: Instant) -> Option<Event> {
        self.pose_clock.as_ref()?.on_pose(received).map(Event::Tick)
    }

    /// `Clock::Link`: a tick for a new IMU stamp; a repeated stamp makes a non-fresh tick
    /// at most every [`REPEAT_TICK_INTERVAL`] (keeps the pre-flight stream alive while the
    /// shim is frozen at t = 0).
    fn link_tick(
        &self,
        stamp: u64,
        received: Instant,
        last_repeat: &mut Option<Instant>,
    ) -> Option<Event> {
        if self.clock != Clock::Link {
            return None;
        }
        let prev = self.shared.last_imu_stamp.swap(stamp, Ordering::Relaxed);
        let fresh = prev != stamp;
        let repeat_due = last_repeat
            .is_none_or(|t| received.saturating_duration_since(t) >= REPEAT_TICK_INTERVAL);
        if !fresh && !repeat_due {
            return None;
        }
        *last_repeat = Some(received);
        Some(Event::Tick(Tick {
            index: self.shared.link_ticks.fetch_add(1, Ordering::Relaxed),
            deadline: received,
            lateness: Duration::ZERO,
            time_us: stamp,
            fresh,
            by_pose: false,
        }))
    }
}
