//! The async MAVLink 2 [`Link`]: a transport (our UDP one, or rust-mavlink's serial/TCP
//! connection), our own sequence numbers, garbage-tolerant receive, optional signing with a
//! per-frame verification result ([`crate::signing`], framed by [`crate::wire`]), a reply
//! peer pinned by identity and authentication ([`crate::peer`]), and an optional `.tlog`
//! recorder.

use std::collections::HashSet;
use std::io;
use std::net::SocketAddr;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavMessage;
use mavlink::{
    AsyncMavConnection, MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message,
};

use crate::error::LinkError;
use crate::peer::{Observed, PeerChange, PeerRule, PeerVerdict};
use crate::signing::{SignatureStatus, Signing, SigningConfig};
use crate::tlog::TlogWriter;
use crate::types::Endpoint;
use crate::udp::{self, UdpTransport};
use crate::wire::{self, Received};

/// What carries a link's frames.
enum Transport {
    /// `udpin:` / `udpout:`: ours, one datagram parsed at a time (crate::udp).
    Udp(Box<UdpTransport>),
    /// Serial, TCP: rust-mavlink's connection (a fixed peer).
    Mav(Box<dyn AsyncMavConnection<MavMessage> + Sync + Send>),
}

/// A log line at most once per interval per cause, with the count of the ones left out.
#[derive(Debug)]
struct LogLimit {
    last: Option<Instant>,
    suppressed: u64,
}

/// The largest datagram [`Link::send_batch`] builds [bytes]: an Ethernet MTU of 1500 less
/// the IPv4 and UDP headers, so that a batch is never fragmented on a real network (a
/// MAVLink 2 frame is at most 280 bytes, so a batch holds at least five).
pub const MAX_BATCH_DATAGRAM: usize = 1472;

/// The interval of [`LogLimit`].
const LOG_INTERVAL: Duration = Duration::from_secs(1);

impl LogLimit {
    const fn new() -> Self {
        Self {
            last: None,
            suppressed: 0,
        }
    }

    /// `Some(left out since the last line)` when a line is due at `now`.
    fn due(&mut self, now: Instant) -> Option<u64> {
        match self.last {
            Some(t) if now.saturating_duration_since(t) < LOG_INTERVAL => {
                self.suppressed += 1;
                None
            }
            _ => {
                self.last = Some(now);
                Some(std::mem::take(&mut self.suppressed))
            }
        }
    }
}

/// An open MAVLink 2 link. All methods take `&self`, so one `Link` can be shared
/// (e.g. in an `Arc`) by a receiving task and a sending task.
pub struct Link {
    transport: Transport,
    me: Endpoint,
    /// Held from numbering and signing a frame until it is on the wire, so that frames of
    /// concurrent senders leave in the order of their sequence numbers and signature
    /// timestamps (a receiver refuses a signed frame older than the last one it accepted).
    send_order: tokio::sync::Mutex<()>,
    sequence: AtomicU8,
    signing: Option<Signing>,
    skipped: AtomicU64,
    tlog: Option<TlogWriter>,
    /// Rate limits of the log lines about peer moves and dropped frames.
    peer_log: Mutex<LogLimit>,
    drop_log: Mutex<LogLimit>,
    /// MAVLink 1 frames received (skipped), and the senders already logged.
    mavlink1: AtomicU64,
    mavlink1_senders: Mutex<HashSet<Endpoint>>,
    /// The receiver judges each frame and moves the peer itself ([`Link::judge_peer`]).
    judged_peer: bool,
}

impl Link {
    /// Open `address` in rust-mavlink's syntax (`udpin:0.0.0.0:14540`,
    /// `udpout:127.0.0.1:14540`, `tcpout:host:port`, `tcpin:...`,
    /// `serial:/dev/ttyAMA0:921600`) and send as `system_id`/`component_id`.
    pub async fn connect(
        address: &str,
        system_id: u8,
        component_id: u8,
    ) -> Result<Self, LinkError> {
        Self::connect_with(address, system_id, component_id, None).await
    }

