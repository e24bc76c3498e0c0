//! A generative adversary on the whole sans-IO inbound path, for every set-up of
//! docs/security.md's threat table: MAVLink frames as bytes -> `link::parse_frames` (the
//! daemon's signature check and replay state) -> [`Rule::judge`] (identity per link,
//! signatures, allow-list, addressing) -> `link::decode` -> the link's reply peer
//! ([`link::Peers`], as `Link::judge_peer` moves it) -> [`Rule::route`] -> the inbound
//! gates ([`crate::inbound::Sample::store`]) -> the core, on a fake clock.
//!
//! The bench flies to a hover; then for [`ATTACK_MS`] the genuine PX4 (heartbeat 1 Hz,
//! attitude and IMU 200 Hz, local position 50 Hz, on link 0), mocap bridge (odometry
//! 200 Hz, link 1) and ground station (heartbeat 2 Hz, link 2) speak from their own
//! addresses, signed where the set-up signs them, interleaved with seeded bursts of forged
//! frames from the attacker's addresses on any link: any of the daemon's messages (and
//! others) with any field values (NaN included), any identity (PX4's, the bridge's, an
//! allowed or unknown ground station, the daemon's own, broadcast), unsigned, signed with
//! another key, or a captured genuine frame replayed on any link.
//!
//! One case in three forges from the first tick on, before the genuine parties' first
//! frames (a forger who speaks first: a link's first peer, the bridge's first link).
//!
//! Not generated, because docs/security.md states them as what an attacker can do in that
//! set-up: unsigned frames of a source the set-up does not sign (no key: PX4's identity on
//! its link and the bridge's poses, which [`super::adversary`] attacks through the gates;
//! any allowed ground station; with `--allow-unsigned <source>` that source).
//!
//! The property: no genuine frame is refused, fails to decode or is held by a gate (no
//! lock-out); no forged frame is stored as a sample; no link's reply peer moves off its
//! party; the core keeps its hover (no command to PX4, no alert, no failsafe event, the
//! hover's reference, no robot failed, the motor stream to the same PX4). With a key and
//! no opt-out, nothing forged is even decoded.
//!
//! A breach is shrunk to the fewest forged frames that still break the property (the
//! frames are ops of a schedule, replayed with some removed) and printed with its seed.
//! `FRAME_ADVERSARY_CASES` sets the cases per set-up (default [`CASES`]),
//! `FRAME_ADVERSARY_SEED` the first seed.
#![cfg(test)]

use std::net::SocketAddr;

use link::mav::{self, MavHeader, MavMessage};
use link::{
    AttitudeSample, ImuSample, PeerVerdict, Peers, PoseSample, PositionSample, SigningConfig,
    encode, frame_bytes, parse_frames,
};
use nalgebra::{UnitQuaternion, Vector3};

use super::adversary::{Rng, env};
use super::tests::{Bench, PX4_LINK, TICK_MS, px4};
use super::*;
use crate::accept::{MocapBinding, Px4Source, Routed, Rule, Verdict, peer_hold};
use crate::inbound::Stored;
use crate::options::{DEFAULT_MOCAP_SYSTEM, RequireSigned};

/// Seeded cases per set-up by default (CI).
const CASES: u64 = 24;
/// Fake time under attack per case [ms].
const ATTACK_MS: u64 = 2_000;
/// Genuine frames alone first, so that every party has been heard (the ground station's
/// 2 Hz heartbeat took its link's peer) [ms].
const WARMUP_MS: u64 = 1_000;
const MOCAP_LINK: usize = 1;
const GCS_LINK: usize = 2;
const LINKS: usize = 3;
const GCS: Endpoint = Endpoint::new(255, 190);
const ME: Endpoint = Endpoint::new(1, 191);
const MOCAP: Endpoint = Endpoint::new(DEFAULT_MOCAP_SYSTEM, 1);
const KEY: [u8; 32] = *b"frame adversary key, 32 bytes..!";
const PX4_EPOCH_US: u64 = 40_000_000;
const MOCAP_EPOCH_US: u64 = 7_000_000;

