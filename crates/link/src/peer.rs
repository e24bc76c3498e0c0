//! Where a `udpin` link sends: the reply peer, and which received frames may move it.
//!
//! A `udpin` link has no address of its own to send to; it answers a sender. Which sender
//! is a safety question: the PX4 link's peer is where the motor commands go, the ground
//! station link's peer is where ACKs and "motors off" go. So the peer is pinned by
//! identity and authentication ([`PeerRule`]): it moves only on a frame that passes the
//! rule, and a frame that does not pass never changes where anything goes. A `udpout:`
//! (or serial, TCP) link has a fixed peer that never moves. docs/security.md has the rule
//! and the threat model.
//!
//! Pure state: [`Peers::observe_as`] takes the frame's sender, signature status, the
//! receiver's verdict and the receive instant; the transport calls it for every frame its
//! receiver judged good. No socket and no clock here: the decision crate's adversary drives
//! the same state on a fake clock.

use std::collections::HashSet;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use crate::signing::SignatureStatus;
use crate::types::Endpoint;

/// At most this many recently authenticated peers are remembered.
pub const MAX_RECENT_PEERS: usize = 8;

/// An identity whose frames may move the peer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerSender {
    pub system: u8,
    /// `None`: any component of `system`.
    pub component: Option<u8>,
    /// Whether an unsigned frame of this identity may move the peer of a link that has a
    /// key. Never once a verified frame of it has been seen on the link (an identity that
    /// signs is held to signing). Without a key every frame is unsigned and this is moot.
    pub unsigned: bool,
}

impl PeerSender {
    fn matches(&self, from: Endpoint) -> bool {
        self.system == from.system && self.component.is_none_or(|c| c == from.component)
    }
}

/// Which frames may move a `udpin` link's peer. A frame with a rejected or replayed
/// signature never does.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum PeerRule {
    /// Any sender; with a key only a verified frame (the default).
    #[default]
    AnySender,
    /// Only these identities (see [`PeerSender::unsigned`]).
    Senders(Vec<PeerSender>),
}

/// A receiver's verdict on a frame it judged good (identity, signature, decoded content),
/// for [`Peers::observe_as`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerVerdict {
    /// A good frame of the link's own party: its sender may become the reply peer.
    Move,
    /// A good frame of a listener: its sender hears alerts, it does not take the replies.
    Listener,
}

/// A move of the peer from one socket address to another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerChange {
    pub from: SocketAddr,
    pub to: SocketAddr,
    /// The identity of the frame that moved it.
    pub sender: Endpoint,
    pub signature: SignatureStatus,
}

/// The peer state of one link.
#[derive(Debug)]
pub struct Peers {
    rule: PeerRule,
    has_key: bool,
    /// A `udpout:` peer: never moves.
    fixed: bool,
    current: Option<SocketAddr>,
    changes: u64,
    last_change: Option<PeerChange>,
    /// Authenticated senders' addresses with the instant last heard, newest last.
    recent: Vec<(SocketAddr, Instant)>,
    /// Identities seen with a verified signature on this link.
    signers: HashSet<Endpoint>,
    /// With `Some(hold)`: the peer moves to another address only once the current one
    /// has passed the rule for none of its frames for `hold` ([`Peers::hold_while_heard`]).
    hold: Option<Duration>,
    /// When the current peer last passed the rule.
    current_heard: Option<Instant>,
}

/// What [`Peers::observe_as`] made of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Observed {
    /// The frame may not move the peer.
    Refused,
    /// It may; the peer stays (same address, or a fixed peer).
    Kept,
    /// The first peer of a `udpin` link.
    First(SocketAddr),
    /// The peer moved.
    Moved(PeerChange),
}

impl Peers {
    pub fn new(fixed: Option<SocketAddr>, has_key: bool) -> Self {
        Self {
            rule: PeerRule::AnySender,
            has_key,
            fixed: fixed.is_some(),
            current: fixed,
            changes: 0,
            last_change: None,
            recent: Vec::new(),
            signers: HashSet::new(),
            hold: None,
            current_heard: None,
        }
    }

    /// The peer stays while it is heard: a frame from another address moves it only when
    /// the current peer sent no frame that passed the rule for `hold`. A forged frame,
    /// even one the rule cannot tell from the party's own, does not divert the replies
    /// while the party speaks; a party that restarts on a new port is followed after
    /// `hold`.
    pub fn hold_while_heard(&mut self, hold: Duration) {
        self.hold = Some(hold);
    }

    pub fn set_rule(&mut self, rule: PeerRule) {
        self.rule = rule;
    }

    pub fn current(&self) -> Option<SocketAddr> {
        self.current
    }

    pub fn changes(&self) -> u64 {
        self.changes
    }

    pub fn last_change(&self) -> Option<PeerChange> {
        self.last_change
    }

    /// Whether a frame from `sender` with `signature` may move the peer.
    fn may_move(&mut self, sender: Endpoint, signature: SignatureStatus) -> bool {
        let unsigned_ok = match signature {
            SignatureStatus::Rejected | SignatureStatus::Replayed => return false,
            SignatureStatus::Verified => {
                self.signers.insert(sender);
                None
            }
            SignatureStatus::Unsigned | SignatureStatus::Unchecked => {
                Some(!self.signers.contains(&sender))
            }
        };
        let identity_unsigned = match &self.rule {
            PeerRule::AnySender => !self.has_key,
            PeerRule::Senders(list) => match list.iter().find(|s| s.matches(sender)) {
                Some(s) => !self.has_key || s.unsigned,
                None => return false,
            },
        };
        match unsigned_ok {
            None => true,
            Some(not_a_signer) => not_a_signer && identity_unsigned,
        }
    }