    /// [`Link::connect`] with optional MAVLink 2 signing.
    pub async fn connect_with(
        address: &str,
        system_id: u8,
        component_id: u8,
        signing: Option<SigningConfig>,
    ) -> Result<Self, LinkError> {
        let failed = |source| LinkError::Connect {
            address: address.to_owned(),
            source,
        };
        let transport = match udp::parse_address(address) {
            Some((mode, at)) => Transport::Udp(Box::new(
                UdpTransport::open(mode, at, signing.is_some())
                    .await
                    .map_err(failed)?,
            )),
            None => {
                let mut conn = mavlink::connect_async::<MavMessage>(address)
                    .await
                    .map_err(failed)?;
                conn.set_protocol_version(MavlinkVersion::V2);
                conn.set_allow_recv_any_version(false);
                Transport::Mav(conn)
            }
        };
        Ok(Self {
            transport,
            me: Endpoint::new(system_id, component_id),
            send_order: tokio::sync::Mutex::new(()),
            sequence: AtomicU8::new(0),
            signing: signing.map(Signing),
            skipped: AtomicU64::new(0),
            tlog: None,
            peer_log: Mutex::new(LogLimit::new()),
            drop_log: Mutex::new(LogLimit::new()),
            mavlink1: AtomicU64::new(0),
            mavlink1_senders: Mutex::new(HashSet::new()),
            judged_peer: false,
        })
    }

    /// Record every frame this link sends and receives, as the raw bytes that go on and
    /// come off the wire (signature included), into `tlog`. Several links may share one
    /// writer (clones of it).
    pub fn record_to(mut self, tlog: TlogWriter) -> Self {
        self.tlog = Some(tlog);
        self
    }

    /// Which received frames may move this link's reply peer (`udpin` only; the default
    /// is [`PeerRule::AnySender`]: any sender, with a key only a verified frame).
    pub fn with_peer_rule(self, rule: PeerRule) -> Self {
        if let Transport::Udp(u) = &self.transport {
            u.peers().set_rule(rule);
        }
        self
    }

    /// The reply peer moves only when the receiver says so, after judging the whole frame
    /// (identity, signature, decoded content): [`Link::recv_frame`] no longer shows frames
    /// to the peer rule, [`Link::judge_peer`] does. The rule still applies on top.
    /// The peer also stays while it is heard: another address takes it only after the
    /// current one was silent for `hold` (`Peers::hold_while_heard`).
    pub fn with_judged_peer(mut self, hold: Duration) -> Self {
        self.judged_peer = true;
        if let Transport::Udp(u) = &self.transport {
            u.peers().hold_while_heard(hold);
        }
        self
    }

    /// A frame [`Link::recv_frame`] returned, judged good by the receiver: show it to the
    /// peer rule (on a UDP link), which may make its sender the reply peer (`Move`) or a
    /// recent one (`Listener`).
    pub fn judge_peer(&self, r: &Received, verdict: PeerVerdict) {
        if let (Transport::Udp(u), Some(from)) = (&self.transport, r.from) {
            self.observe_peer(u, from, r, verdict == PeerVerdict::Move);
        }
    }

    /// The telemetry log this link records to, if any.
    pub fn tlog(&self) -> Option<&TlogWriter> {
        self.tlog.as_ref()
    }

    /// The system/component id this link sends as.
    pub fn endpoint(&self) -> Endpoint {
        self.me
    }