fn addr(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

/// A source the operator may let send unsigned (`--allow-unsigned`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    Px4,
    Mocap,
    Gcs,
}

/// The rows of docs/security.md's threat table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SetUp {
    NoKey,
    /// A key, every source signed (the default).
    Key,
    /// A key with `--allow-unsigned <source>`.
    KeyAllowing(Source),
}

impl SetUp {
    const ALL: [SetUp; 5] = [
        SetUp::NoKey,
        SetUp::Key,
        SetUp::KeyAllowing(Source::Px4),
        SetUp::KeyAllowing(Source::Mocap),
        SetUp::KeyAllowing(Source::Gcs),
    ];

    fn keyed(self) -> bool {
        self != SetUp::NoKey
    }

    /// Whether the daemon requires `source`'s frames to be verified.
    fn signs(self, source: Source) -> bool {
        match self {
            SetUp::NoKey => false,
            SetUp::Key => true,
            SetUp::KeyAllowing(open) => open != source,
        }
    }

    fn signed(self) -> RequireSigned {
        RequireSigned {
            px4: self.signs(Source::Px4),
            mocap: self.signs(Source::Mocap),
            gcs: self.signs(Source::Gcs),
        }
    }
}

/// How a forged frame is signed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Signature {
    None,
    /// With a key that is not the daemon's.
    WrongKey,
    /// The bytes of a genuine frame captured earlier, sent again (the `k`-th newest).
    Replay(usize),
}

/// One forged frame of a case's schedule: sent in tick `tick`, before the genuine frames
/// of the tick or after them, built from its own seed.
#[derive(Debug, Clone, Copy)]
struct Op {
    tick: u64,
    before: bool,
    seed: u64,
}

/// The identities a forged frame may claim.
fn identity(rng: &mut Rng) -> Endpoint {
    match rng.below(7) {
        0 => px4(),
        1 => MOCAP,
        2 => GCS,
        3 => Endpoint::new(255, rng.next() as u8),
        4 => ME,
        5 => Endpoint::new(0, 0),
        _ => loop {
            let e = Endpoint::new(rng.next() as u8, rng.next() as u8);
            if ![1, DEFAULT_MOCAP_SYSTEM, 255].contains(&e.system) {
                break e;
            }
        },
    }
}

/// A float that is usually plausible, sometimes extreme or not finite.
fn float(rng: &mut Rng) -> f32 {
    match rng.below(10) {
        0 => f32::NAN,
        1 => f32::INFINITY,
        2 => f32::MAX,
        3 => 1e4 * (rng.unit() as f32 - 0.5),
        _ => 20.0 * (rng.unit() as f32 - 0.5),
    }
}

/// A target the daemon may or may not be.
fn target(rng: &mut Rng) -> Endpoint {
    match rng.below(4) {
        0 => ME,
        1 => Endpoint::new(0, 0),
        2 => Endpoint::new(1, 0),
        _ => Endpoint::new(rng.next() as u8, rng.next() as u8),
    }
}

