//! The acceptance rule: what the daemon does with each received MAVLink frame, judged before
//! anything in it is believed (docs/security.md, "Inputs: each identity on its link").
//!
//! [`Rule::judge`] looks at the frame's header, signature status and addressing, never at a
//! decoded field: a bad or replayed signature is refused whatever the frame carries; PX4's
//! identity is believed only on [`PX4_LINK`], the mocap bridge's poses only on the link
//! they come on ([`MocapBinding`]); each source the set-up signs must be verified; ground
//! station commands, references and heartbeats must come from an allowed system. A frame
//! the daemon does not use is dropped undecoded. Only a frame that passed and decoded may
//! move a link's reply peer ([`Verdict::Decode`]'s `peer`), and [`Rule::route`] says what
//! it becomes: a sensor sample for the inbound gates, or the core's input.
//!
//! The daemon's receive tasks (`crates/daemon/src/rx.rs`) are this rule plus the socket,
//! the counters and the log; the adversary of [`crate::core`] drives the same rule on a
//! fake clock with frames of every kind.

use std::time::{Duration, Instant};

use link::mav::{MavHeader, MavMessage, MavType};
use link::{
    EscRpm, Inbound, MAV_AUTOPILOT_PX4, MAV_COMP_ID_AUTOPILOT1, MAV_TYPE_GCS, PeerRule, PeerSender,
    PeerVerdict, SignatureStatus,
};

use crate::core::Input;
use crate::inbound::{self, Sample};
use crate::options::RequireSigned;
use link::Endpoint;

/// PX4's link: the first `--mavlink` (docs/px4.md). PX4's identity is believed on no
/// other, whoever speaks first.
pub const PX4_LINK: usize = 0;

/// The mocap bridge's poses belong to the link they come on; they may move to another
/// link once none came on it for this long (a forged first pose on the wrong link does
/// not lock the bridge out for the run).
pub const MOCAP_REBIND_SILENCE: Duration = Duration::from_millis(500);

/// Why a frame was dropped before anything in it was used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    Unsigned,
    BadSignature,
    Replay,
    System,
    /// PX4's or the mocap bridge's identity on another link than its own.
    WrongLink,
}

impl Refusal {
    pub const ALL: [Refusal; 5] = [
        Refusal::Unsigned,
        Refusal::BadSignature,
        Refusal::Replay,
        Refusal::System,
        Refusal::WrongLink,
    ];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn reason(self) -> &'static str {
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
pub fn refused_name(msg: &MavMessage) -> &'static str {
    match msg {
        MavMessage::COMMAND_LONG(_) => "a COMMAND_LONG",
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) => "a SET_POSITION_TARGET_LOCAL_NED",
        MavMessage::HEARTBEAT(_) => "a ground-station HEARTBEAT",
        _ => "a signed frame",
    }
}

/// The backend that carries PX4's armed state and command ACKs to the core: with
/// [`Px4Source::Mavlink`] they are PX4's HEARTBEAT and COMMAND_ACK on its link; with
/// [`Px4Source::Dds`] they come from DDS, and PX4's MAVLink ones, which the MAVLink
/// telemetry port still sends, are not used (one source for each).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Px4Source {
    Mavlink,
    Dds,
}

/// The link the mocap bridge's poses come on and when a pose was last taken there: one for
/// all the links of the daemon.
#[derive(Debug, Clone, Copy, Default)]
pub struct MocapBinding(Option<(usize, Instant)>);

impl MocapBinding {
    /// A pose of the bridge on `link` at `received`: taken (and the binding moved to
    /// `link` after [`MOCAP_REBIND_SILENCE`] without a pose on the old one), or refused.
    fn bind(&mut self, link: usize, received: Instant) -> Result<(), Refusal> {
        if let Some((own, heard)) = self.0
            && own != link
        {
            if received.saturating_duration_since(heard) < MOCAP_REBIND_SILENCE {
                return Err(Refusal::WrongLink);
            }
            tracing::warn!(
                "link {link}: the mocap bridge's poses now come on this link (none on link {own} for {MOCAP_REBIND_SILENCE:?})"
            );
        }
        self.0 = Some((link, received));
        Ok(())
    }
}

/// What to do with one received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Dropped and counted, never decoded or echoed.
    Refused(Refusal),
    /// Not used: dropped undecoded. `listener`: an allowed ground station's other traffic
    /// (`scratchteam status`'s heartbeat): its sender may hear the link's alerts.
    Unused { listener: bool },
    /// Decode it. When it decodes, `peer` (if any) is what its sender may be to the link's
    /// reply peer; a frame that does not decode moves nothing.
    Decode { peer: Option<PeerVerdict> },
}