    /// One parsed frame from `addr`, claiming `sender`.
    #[cfg(test)]
    pub fn observe(
        &mut self,
        addr: SocketAddr,
        sender: Endpoint,
        signature: SignatureStatus,
        now: Instant,
    ) -> Observed {
        self.observe_as(addr, sender, signature, now, true)
    }

    /// [`Peers::observe`], but with `moves` false the frame (when it passes the rule) only
    /// makes `addr` a recent peer, never the current one: a listener that may hear the
    /// link's alerts and telemetry but not take its replies.
    pub fn observe_as(
        &mut self,
        addr: SocketAddr,
        sender: Endpoint,
        signature: SignatureStatus,
        now: Instant,
        moves: bool,
    ) -> Observed {
        if !self.may_move(sender, signature) {
            return Observed::Refused;
        }
        self.recent.retain(|(a, _)| *a != addr);
        if self.recent.len() == MAX_RECENT_PEERS {
            self.recent.remove(0);
        }
        self.recent.push((addr, now));
        if self.fixed || !moves {
            return Observed::Kept;
        }
        if self.current == Some(addr) {
            self.current_heard = Some(now);
        }
        if let (Some(hold), Some(heard), Some(current)) =
            (self.hold, self.current_heard, self.current)
            && current != addr
            && now.saturating_duration_since(heard) < hold
        {
            return Observed::Kept;
        }
        self.current_heard = Some(now);
        match self.current.replace(addr) {
            None => Observed::First(addr),
            Some(old) if old == addr => Observed::Kept,
            Some(old) => {
                let change = PeerChange {
                    from: old,
                    to: addr,
                    sender,
                    signature,
                };
                self.changes += 1;
                self.last_change = Some(change);
                Observed::Moved(change)
            }
        }
    }

    /// The addresses of authenticated senders heard within `within` before `now`, newest
    /// first.
    pub fn recent(&self, now: Instant, within: Duration) -> Vec<SocketAddr> {
        self.recent
            .iter()
            .rev()
            .filter(|(_, t)| now.saturating_duration_since(*t) <= within)
            .map(|(a, _)| *a)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use SignatureStatus::*;

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    const PX4: Endpoint = Endpoint::new(1, 1);
    const STRANGER: Endpoint = Endpoint::new(9, 9);

    fn px4_rule(unsigned: bool) -> PeerRule {
        PeerRule::Senders(vec![PeerSender {
            system: 1,
            component: Some(1),
            unsigned,
        }])
    }

    #[test]
    fn without_a_key_only_the_listed_identity_moves_the_peer() {
        let now = Instant::now();
        let mut p = Peers::new(None, false);
        p.set_rule(px4_rule(true));
        assert_eq!(
            p.observe(addr(1), STRANGER, Unsigned, now),
            Observed::Refused
        );
        assert_eq!(p.current(), None);
        assert_eq!(
            p.observe(addr(1), PX4, Unsigned, now),
            Observed::First(addr(1))
        );
        assert_eq!(
            p.observe(addr(2), STRANGER, Unsigned, now),
            Observed::Refused
        );
        assert_eq!(
            p.observe(addr(2), Endpoint::new(1, 191), Unchecked, now),
            Observed::Refused
        );
        assert_eq!(p.current(), Some(addr(1)));
        let Observed::Moved(c) = p.observe(addr(2), PX4, Unsigned, now) else {
            panic!("moves on PX4's identity")
        };
        assert_eq!((c.from, c.to), (addr(1), addr(2)));
        assert_eq!(p.changes(), 1);
    }

    #[test]
    fn with_a_key_only_verified_frames_move_it_and_a_signer_stays_one() {
        let now = Instant::now();
        let mut p = Peers::new(None, true);
        assert_eq!(p.observe(addr(1), PX4, Unsigned, now), Observed::Refused);
        assert_eq!(p.observe(addr(1), PX4, Rejected, now), Observed::Refused);
        assert_eq!(p.observe(addr(1), PX4, Replayed, now), Observed::Refused);
        assert_eq!(
            p.observe(addr(1), PX4, Verified, now),
            Observed::First(addr(1))
        );

        // An identity allowed unsigned moves it unsigned, until it has signed once.
        let mut q = Peers::new(None, true);
        q.set_rule(px4_rule(true));
        assert_eq!(
            q.observe(addr(1), PX4, Unsigned, now),
            Observed::First(addr(1))
        );
        assert!(matches!(
            q.observe(addr(2), PX4, Verified, now),
            Observed::Moved(_)
        ));
        assert_eq!(q.observe(addr(3), PX4, Unsigned, now), Observed::Refused);
        assert_eq!(q.current(), Some(addr(2)));
    }

    #[test]
    fn a_fixed_peer_never_moves_and_recent_peers_are_the_authenticated_ones() {
        let t0 = Instant::now();
        let mut p = Peers::new(Some(addr(5)), true);
        assert_eq!(p.observe(addr(1), STRANGER, Verified, t0), Observed::Kept);
        assert_eq!(
            p.observe(addr(2), STRANGER, Unsigned, t0),
            Observed::Refused
        );
        let t1 = t0 + Duration::from_secs(3);
        assert_eq!(p.observe(addr(3), PX4, Verified, t1), Observed::Kept);
        assert_eq!(p.current(), Some(addr(5)));
        assert_eq!(p.recent(t1, Duration::from_secs(5)), vec![addr(3), addr(1)]);
        assert_eq!(p.recent(t1, Duration::from_secs(1)), vec![addr(3)]);
        for k in 0..20 {
            p.observe(addr(100 + k), PX4, Verified, t1);
        }
        assert_eq!(p.recent(t1, Duration::from_secs(1)).len(), MAX_RECENT_PEERS);
    }
}