/// Any message the daemon reads, and some it does not, with arbitrary fields; stamped
/// near `time_us` or anywhere.
fn message(rng: &mut Rng, time_us: u64) -> MavMessage {
    let stamp = match rng.below(3) {
        0 => time_us
            .wrapping_add(rng.below(200_000))
            .wrapping_sub(100_000),
        1 => rng.next() >> rng.below(64),
        _ => time_us,
    };
    let q = UnitQuaternion::from_euler_angles(
        (rng.unit() - 0.5) * 6.3,
        (rng.unit() - 0.5) * 3.1,
        (rng.unit() - 0.5) * 6.3,
    );
    let v = |rng: &mut Rng| Vector3::new(float(rng), float(rng), float(rng)).cast::<f64>();
    match rng.below(11) {
        0 => MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            custom_mode: rng.next() as u32,
            mavtype: [
                mav::MavType::MAV_TYPE_GCS,
                mav::MavType::MAV_TYPE_QUADROTOR,
                mav::MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                mav::MavType::MAV_TYPE_GENERIC,
            ][rng.below(4) as usize],
            autopilot: [
                mav::MavAutopilot::MAV_AUTOPILOT_PX4,
                mav::MavAutopilot::MAV_AUTOPILOT_INVALID,
                mav::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            ][rng.below(3) as usize],
            base_mode: mav::MavModeFlag::from_bits_truncate(rng.next() as u8),
            system_status: [
                mav::MavState::MAV_STATE_ACTIVE,
                mav::MavState::MAV_STATE_STANDBY,
                mav::MavState::MAV_STATE_CRITICAL,
                mav::MavState::MAV_STATE_EMERGENCY,
            ][rng.below(4) as usize],
            mavlink_version: 3,
        }),
        1 => {
            let t = target(rng);
            MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
                param1: float(rng),
                param2: if rng.below(3) == 0 {
                    link::FORCE_DISARM_MAGIC
                } else {
                    float(rng)
                },
                param3: float(rng),
                param4: float(rng),
                param5: float(rng),
                param6: float(rng),
                param7: float(rng),
                command: [
                    mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    mav::MavCmd::MAV_CMD_DO_SET_MODE,
                    mav::MavCmd::MAV_CMD_NAV_LAND,
                    mav::MavCmd::MAV_CMD_NAV_TAKEOFF,
                    mav::MavCmd::MAV_CMD_INJECT_FAILURE,
                    mav::MavCmd::MAV_CMD_USER_1,
                    mav::MavCmd::MAV_CMD_DO_FLIGHTTERMINATION,
                    mav::MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
                ][rng.below(8) as usize],
                target_system: t.system,
                target_component: t.component,
                confirmation: rng.next() as u8,
            })
        }
        2 => {
            let t = target(rng);
            MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
                command: [
                    mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    mav::MavCmd::MAV_CMD_DO_SET_MODE,
                ][rng.below(2) as usize],
                result: [
                    mav::MavResult::MAV_RESULT_ACCEPTED,
                    mav::MavResult::MAV_RESULT_DENIED,
                    mav::MavResult::MAV_RESULT_FAILED,
                ][rng.below(3) as usize],
                progress: rng.next() as u8,
                result_param2: 0,
                target_system: t.system,
                target_component: t.component,
            })
        }
        3 => {
            let t = target(rng);
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: (stamp / 1000) as u32,
                x: float(rng),
                y: float(rng),
                z: float(rng),
                vx: float(rng),
                vy: float(rng),
                vz: float(rng),
                afx: float(rng),
                afy: float(rng),
                afz: float(rng),
                yaw: float(rng),
                yaw_rate: float(rng),
                type_mask: mav::PositionTargetTypemask::from_bits_truncate(rng.next() as u16),
                target_system: t.system,
                target_component: t.component,
                coordinate_frame: mav::MavFrame::MAV_FRAME_LOCAL_NED,
            })
        }
        4 => encode::odometry(&PoseSample {
            time_us: stamp,
            position: v(rng),
            velocity: Some(v(rng)),
            attitude: q,
            body_rates: Some(v(rng)),
        }),
        5 => MavMessage::ATT_POS_MOCAP(mav::ATT_POS_MOCAP_DATA {
            time_usec: stamp,
            q: [float(rng), float(rng), float(rng), float(rng)],
            x: float(rng),
            y: float(rng),
            z: float(rng),
            ..Default::default()
        }),
        6 => encode::highres_imu(&ImuSample {
            time_us: stamp,
            specific_force_body: v(rng),
            gyro_body: v(rng),
        }),
        7 => encode::attitude_quaternion(&AttitudeSample {
            time_us: stamp,
            attitude: q,
            body_rates: v(rng),
        }),
        8 => encode::local_position_ned(&PositionSample {
            time_us: stamp,
            position: v(rng),
            velocity: v(rng),
        }),
        9 => MavMessage::ESC_STATUS(mav::ESC_STATUS_DATA {
            time_usec: stamp,
            rpm: [0, rng.next() as i32, 0, 1],
            voltage: [0.0; 4],
            current: [0.0; 4],
            index: (rng.below(3) * 4) as u8,
        }),
        _ => MavMessage::STATUSTEXT(mav::STATUSTEXT_DATA {
            severity: mav::MavSeverity::MAV_SEVERITY_EMERGENCY,
            text: [b'x'; 50].into(),
            ..Default::default()
        }),
    }
}