/// What a judged, decoded frame becomes.
#[derive(Debug, Clone)]
pub enum Routed {
    /// A sensor sample for the inbound gates ([`Sample::store`]).
    Sample(Sample),
    /// An input of the core.
    Input(Input<'static>),
    /// PX4's ESC telemetry, for the dead-motor check.
    Esc(EscRpm),
    /// Nothing the daemon uses from this sender.
    Nothing,
}

/// The acceptance rule of one daemon (every link applies it with its index).
#[derive(Debug, Clone)]
pub struct Rule {
    /// The daemon's own identity; PX4 is `(me.system, 1)`.
    pub me: Endpoint,
    pub mocap_system: u8,
    /// Systems whose COMMAND_LONG / SET_POSITION_TARGET_LOCAL_NED / GCS heartbeat count.
    pub allowed_systems: Vec<u8>,
    /// The sources whose frames must be verified (the links have a key and the operator
    /// did not opt the source out).
    pub signed: RequireSigned,
    pub px4_source: Px4Source,
}

impl Rule {
    /// The verdict on a frame received on `link` at `received` (the mocap binding is the
    /// daemon's, shared by its links).
    pub fn judge(
        &self,
        link: usize,
        header: &MavHeader,
        msg: &MavMessage,
        signature: SignatureStatus,
        mocap: &mut MocapBinding,
        received: Instant,
    ) -> Verdict {
        if let Some(why) = self.refuse(link, header, msg, signature, mocap, received) {
            return Verdict::Refused(why);
        }
        if !self.uses(header, msg) {
            let listener = link != PX4_LINK && self.allowed_systems.contains(&header.system_id);
            return Verdict::Unused { listener };
        }
        Verdict::Decode {
            peer: self.peer_verdict(link, header, msg),
        }
    }

    /// Frames with a bad or replayed signature are dropped whatever they carry. Ground
    /// station messages addressed to us (COMMAND_LONG, SET_POSITION_TARGET_LOCAL_NED) and
    /// ground-station heartbeats must come from an allowed system and, with a key, be
    /// signed with it. Judged on the frame header and the message's addressing alone,
    /// before any field is decoded.
    fn refuse(
        &self,
        link: usize,
        header: &MavHeader,
        msg: &MavMessage,
        signature: SignatureStatus,
        mocap: &mut MocapBinding,
        received: Instant,
    ) -> Option<Refusal> {
        match signature {
            SignatureStatus::Rejected => return Some(Refusal::BadSignature),
            SignatureStatus::Replayed => return Some(Refusal::Replay),
            SignatureStatus::Unsigned | SignatureStatus::Verified | SignatureStatus::Unchecked => {}
        }
        if let Some(why) = self.bind(link, header, msg, signature, mocap, received) {
            return Some(why);
        }
        if !self.is_ground_station_message(msg) {
            return None;
        }
        if !self.allowed_systems.contains(&header.system_id) {
            return Some(Refusal::System);
        }
        if self.signed.gcs && signature != SignatureStatus::Verified {
            return Some(Refusal::Unsigned);
        }
        None
    }

    /// Each identity on its own link: PX4's frames only on [`PX4_LINK`], the mocap
    /// bridge's poses only on the link they come on ([`MocapBinding`]).
    fn bind(
        &self,
        link: usize,
        header: &MavHeader,
        msg: &MavMessage,
        signature: SignatureStatus,
        mocap: &mut MocapBinding,
        received: Instant,
    ) -> Option<Refusal> {
        let verified = signature == SignatureStatus::Verified;
        if inbound::is_px4(header, self.me) {
            if self.signed.px4 && !verified {
                return Some(Refusal::Unsigned);
            }
            return (link != PX4_LINK).then_some(Refusal::WrongLink);
        }
        if header.system_id != self.mocap_system
            || !matches!(msg, MavMessage::ODOMETRY(_) | MavMessage::ATT_POS_MOCAP(_))
        {
            return None;
        }
        if self.signed.mocap && !verified {
            return Some(Refusal::Unsigned);
        }
        mocap.bind(link, received).err()
    }

    /// Whether a good frame's sender may become this link's reply peer: PX4 on its link
    /// (where nobody else does); an allowed ground station on another link when it
    /// commands or heartbeats as one (anything else it sends, `scratchteam status`'s
    /// heartbeat for one, makes it a listener: it hears the alerts and the telemetry, it
    /// does not take the replies). The mocap bridge and strangers never do. The link's
    /// peer rule ([`Rule::peer_rule`]) applies on top.
    fn peer_verdict(
        &self,
        link: usize,
        header: &MavHeader,
        msg: &MavMessage,
    ) -> Option<PeerVerdict> {
        if inbound::is_px4(header, self.me) {
            return Some(PeerVerdict::Move);
        }
        if !self.allowed_systems.contains(&header.system_id) || link == PX4_LINK {
            return None;
        }
        Some(if self.is_ground_station_message(msg) {
            PeerVerdict::Move
        } else {
            PeerVerdict::Listener
        })
    }