    /// The local address of a UDP link (for `udpin:127.0.0.1:0`, the port it was given);
    /// `None` for serial and TCP.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::Udp(u) => u.local_addr().ok(),
            Transport::Mav(_) => None,
        }
    }

    /// Where [`Link::send`] sends on a UDP link: the fixed `udpout:` address, or the
    /// `udpin` peer (`None` until a frame allowed to set it arrived).
    pub fn peer(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::Udp(u) => u.peers().current(),
            Transport::Mav(_) => None,
        }
    }

    /// How often the `udpin` peer moved to another address (the first peer is not a move).
    pub fn peer_changes(&self) -> u64 {
        match &self.transport {
            Transport::Udp(u) => u.peers().changes(),
            Transport::Mav(_) => 0,
        }
    }

    /// The last move of the `udpin` peer.
    pub fn last_peer_change(&self) -> Option<PeerChange> {
        match &self.transport {
            Transport::Udp(u) => u.peers().last_change(),
            Transport::Mav(_) => None,
        }
    }

    /// The addresses of the senders heard within `within` whose frames passed the peer
    /// rule (authenticated, with a key), newest first; on serial and TCP, empty.
    pub fn recent_peers(&self, within: Duration) -> Vec<SocketAddr> {
        match &self.transport {
            Transport::Udp(u) => u.peers().recent(Instant::now(), within),
            Transport::Mav(_) => Vec::new(),
        }
    }

    /// Whether this link has a signing key.
    pub fn is_signing(&self) -> bool {
        self.signing.is_some()
    }

    /// Frames that were CRC-valid but skipped (undecodable payload, rejected signature, or
    /// unsigned while signing is required) since the link opened.
    pub fn skipped(&self) -> u64 {
        self.skipped.load(Ordering::Relaxed)
    }

    /// MAVLink 1 frames received since the link opened (counted in [`Link::skipped`] too):
    /// the links speak MAVLink 2 only, a MAVLink 1 frame is never acted on nor answered.
    pub fn mavlink1_frames(&self) -> u64 {
        self.mavlink1.load(Ordering::Relaxed)
    }

    /// Send one message as a MAVLink 2 frame with the next sequence number, signed if
    /// configured. Returns the bytes written: 0 on a `udpin` link that has no peer yet (it
    /// has nowhere to send to).
    pub async fn send(&self, msg: &MavMessage) -> Result<usize, LinkError> {
        self.send_frame(self.me, msg, None).await
    }

    /// [`Link::send`] with `from` in the frame header instead of the link's own endpoint:
    /// for a process that is two MAVLink components on one socket (the SITL shim's PX4
    /// face and mocap bridge), so that a peer gets each message once.
    pub async fn send_as(&self, from: Endpoint, msg: &MavMessage) -> Result<usize, LinkError> {
        self.send_frame(from, msg, None).await
    }

    /// Send one message to the peer and to every sender heard within `within` that passed
    /// the peer rule ([`Link::recent_peers`]): for what every authenticated ground station
    /// must see ("motors off"), not only the last one. One frame (one sequence number and
    /// signature timestamp), one datagram per address. Returns the number of addresses it
    /// went to. On serial and TCP, the same as [`Link::send`].
    pub async fn send_to_recent_peers(
        &self,
        msg: &MavMessage,
        within: Duration,
    ) -> Result<usize, LinkError> {
        self.send_frame(self.me, msg, Some(within)).await
    }

    /// Send several messages in order, each as its own MAVLink 2 frame (the next sequence
    /// number, signed if configured, `from` in its header), on a UDP link packed into as
    /// few datagrams of at most [`MAX_BATCH_DATAGRAM`] bytes as they fit in: one send, and
    /// one wake-up of the receiver, for a step's worth of messages instead of one per
    /// message. MAVLink over UDP allows several frames in one datagram (a frame never
    /// spans two); every MAVLink receiver reads them in order. On serial and TCP, the
    /// frames one after the other. Returns the bytes written: 0 on a `udpin` link that has
    /// no peer yet.
    pub async fn send_batch(&self, msgs: &[(Endpoint, &MavMessage)]) -> Result<usize, LinkError> {
        self.send_batch_within(msgs, None).await
    }

    /// [`Link::send_batch`] to the peer and to every sender heard within `within` that
    /// passed the peer rule, listeners included ([`Link::send_to_recent_peers`]): for
    /// telemetry every ground station and `status` listener is to see.
    pub async fn send_batch_to_recent_peers(
        &self,
        msgs: &[(Endpoint, &MavMessage)],
        within: Duration,
    ) -> Result<usize, LinkError> {
        self.send_batch_within(msgs, Some(within)).await
    }

    async fn send_batch_within(
        &self,
        msgs: &[(Endpoint, &MavMessage)],
        recent: Option<Duration>,
    ) -> Result<usize, LinkError> {
        let _order = self.send_order.lock().await;
        let u = match &self.transport {
            Transport::Udp(u) => u,
            Transport::Mav(conn) => {
                let mut sent = 0;
                for (from, msg) in msgs {
                    let raw = self.numbered(*from, msg);
                    sent += send_mav(conn.as_ref(), raw).await?;
                    self.record(raw.raw_bytes());
                }
                return Ok(sent);
            }
        };
        let current = u.peers().current();
        let mut to: Vec<SocketAddr> = current.into_iter().collect();
        if let Some(within) = recent {
            for a in self.recent_peers(within) {
                if !to.contains(&a) {
                    to.push(a);
                }
            }
        }
        if to.is_empty() {
            return Ok(0);
        }
        let mut datagram = Vec::with_capacity(MAX_BATCH_DATAGRAM);
        let mut sent = 0;
        for (from, msg) in msgs {
            let raw = self.numbered(*from, msg);
            let bytes = raw.raw_bytes();
            if !datagram.is_empty() && datagram.len() + bytes.len() > MAX_BATCH_DATAGRAM {
                for a in &to {
                    sent += u.send_to(&datagram, *a).await?;
                }
                datagram.clear();
            }
            datagram.extend_from_slice(bytes);
            self.record(bytes);
        }
        if !datagram.is_empty() {
            for a in &to {
                sent += u.send_to(&datagram, *a).await?;
            }
        }
        Ok(sent)
    }

    /// `msg` as the link's next frame, from `from`. Called with `send_order` held, so that
    /// frames leave in the order of their sequence numbers and signature timestamps.
    fn numbered(&self, from: Endpoint, msg: &MavMessage) -> MAVLinkV2MessageRaw {
        let header = MavHeader {
            system_id: from.system,
            component_id: from.component,
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
        };
        wire::serialize(header, msg, self.signing.as_ref())
    }

    /// A frame that went on the wire, into the tlog if there is one.
    fn record(&self, bytes: &[u8]) {
        if let Some(t) = &self.tlog {
            t.record(bytes);
        }
    }

    async fn send_frame(
        &self,
        from: Endpoint,
        msg: &MavMessage,
        recent: Option<Duration>,
    ) -> Result<usize, LinkError> {
        let _order = self.send_order.lock().await;
        let raw = self.numbered(from, msg);
        let bytes = raw.raw_bytes();
        let sent = match (&self.transport, recent) {
            (Transport::Udp(u), None) => u.send(bytes).await?,
            (Transport::Udp(u), Some(within)) => {
                let mut to = self.recent_peers(within);
                if let Some(p) = u.peers().current()
                    && !to.contains(&p)
                {
                    to.insert(0, p);
                }
                for addr in &to {
                    u.send_to(bytes, *addr).await?;
                }
                to.len()
            }
            (Transport::Mav(conn), _) => send_mav(conn.as_ref(), raw).await?,
        };
        // 0: a udpin link with no peer yet, nothing went on the wire.
        if sent > 0 {
            self.record(bytes);
        }
        Ok(sent)
    }

    /// The next CRC-valid, decodable MAVLink 2 frame with its signature status, including
    /// frames whose signature was rejected (the caller decides). Undecodable payloads
    /// (unknown message id, invalid enum value) are logged and skipped; this never panics
    /// on garbage input. On a UDP link the frame is shown to the peer rule, which may move
    /// the reply peer (a move is counted and logged as a warning).
    pub async fn recv_frame(&self) -> Result<Received, LinkError> {
        loop {
            let (raw, from) = match &self.transport {
                Transport::Udp(u) => {
                    let (raw, from) = u.recv_raw(&self.skipped).await?;
                    (raw, Some(from))
                }
                Transport::Mav(conn) => (self.recv_mav(conn.as_ref()).await?, None),
            };
            if let Some(t) = &self.tlog {
                t.record(wire::raw_bytes(&raw));
            }
            if let MAVLinkMessageRaw::V1(v1) = &raw {
                self.note_mavlink1(Endpoint::new(v1.system_id(), v1.component_id()));
            }
            match wire::receive_raw(&raw, self.signing.as_ref()) {
                Some(mut r) => {
                    r.from = from;
                    if let (Transport::Udp(u), Some(from), false) =
                        (&self.transport, from, self.judged_peer)
                    {
                        self.observe_peer(u, from, &r, true);
                    }
                    return Ok(r);
                }
                None => {
                    self.skipped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Counts a MAVLink 1 frame, and says so once per sender: a client that speaks
    /// MAVLink 1 (pymavlink without `MAVLINK20=1`) otherwise only sees its commands go
    /// unanswered.
    fn note_mavlink1(&self, sender: Endpoint) {
        self.mavlink1.fetch_add(1, Ordering::Relaxed);
        let first = self
            .mavlink1_senders
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(sender);
        if first {
            tracing::warn!(
                "MAVLink 1 frame from {}/{} ignored: the daemon speaks MAVLink 2 only \
                 (pymavlink: set MAVLINK20=1; MAVProxy: --mav20); further ones from it are \
                 counted, not logged",
                sender.system,
                sender.component
            );
        }
    }

    fn observe_peer(&self, u: &UdpTransport, from: SocketAddr, r: &Received, moves: bool) {
        let sender = Endpoint::new(r.header.system_id, r.header.component_id);
        let now = Instant::now();
        let observed = u.peers().observe_as(from, sender, r.signature, now, moves);
        // Only for a log line: a getsockname(2) per received frame is not free.
        let at = || {
            u.local_addr()
                .map_or_else(|_| "?".to_owned(), |a| a.to_string())
        };
        match observed {
            Observed::First(to) => tracing::info!(
                "MAVLink link {}: peer {to} ({}/{}, {:?})",
                at(),
                sender.system,
                sender.component,
                r.signature
            ),
            Observed::Moved(c) => {
                let due = self
                    .peer_log
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .due(now);
                if let Some(n) = due {
                    tracing::warn!(
                        "MAVLink link {}: peer moved from {} to {} on a frame from {}/{} ({:?}); {} moves so far (+{n} not logged)",
                        at(),
                        c.from,
                        c.to,
                        c.sender.system,
                        c.sender.component,
                        c.signature,
                        u.peers().changes()
                    );
                }
            }
            Observed::Kept | Observed::Refused => {}
        }
    }

    /// The next frame of a rust-mavlink connection (serial, TCP); unreadable ones counted.
    async fn recv_mav(
        &self,
        conn: &(dyn AsyncMavConnection<MavMessage> + Sync + Send),
    ) -> Result<MAVLinkMessageRaw, LinkError> {
        loop {
            match conn.recv_raw().await {
                Ok(raw) => return Ok(raw),
                Err(mavlink::error::MessageReadError::Io(e)) => {
                    return Err(if e.kind() == io::ErrorKind::UnexpectedEof {
                        LinkError::Closed
                    } else {
                        LinkError::Io(e)
                    });
                }
                Err(e) => {
                    tracing::debug!("skipping unreadable MAVLink frame: {e}");
                    self.skipped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// The next accepted message: like [`Link::recv_frame`], but frames with a rejected
    /// signature or a replayed timestamp are dropped, and so are unsigned frames when
    /// signing is configured without `accept_unsigned`.
    pub async fn recv(&self) -> Result<(MavHeader, MavMessage), LinkError> {
        loop {
            let r = self.recv_frame().await?;
            let accept = match (r.signature, &self.signing) {
                (SignatureStatus::Rejected | SignatureStatus::Replayed, _) => false,
                (SignatureStatus::Unsigned, Some(s)) => s.accepts_unsigned(),
                _ => true,
            };
            if accept {
                return Ok((r.header, r.message));
            }
            self.skipped.fetch_add(1, Ordering::Relaxed);
            let due = self
                .drop_log
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .due(Instant::now());
            if let Some(n) = due {
                tracing::warn!(
                    "dropping {} from {}/{}: signature {:?} (+{n} not logged)",
                    r.message.message_name(),
                    r.header.system_id,
                    r.header.component_id,
                    r.signature
                );
            }
        }
    }
}

/// One frame on a rust-mavlink connection (serial, TCP).
async fn send_mav(
    conn: &(dyn AsyncMavConnection<MavMessage> + Sync + Send),
    raw: MAVLinkV2MessageRaw,
) -> Result<usize, LinkError> {
    conn.send_raw(&MAVLinkMessageRaw::V2(raw))
        .await
        .map_err(|e| match e {
            mavlink::error::MessageWriteError::Io(io) => LinkError::Io(io),
            other => LinkError::Write(other),
        })
}