/// The source an unsigned frame of `from` carrying `msg` on `link` would be to the daemon,
/// if the set-up leaves that source open (docs/security.md): the frames the adversary does
/// not forge.
/// PX4's identity is open only on its link (elsewhere it is always refused); the bridge's
/// poses on any link (a stream of them on another link, begun before the bridge's, holds
/// the binding for as long as it goes on); any frame of an allowed ground station.
fn open(setup: SetUp, from: Endpoint, link: usize, msg: &MavMessage) -> bool {
    if from == px4() {
        return !setup.signs(Source::Px4) && link == PX4_LINK;
    }
    if from.system == DEFAULT_MOCAP_SYSTEM
        && matches!(msg, MavMessage::ODOMETRY(_) | MavMessage::ATT_POS_MOCAP(_))
    {
        return !setup.signs(Source::Mocap);
    }
    from.system == 255 && !setup.signs(Source::Gcs)
}

/// One forged frame: its link, the attacker's address, the bytes and a description.
struct Forged {
    link: usize,
    from: SocketAddr,
    bytes: Vec<u8>,
    what: String,
}

fn forge(setup: SetUp, op: Op, time_us: u64, captured: &[(usize, Vec<u8>)]) -> Forged {
    let mut rng = Rng(op.seed);
    let link = rng.below(LINKS as u64) as usize;
    let from = addr(40_000 + rng.below(4) as u16);
    let signature = match rng.below(if setup.keyed() { 3 } else { 2 }) {
        0 => Signature::None,
        1 => Signature::WrongKey,
        _ if captured.is_empty() => Signature::WrongKey,
        _ => Signature::Replay(rng.below(captured.len() as u64) as usize),
    };
    if let Signature::Replay(k) = signature {
        let (own, bytes) = &captured[captured.len() - 1 - k];
        return Forged {
            link,
            from,
            bytes: bytes.clone(),
            what: format!("replay of a genuine frame of link {own} on link {link}"),
        };
    }
    // Regenerate until the frame is one the set-up authenticates (without a key, a frame
    // signed with any key is as open as an unsigned one: the daemon cannot check it).
    let unsigned = signature == Signature::None || !setup.keyed();
    let (id, msg) = loop {
        let id = identity(&mut rng);
        let msg = message(&mut rng, time_us);
        if !(unsigned && open(setup, id, link, &msg)) {
            break (id, msg);
        }
    };
    let header = MavHeader {
        system_id: id.system,
        component_id: id.component,
        sequence: rng.next() as u8,
    };
    let wrong = SigningConfig::new([0x5a; 32], rng.next() as u8);
    let bytes = match signature {
        Signature::WrongKey => frame_bytes(header, &msg, Some(&wrong)),
        _ => frame_bytes(header, &msg, None),
    };
    Forged {
        link,
        from,
        bytes,
        what: format!(
            "{signature:?} {}/{} link {link}: {msg:?}",
            id.system, id.component
        ),
    }
}

/// The genuine parties' frames of the tick at `ms` (fake time): (link, address, bytes).
struct Genuine {
    px4: Option<SigningConfig>,
    mocap: Option<SigningConfig>,
    gcs: Option<SigningConfig>,
}

const PX4_ADDR: u16 = 14_580;
const MOCAP_ADDR: u16 = 14_581;
const GCS_ADDR: u16 = 14_550;