    /// What only a ground station sends the daemon: a command or a reference addressed
    /// to us, or a ground-station heartbeat (a spoofed one would hide a link loss,
    /// docs/safety.md). These need an allowed system and, with a key, its signature.
    fn is_ground_station_message(&self, msg: &MavMessage) -> bool {
        match msg {
            MavMessage::COMMAND_LONG(d) => self.me.is_target(d.target_system, d.target_component),
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) => {
                self.me.is_target(d.target_system, d.target_component)
            }
            MavMessage::HEARTBEAT(d) => d.mavtype == MavType::MAV_TYPE_GCS,
            _ => false,
        }
    }

    /// Whether the daemon uses this message from this sender at all (anything else is
    /// ignored undecoded): PX4's messages (its ACKs among them: the core waits for no one
    /// else's, and anyone else's would reach it unsigned with a key), the mocap bridge's
    /// poses, and what a ground station sends (past [`Rule::refuse`]).
    fn uses(&self, header: &MavHeader, msg: &MavMessage) -> bool {
        match msg {
            _ if inbound::is_px4(header, self.me) => true,
            MavMessage::ODOMETRY(_) | MavMessage::ATT_POS_MOCAP(_) => {
                header.system_id == self.mocap_system
            }
            _ => self.is_ground_station_message(msg),
        }
    }

    /// What a frame judged [`Verdict::Decode`] and decoded into `inbound` becomes on `link`.
    pub fn route(&self, link: usize, h: &MavHeader, inbound: Inbound) -> Routed {
        if let Some(sample) = inbound::sensor_sample(h, &inbound, self.me, self.mocap_system) {
            return Routed::Sample(sample);
        }
        let mavlink_px4 = self.px4_source == Px4Source::Mavlink;
        match inbound {
            Inbound::Heartbeat(hb) if hb.mav_type == MAV_TYPE_GCS => {
                Routed::Input(Input::GcsHeartbeat { system: hb.system })
            }
            // Its armed flag is judged by the core (`failsafe::DisarmConfirm`), as DDS's.
            Inbound::Heartbeat(hb)
                if mavlink_px4
                    && hb.autopilot == MAV_AUTOPILOT_PX4
                    && hb.component == MAV_COMP_ID_AUTOPILOT1
                    && hb.system == self.me.system =>
            {
                Routed::Input(Input::Px4Heartbeat { link, hb })
            }
            Inbound::EscRpm(e) if inbound::is_px4(h, self.me) => Routed::Esc(e),
            Inbound::Reference(r) if r.is_for(self.me) => Routed::Input(Input::Reference(r)),
            Inbound::Command(c) if c.is_for(self.me) => {
                Routed::Input(Input::Command { link, cmd: c })
            }
            Inbound::CommandAck(a) if mavlink_px4 && a.is_for(self.me) => {
                Routed::Input(Input::Ack(a))
            }
            _ => Routed::Nothing,
        }
    }

    /// Which frames may move a link's reply peer: PX4's (our system, component 1) and the
    /// allowed ground stations' (any component), with a key only verified unless the
    /// operator let that source send unsigned (`--allow-unsigned`). The mocap bridge and
    /// anyone else never move it (docs/security.md). The receiver judges each frame
    /// ([`Rule::judge`]) before it is shown to the rule.
    pub fn peer_rule(&self) -> PeerRule {
        let px4 = PeerSender {
            system: self.me.system,
            component: Some(MAV_COMP_ID_AUTOPILOT1),
            unsigned: !self.signed.px4,
        };
        let gcs = self.allowed_systems.iter().map(|&system| PeerSender {
            system,
            component: None,
            unsigned: !self.signed.gcs,
        });
        PeerRule::Senders(std::iter::once(px4).chain(gcs).collect())
    }
}