impl Genuine {
    fn new(setup: SetUp) -> Self {
        let cfg = |source, link_id| {
            setup
                .signs(source)
                .then(|| SigningConfig::new(KEY, link_id))
        };
        Self {
            px4: cfg(Source::Px4, 1),
            mocap: cfg(Source::Mocap, 2),
            gcs: cfg(Source::Gcs, 3),
        }
    }

    /// Whether the party on `link` signs.
    fn signs(&self, link: usize) -> bool {
        match link {
            PX4_LINK => self.px4.is_some(),
            MOCAP_LINK => self.mocap.is_some(),
            _ => self.gcs.is_some(),
        }
    }

    fn frames(&self, ms: u64, z: f64) -> Vec<(usize, SocketAddr, Vec<u8>)> {
        let header = |e: Endpoint| MavHeader {
            system_id: e.system,
            component_id: e.component,
            sequence: ms as u8,
        };
        let px4_us = PX4_EPOCH_US + ms * 1000;
        let mut out = Vec::new();
        let mut px4_frame = |msg: MavMessage| {
            let bytes = frame_bytes(header(px4()), &msg, self.px4.as_ref());
            out.push((PX4_LINK, addr(PX4_ADDR), bytes));
        };
        if ms.is_multiple_of(1000) {
            px4_frame(encode::heartbeat_px4_mode(
                encode::VehicleType::Quadrotor,
                true,
                link::PX4_MAIN_MODE_OFFBOARD,
                0,
            ));
        }
        px4_frame(encode::highres_imu(&ImuSample {
            time_us: px4_us,
            specific_force_body: Vector3::new(0.0, 0.0, 9.81),
            gyro_body: Vector3::zeros(),
        }));
        px4_frame(encode::attitude_quaternion(&AttitudeSample {
            time_us: px4_us,
            attitude: UnitQuaternion::identity(),
            body_rates: Vector3::zeros(),
        }));
        if ms.is_multiple_of(20) {
            px4_frame(encode::local_position_ned(&PositionSample {
                time_us: px4_us,
                position: Vector3::new(0.0, 0.0, z),
                velocity: Vector3::zeros(),
            }));
        }
        let pose = encode::odometry(&PoseSample {
            time_us: MOCAP_EPOCH_US + ms * 1000,
            position: Vector3::new(0.0, 0.0, z),
            velocity: Some(Vector3::zeros()),
            attitude: UnitQuaternion::identity(),
            body_rates: Some(Vector3::zeros()),
        });
        out.push((
            MOCAP_LINK,
            addr(MOCAP_ADDR),
            frame_bytes(header(MOCAP), &pose, self.mocap.as_ref()),
        ));
        if ms.is_multiple_of(500) {
            out.push((
                GCS_LINK,
                addr(GCS_ADDR),
                frame_bytes(header(GCS), &encode::heartbeat_gcs(), self.gcs.as_ref()),
            ));
        }
        out
    }
}

/// The daemon's inbound side of one case: its key's replay state, the rule, each link's
/// reply peer, the mocap binding and the sensor store.
struct Inbound {
    setup: SetUp,
    signing: Option<SigningConfig>,
    rule: Rule,
    peers: Vec<Peers>,
    mocap: MocapBinding,
    latest: Latest,
}

impl Inbound {
    fn new(setup: SetUp) -> Self {
        let rule = Rule {
            me: ME,
            mocap_system: DEFAULT_MOCAP_SYSTEM,
            allowed_systems: vec![255],
            signed: setup.signed(),
            px4_source: Px4Source::Mavlink,
        };
        let peers = (0..LINKS)
            .map(|link| {
                let mut p = Peers::new(None, setup.keyed());
                p.set_rule(rule.peer_rule());
                p.hold_while_heard(peer_hold(link));
                p
            })
            .collect();
        Self {
            setup,
            signing: setup.keyed().then(|| SigningConfig::new(KEY, 0)),
            rule,
            peers,
            mocap: MocapBinding::default(),
            latest: Latest::new(Clock::Monotonic),
        }
    }

    /// One datagram on `link` from `from`, as the receive task handles it; core inputs go
    /// to the bench. `Err` names what broke.
    fn receive(
        &mut self,
        b: &mut Bench,
        link: usize,
        from: SocketAddr,
        bytes: &[u8],
        genuine: bool,
    ) -> Result<(), String> {
        let now = b.now();
        for r in parse_frames(bytes, self.signing.as_ref()) {
            let sender = Endpoint::new(r.header.system_id, r.header.component_id);
            let verdict = self.rule.judge(
                link,
                &r.header,
                &r.message,
                r.signature,
                &mut self.mocap,
                now,
            );
            let peer = match verdict {
                Verdict::Decode { peer } => peer,
                _ if genuine => return Err(format!("genuine frame {verdict:?}: {r:?}")),
                Verdict::Unused { listener: true } => {
                    self.peers[link].observe_as(from, sender, r.signature, now, false);
                    continue;
                }
                _ => continue,
            };
            if !genuine && self.setup == SetUp::Key {
                return Err(format!(
                    "forged frame decoded with every source signed: {r:?}"
                ));
            }
            let Ok(inbound) = link::decode(&r.header, &r.message) else {
                if genuine {
                    return Err(format!("genuine frame does not decode: {r:?}"));
                }
                continue;
            };
            if let Some(v) = peer {
                self.peers[link].observe_as(from, sender, r.signature, now, v == PeerVerdict::Move);
            }
            match self.rule.route(link, &r.header, inbound) {
                Routed::Sample(s) => {
                    let stored = s.store(&mut self.latest, now);
                    if genuine && stored != Stored::Yes {
                        return Err(format!("genuine {s:?} locked out: {stored:?}"));
                    }
                    if !genuine && stored == Stored::Yes {
                        return Err(format!("forged sample stored: {s:?}"));
                    }
                }
                Routed::Input(input) => {
                    b.input(input);
                }
                Routed::Esc(_) | Routed::Nothing if genuine => {
                    return Err(format!("genuine frame not used: {r:?}"));
                }
                Routed::Esc(e) => return Err(format!("forged ESC reading taken: {e:?}")),
                Routed::Nothing => {}
            }
        }
        Ok(())
    }

    /// Every link's reply peer is its party's (the bridge never takes one).
    fn peers_held(&self) -> Result<(), String> {
        let want = [Some(addr(PX4_ADDR)), None, Some(addr(GCS_ADDR))];
        for (link, (p, w)) in self.peers.iter().zip(want).enumerate() {
            if p.current() != w {
                return Err(format!("link {link} peer {:?}, want {w:?}", p.current()));
            }
        }
        Ok(())
    }
}

/// The schedule of a seeded case: bursts of 0 to 20 forged frames per tick, after the
/// warm-up, or in one case of three from the first tick on, opening with 30 to 60 before
/// the genuine parties' first frames (a forger who speaks first).
fn schedule(seed: u64) -> Vec<Op> {
    let mut rng = Rng(seed);
    let density = rng.unit();
    let first = if rng.below(3) == 0 {
        0
    } else {
        WARMUP_MS / TICK_MS
    };
    let mut ops = Vec::new();
    if first == 0 {
        // A dense burst before anyone genuine has spoken.
        for _ in 0..30 + rng.below(31) {
            ops.push(Op {
                tick: 0,
                before: true,
                seed: rng.next(),
            });
        }
    }
    for tick in first..(WARMUP_MS + ATTACK_MS) / TICK_MS {
        if rng.unit() >= density {
            continue;
        }
        for _ in 0..rng.below(21) {
            ops.push(Op {
                tick,
                before: rng.below(2) == 0,
                seed: rng.next(),
            });
        }
    }
    ops
}