/// How long a link's reply peer must have been silent before another address takes it
/// (`link::Peers::hold_while_heard`): on PX4's link a fraction of a second (PX4 streams at
/// 50-250 Hz; a forged PX4 frame does not divert the motor stream while PX4 speaks), on
/// the ground-station links two of a ground station's 1 Hz heartbeats.
pub fn peer_hold(link: usize) -> Duration {
    if link == PX4_LINK {
        Duration::from_millis(300)
    } else {
        Duration::from_secs(2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use link::mav;

    const ME: Endpoint = Endpoint::new(1, 191);

    fn rule(signed: bool) -> Rule {
        Rule {
            me: ME,
            mocap_system: 200,
            allowed_systems: vec![255],
            signed: RequireSigned {
                px4: signed,
                mocap: signed,
                gcs: signed,
            },
            px4_source: Px4Source::Mavlink,
        }
    }

    fn header(system_id: u8, component_id: u8) -> MavHeader {
        MavHeader {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    fn ack_to_me() -> MavMessage {
        MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
            command: mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: ME.system,
            target_component: ME.component,
            ..Default::default()
        })
    }

    fn arm_command(target_component: u8) -> MavMessage {
        MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            command: mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            target_system: ME.system,
            target_component,
            ..Default::default()
        })
    }

    fn pose() -> MavMessage {
        MavMessage::ATT_POS_MOCAP(mav::ATT_POS_MOCAP_DATA::default())
    }

    /// The frame adversary's first find: with a key, an unsigned ACK from anyone but PX4
    /// reached the core. ACKs are PX4's only.
    #[test]
    fn acks_are_taken_from_px4_only() {
        let (r, t) = (rule(true), Instant::now());
        let mut m = MocapBinding::default();
        let judge = |h: MavHeader, sig, m: &mut MocapBinding| {
            r.judge(PX4_LINK, &h, &ack_to_me(), sig, m, t)
        };
        for from in [
            header(255, 190),
            header(200, 1),
            header(1, 191),
            header(7, 1),
        ] {
            assert_eq!(
                judge(from, SignatureStatus::Unsigned, &mut m),
                Verdict::Unused { listener: false },
                "{from:?}"
            );
        }
        assert!(matches!(
            judge(header(1, 1), SignatureStatus::Verified, &mut m),
            Verdict::Decode {
                peer: Some(PeerVerdict::Move)
            }
        ));
        assert_eq!(
            judge(header(1, 1), SignatureStatus::Unsigned, &mut m),
            Verdict::Refused(Refusal::Unsigned)
        );
    }

    #[test]
    fn px4_is_believed_on_its_link_only() {
        let (r, t) = (rule(false), Instant::now());
        let mut m = MocapBinding::default();
        let hb = MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA::default());
        let on = |link, m: &mut MocapBinding| {
            r.judge(link, &header(1, 1), &hb, SignatureStatus::Unsigned, m, t)
        };
        assert!(matches!(on(PX4_LINK, &mut m), Verdict::Decode { .. }));
        assert_eq!(on(1, &mut m), Verdict::Refused(Refusal::WrongLink));
    }

    #[test]
    fn commands_need_an_allowed_system_its_signature_and_our_address() {
        let (r, t) = (rule(true), Instant::now());
        let mut m = MocapBinding::default();
        let judge = |h, msg: &MavMessage, sig, m: &mut MocapBinding| r.judge(1, &h, msg, sig, m, t);
        let ok = judge(
            header(255, 190),
            &arm_command(0),
            SignatureStatus::Verified,
            &mut m,
        );
        assert_eq!(
            ok,
            Verdict::Decode {
                peer: Some(PeerVerdict::Move)
            }
        );
        assert_eq!(
            judge(
                header(255, 190),
                &arm_command(191),
                SignatureStatus::Unsigned,
                &mut m
            ),
            Verdict::Refused(Refusal::Unsigned)
        );
        assert_eq!(
            judge(
                header(254, 190),
                &arm_command(191),
                SignatureStatus::Verified,
                &mut m
            ),
            Verdict::Refused(Refusal::System)
        );
        assert_eq!(
            judge(
                header(255, 190),
                &arm_command(191),
                SignatureStatus::Replayed,
                &mut m
            ),
            Verdict::Refused(Refusal::Replay)
        );
        // Someone else's command is not ours to judge.
        assert_eq!(
            judge(
                header(254, 190),
                &arm_command(1),
                SignatureStatus::Unsigned,
                &mut m
            ),
            Verdict::Unused { listener: false }
        );
    }

    /// The bridge's poses bind the first link they come on; another link takes them only
    /// after 0.5 s without a pose on it, and a pose refused for its signature binds nothing.
    #[test]
    fn the_mocap_binding_moves_only_after_silence_and_never_on_a_refused_pose() {
        let r = rule(true);
        let t0 = Instant::now();
        let at = |ms| t0 + Duration::from_millis(ms);
        let mut m = MocapBinding::default();
        let mut judge =
            |link, sig, ms| r.judge(link, &header(200, 1), &pose(), sig, &mut m, at(ms));
        assert_eq!(
            judge(0, SignatureStatus::Unsigned, 0),
            Verdict::Refused(Refusal::Unsigned)
        );
        assert!(matches!(
            judge(1, SignatureStatus::Verified, 1),
            Verdict::Decode { peer: None }
        ));
        assert_eq!(
            judge(2, SignatureStatus::Verified, 400),
            Verdict::Refused(Refusal::WrongLink)
        );
        assert!(matches!(
            judge(2, SignatureStatus::Verified, 502),
            Verdict::Decode { .. }
        ));
        assert_eq!(
            judge(1, SignatureStatus::Verified, 600),
            Verdict::Refused(Refusal::WrongLink)
        );
    }
}