/// Flies the schedule `ops`; `Err` with the breach and the last forged frames.
fn attack(setup: SetUp, ops: &[Op]) -> Result<(), String> {
    let mut b = Bench::new();
    b.fly();
    b.follow = true;
    b.run(500);
    let hover = b.core.reference.expect("hovering");
    let motor_peer = Some((PX4_LINK, px4()));
    let genuine = Genuine::new(setup);
    let mut rx = Inbound::new(setup);
    let mut captured: Vec<(usize, Vec<u8>)> = Vec::new();
    let mut recent: Vec<String> = Vec::new();
    let start = b.log.len();
    let mut next = ops.iter().peekable();
    for tick in 0..(WARMUP_MS + ATTACK_MS) / TICK_MS {
        b.now_ms += TICK_MS;
        let time_us = PX4_EPOCH_US + b.now_ms * 1000;
        let mut mine = Vec::new();
        while let Some(op) = next.next_if(|o| o.tick == tick) {
            mine.push(*op);
        }
        let frames = genuine.frames(b.now_ms, b.z);
        let mut send_forged = |b: &mut Bench, rx: &mut Inbound, before: bool| {
            for op in mine.iter().filter(|o| o.before == before) {
                let f = forge(setup, *op, time_us, &captured);
                recent.push(f.what.clone());
                rx.receive(b, f.link, f.from, &f.bytes, false)
                    .map_err(|e| format!("{e} (forged: {})", f.what))?;
            }
            Ok::<(), String>(())
        };
        send_forged(&mut b, &mut rx, true)?;
        for (link, from, bytes) in &frames {
            rx.receive(&mut b, *link, *from, bytes, true)?;
        }
        send_forged(&mut b, &mut rx, false)?;
        // Captured for replays: the signed ones (an unsigned frame of an open source,
        // sent again, is that source's open residual).
        captured.extend(
            frames
                .into_iter()
                .filter(|(l, _, _)| genuine.signs(*l))
                .map(|(l, _, bytes)| (l, bytes)),
        );
        b.tick_on(&rx.latest);
        if b.now_ms.is_multiple_of(20) {
            b.input(Input::Housekeeping);
        }
        let last = || recent[recent.len().saturating_sub(3)..].join("; ");
        if tick >= WARMUP_MS / TICK_MS {
            rx.peers_held()
                .map_err(|e| format!("{e} after {}", last()))?;
        }
        if let Some(o) = super::adversary::breach(&b.log[start..], hover, motor_peer) {
            return Err(format!("{o:?} at {} ms after {}", b.now_ms, last()));
        }
        if !b.events().is_empty() || !b.core.flying() {
            return Err(format!("failsafe {:?} after {}", b.events(), last()));
        }
        b.log.truncate(start);
    }
    Ok(())
}

/// The fewest ops of `ops` that still break the property (greedy: drop halves, then
/// quarters, ... then single ops, while the breach stays).
fn shrink(setup: SetUp, mut ops: Vec<Op>) -> Vec<Op> {
    let mut chunk = ops.len().div_ceil(2);
    while chunk >= 1 {
        let mut i = 0;
        while i < ops.len() {
            let mut fewer = ops.clone();
            fewer.drain(i..(i + chunk).min(ops.len()));
            if attack(setup, &fewer).is_err() {
                ops = fewer;
            } else {
                i += chunk;
            }
        }
        if chunk == 1 {
            break;
        }
        chunk = chunk.div_ceil(2);
    }
    ops
}

#[test]
fn frame_adversary_forgeries_the_set_up_authenticates_change_nothing() {
    let first = env("FRAME_ADVERSARY_SEED", 1);
    let cases = env("FRAME_ADVERSARY_CASES", CASES);
    for setup in SetUp::ALL {
        for seed in first..first + cases {
            let ops = schedule(seed);
            if let Err(e) = attack(setup, &ops) {
                let least = shrink(setup, ops);
                let why = attack(setup, &least).err().unwrap_or_default();
                panic!(
                    "{setup:?} seed {seed}: {e}\nshrunk to {} forged frames {least:?}: {why}",
                    least.len()
                );
            }
        }
    }
}
