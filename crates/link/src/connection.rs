//! A thin async wrapper over rust-mavlink's tokio connection: MAVLink 2 only, our own
//! sequence numbers, garbage-tolerant receive, optional MAVLink 2 signing with a
//! per-frame verification result.
//!
//! Signing is done here rather than inside rust-mavlink's connection: the connection is
//! opened without signing (so it hands over every CRC-valid frame), and this wrapper signs
//! outgoing frames and verifies incoming ones itself (the SHA-256 signature is rust-mavlink's
//! `calculate_signature`). That way the caller learns, per frame, whether it was unsigned,
//! signed and verified, signed with a wrong signature, or a replay.
//!
//! Replay protection follows the MAVLink 2 signing spec (and the reference C library): a
//! logical stream is (link id, system id, component id) as carried in the frame; a signed
//! frame is accepted only if its timestamp is strictly greater than the last accepted one
//! of its stream, and the first frame of a stream only if its timestamp is at most one
//! minute behind our own timestamp. The state is shared by every clone of one
//! [`SigningConfig`], i.e. by all the links of a process that use it, so a frame captured
//! on one link cannot be replayed on another (rust-mavlink's `SigningData` keeps it per
//! connection, which lets that through).

use std::collections::HashMap;
use std::io;
use std::path::Path;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

use mavlink::dialects::common::MavMessage;
use mavlink::{
    AsyncMavConnection, MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkReader,
    MavlinkVersion, Message,
};
use thiserror::Error;

use crate::tlog::TlogWriter;
use crate::types::Endpoint;
use crate::udp::{self, UdpTransport};

/// A connection failure.
#[derive(Debug, Error)]
pub enum LinkError {
    #[error("cannot open MAVLink address {address:?}: {source}")]
    Connect {
        address: String,
        #[source]
        source: io::Error,
    },
    #[error("MAVLink I/O: {0}")]
    Io(#[from] io::Error),
    #[error("MAVLink write: {0}")]
    Write(String),
    #[error("MAVLink connection closed by the peer")]
    Closed,
    #[error("signing key: {0}")]
    Key(String),
}

/// MAVLink 2 signing set-up of one link. Clones share the replay-protection state (the
/// per-stream timestamps and our own timestamp): give every link of one process a clone
/// ([`SigningConfig::with_link_id`]) of one config.
#[derive(Clone)]
pub struct SigningConfig {
    key: [u8; 32],
    replay: Arc<Mutex<ReplayState>>,
    /// The link id put into outgoing signatures.
    pub link_id: u8,
    /// Sign every outgoing frame.
    pub sign_outgoing: bool,
    /// Let [`Link::recv`] return unsigned frames (signed frames that fail verification are
    /// always dropped by `recv`).
    pub accept_unsigned: bool,
}

impl std::fmt::Debug for SigningConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SigningConfig")
            .field("key", &"<secret>")
            .field("link_id", &self.link_id)
            .field("sign_outgoing", &self.sign_outgoing)
            .field("accept_unsigned", &self.accept_unsigned)
            .finish()
    }
}

impl SigningConfig {
    /// Signing with `key`: sign outgoing, accept only signed and verified frames.
    pub fn new(key: [u8; 32], link_id: u8) -> Self {
        Self {
            key,
            replay: Arc::new(Mutex::new(ReplayState::default())),
            link_id,
            sign_outgoing: true,
            accept_unsigned: false,
        }
    }

    /// A clone (sharing the replay state) that signs with another link id.
    pub fn with_link_id(&self, link_id: u8) -> Self {
        Self {
            link_id,
            ..self.clone()
        }
    }

    /// The key from 64 hexadecimal characters (surrounding white space ignored).
    pub fn from_hex(hex: &str, link_id: u8) -> Result<Self, LinkError> {
        let hex = hex.trim();
        if hex.len() != 64 || !hex.is_ascii() {
            return Err(LinkError::Key(format!(
                "expected 64 hex characters, got {} characters",
                hex.chars().count()
            )));
        }
        let mut key = [0u8; 32];
        for (i, byte) in key.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16)
                .map_err(|_| LinkError::Key(format!("not hexadecimal at position {}", 2 * i)))?;
        }
        Ok(Self::new(key, link_id))
    }

    /// The key from a file holding 64 hexadecimal characters.
    pub fn from_key_file(path: impl AsRef<Path>, link_id: u8) -> Result<Self, LinkError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| LinkError::Key(format!("{}: {e}", path.display())))?;
        Self::from_hex(&text, link_id)
            .map_err(|e| LinkError::Key(format!("{}: {e}", path.display())))
    }
}

/// What is known about a received frame's signature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SignatureStatus {
    /// The frame carried no signature.
    Unsigned,
    /// Signed, and the signature (and its timestamp) checked out with our key.
    Verified,
    /// Signed, but the signature is wrong (another key, or altered).
    Rejected,
    /// Signed with our key, but its timestamp is not newer than the last accepted frame of
    /// its stream (link id, system, component), or, for a stream's first frame, more than a
    /// minute behind our timestamp: a replay.
    Replayed,
    /// Signed, but this link has no key to check it with.
    Unchecked,
}

/// A received frame with its signature status.
#[derive(Debug, Clone)]
pub struct Received {
    pub header: MavHeader,
    pub message: MavMessage,
    pub signature: SignatureStatus,
}

/// One minute in signature-timestamp units (10 us).
const NEW_STREAM_WINDOW: u64 = 6_000_000;

/// Replay-protection state shared by the links of one key.
#[derive(Debug, Default)]
struct ReplayState {
    /// Our timestamp: the newest of the wall clock, what we sent (+1) and what we accepted.
    timestamp: u64,
    /// Last accepted timestamp per (link id, system, component).
    streams: HashMap<(u8, u8, u8), u64>,
}

/// Now as a signature timestamp: 10 us units since 2015-01-01 00:00 UTC (0 if the clock
/// is earlier).
fn wall_timestamp() -> u64 {
    let us = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_micros())
        .unwrap_or(0);
    (us.saturating_sub(1_420_070_400u128 * 1_000_000) / 10) as u64
}

struct Signing(SigningConfig);

impl Signing {
    fn state(&self) -> std::sync::MutexGuard<'_, ReplayState> {
        // Every update is a plain assignment: a poisoned lock holds consistent state.
        self.0.replay.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn sign(&self, raw: &mut MAVLinkV2MessageRaw) {
        let mut st = self.state();
        st.timestamp = st.timestamp.max(wall_timestamp());
        let ts = st.timestamp.to_le_bytes();
        raw.signature_timestamp_bytes_mut()
            .copy_from_slice(&ts[..6]);
        *raw.signature_link_id_mut() = self.0.link_id;
        let mut sig = [0u8; 6];
        raw.calculate_signature(&self.0.key, &mut sig);
        raw.signature_value_mut().copy_from_slice(&sig);
        st.timestamp += 1;
    }

    /// Signature first (a forged frame must not touch the state), then freshness.
    fn verify(&self, raw: &MAVLinkV2MessageRaw) -> SignatureStatus {
        let mut sig = [0u8; 6];
        raw.calculate_signature(&self.0.key, &mut sig);
        if sig[..] != raw.signature_value()[..] {
            return SignatureStatus::Rejected;
        }
        let ts = raw.signature_timestamp();
        let stream = (raw.signature_link_id(), raw.system_id(), raw.component_id());
        let mut st = self.state();
        st.timestamp = st.timestamp.max(wall_timestamp());
        let fresh = match st.streams.get(&stream) {
            Some(&last) => ts > last,
            None => ts + NEW_STREAM_WINDOW >= st.timestamp,
        };
        if !fresh {
            return SignatureStatus::Replayed;
        }
        st.streams.insert(stream, ts);
        st.timestamp = st.timestamp.max(ts);
        SignatureStatus::Verified
    }
}

/// One message as the MAVLink 2 frame [`Link::send`] puts on the wire: signed with
/// `signing` when it signs outgoing frames.
fn serialize(
    header: MavHeader,
    msg: &MavMessage,
    signing: Option<&Signing>,
) -> MAVLinkV2MessageRaw {
    let mut raw = MAVLinkV2MessageRaw::new();
    match signing {
        Some(s) if s.0.sign_outgoing => {
            raw.serialize_message_for_signing(header, msg);
            s.sign(&mut raw);
        }
        _ => raw.serialize_message(header, msg),
    }
    raw
}

/// What a link makes of one CRC-valid frame: its header, parsed message and signature
/// status (checked with `signing`, which records an accepted timestamp). `None` (the
/// frame is skipped) for a MAVLink 1 frame or a payload that does not parse (unknown
/// message id, invalid enum value).
fn receive_raw(raw: &MAVLinkMessageRaw, signing: Option<&Signing>) -> Option<Received> {
    let MAVLinkMessageRaw::V2(raw) = raw else {
        // The connection is set to MAVLink 2 only; be defensive all the same.
        return None;
    };
    let signed = raw.incompatibility_flags() & mavlink::consts::v2::IFLAG_SIGNED != 0;
    let signature = match (signing, signed) {
        (_, false) => SignatureStatus::Unsigned,
        (None, true) => SignatureStatus::Unchecked,
        (Some(s), true) => s.verify(raw),
    };
    let header = MavHeader {
        system_id: raw.system_id(),
        component_id: raw.component_id(),
        sequence: raw.sequence(),
    };
    match MavMessage::parse(MavlinkVersion::V2, raw.message_id(), raw.payload()) {
        Ok(message) => Some(Received {
            header,
            message,
            signature,
        }),
        Err(e) => {
            log::debug!(
                "skipping MAVLink message {} from {}/{}: {e}",
                raw.message_id(),
                header.system_id,
                header.component_id
            );
            None
        }
    }
}

/// One message as the bytes of the MAVLink 2 frame a [`Link`] with `signing` would send
/// (signed when `signing` signs outgoing frames; the signature timestamp advances the
/// config's shared state as [`Link::send`] does). For tests, fuzz seeds and tools.
pub fn frame_bytes(
    header: MavHeader,
    msg: &MavMessage,
    signing: Option<&SigningConfig>,
) -> Vec<u8> {
    let signing = signing.map(|c| Signing(c.clone()));
    serialize(header, msg, signing.as_ref())
        .raw_bytes()
        .to_vec()
}

/// The frames in a byte stream, read and checked exactly as [`Link::recv_frame`] reads
/// them off a transport (the same rust-mavlink frame decoder, MAVLink 2 only, CRC
/// checked, signature status from `signing`, undecodable payloads skipped), without a
/// socket: for replaying recorded bytes, tests and the fuzz target (fuzz/).
pub fn parse_frames<'a>(bytes: &'a [u8], signing: Option<&SigningConfig>) -> FrameParser<'a> {
    FrameParser {
        raw: RawFrames::new(bytes),
        signing: signing.map(|c| Signing(c.clone())),
        skipped: 0,
    }
}

/// The CRC-valid MAVLink 2 frames in a byte buffer, in order (rust-mavlink's frame
/// decoder); stretches that hold none (bad CRC, MAVLink 1, garbage) are counted. A partial
/// frame at the end is dropped.
pub(crate) struct RawFrames<'a> {
    reader: MavlinkReader<&'a [u8]>,
    skipped: u64,
}

impl<'a> RawFrames<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Self {
            reader: MavlinkReader::new(bytes),
            skipped: 0,
        }
    }

    /// Stretches of bytes skipped so far.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }
}

impl Iterator for RawFrames<'_> {
    type Item = MAVLinkMessageRaw;

    fn next(&mut self) -> Option<MAVLinkMessageRaw> {
        loop {
            match self
                .reader
                .read_raw_message::<MavMessage>(MavlinkVersion::V2)
            {
                Ok(raw) => return Some(raw),
                // The end of the bytes.
                Err(mavlink::error::MessageReadError::Io(_)) => return None,
                Err(e) => {
                    log::debug!("skipping unreadable MAVLink frame: {e}");
                    self.skipped += 1;
                }
            }
        }
    }
}

/// Iterator of [`parse_frames`]: every frame [`Link::recv_frame`] would return, in order.
pub struct FrameParser<'a> {
    raw: RawFrames<'a>,
    signing: Option<Signing>,
    /// CRC-valid frames that did not parse.
    skipped: u64,
}

impl FrameParser<'_> {
    /// Frames skipped so far (unreadable, MAVLink 1, undecodable payload), as
    /// [`Link::skipped`] counts them (without the signature checks of [`Link::recv`]).
    pub fn skipped(&self) -> u64 {
        self.skipped + self.raw.skipped()
    }
}

impl Iterator for FrameParser<'_> {
    type Item = Received;

    fn next(&mut self) -> Option<Received> {
        loop {
            let raw = self.raw.next()?;
            match receive_raw(&raw, self.signing.as_ref()) {
                Some(r) => return Some(r),
                None => self.skipped += 1,
            }
        }
    }
}

/// What carries a link's frames.
enum Transport {
    /// `udpin:` / `udpout:`: ours, one datagram parsed at a time (crate::udp).
    Udp(UdpTransport),
    /// Serial, TCP: rust-mavlink's connection.
    Mav(Box<dyn AsyncMavConnection<MavMessage> + Sync + Send>),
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
            Some((mode, at)) => Transport::Udp(UdpTransport::open(mode, at).await.map_err(failed)?),
            None => {
                let mut conn = mavlink::connect_async::<MavMessage>(address)
                    .await
                    .map_err(failed)?;
                conn.set_protocol_version(MavlinkVersion::V2);
                conn.set_allow_recv_any_version(false);
                Transport::Mav(conn)
            }
        };
        let signing = signing.map(Signing);
        Ok(Self {
            transport,
            me: Endpoint::new(system_id, component_id),
            send_order: tokio::sync::Mutex::new(()),
            sequence: AtomicU8::new(0),
            signing,
            skipped: AtomicU64::new(0),
            tlog: None,
        })
    }

    /// Record every frame this link sends and receives, as the raw bytes that go on and
    /// come off the wire (signature included), into `tlog`. Several links may share one
    /// writer (clones of it).
    pub fn record_to(mut self, tlog: TlogWriter) -> Self {
        self.tlog = Some(tlog);
        self
    }

    /// The telemetry log this link records to, if any.
    pub fn tlog(&self) -> Option<&TlogWriter> {
        self.tlog.as_ref()
    }

    /// The system/component id this link sends as.
    pub fn endpoint(&self) -> Endpoint {
        self.me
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

    /// Send one message as a MAVLink 2 frame with the next sequence number, signed if
    /// configured. Returns the bytes written: 0 on a `udpin` link that has not yet heard
    /// from a peer (it has nowhere to send to).
    pub async fn send(&self, msg: &MavMessage) -> Result<usize, LinkError> {
        let _order = self.send_order.lock().await;
        let header = MavHeader {
            system_id: self.me.system,
            component_id: self.me.component,
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
        };
        let raw = serialize(header, msg, self.signing.as_ref());
        let sent = match &self.transport {
            Transport::Udp(u) => u.send(raw.raw_bytes()).await?,
            Transport::Mav(conn) => {
                conn.send_raw(&MAVLinkMessageRaw::V2(raw))
                    .await
                    .map_err(|e| match e {
                        mavlink::error::MessageWriteError::Io(io) => LinkError::Io(io),
                        other => LinkError::Write(other.to_string()),
                    })?
            }
        };
        // 0 bytes: a udpin link with no peer yet, nothing went on the wire.
        if let (Some(t), true) = (&self.tlog, sent > 0) {
            t.record(raw.raw_bytes());
        }
        Ok(sent)
    }

    /// The next CRC-valid, decodable MAVLink 2 frame with its signature status, including
    /// frames whose signature was rejected (the caller decides). Undecodable payloads
    /// (unknown message id, invalid enum value) are logged and skipped; this never panics
    /// on garbage input.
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
                t.record(match &raw {
                    MAVLinkMessageRaw::V1(r) => r.raw_bytes(),
                    MAVLinkMessageRaw::V2(r) => r.raw_bytes(),
                });
            }
            match receive_raw(&raw, self.signing.as_ref()) {
                Some(r) => {
                    if let (Transport::Udp(u), Some(from)) = (&self.transport, from) {
                        // The reply address follows the last valid frame, signed or not
                        // (PX4 and the mocap bridge may not sign), never garbage.
                        u.reply_to(from);
                    }
                    return Ok(r);
                }
                None => {
                    self.skipped.fetch_add(1, Ordering::Relaxed);
                }
            }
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
                    log::debug!("skipping unreadable MAVLink frame: {e}");
                    self.skipped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// The next accepted message: like [`Link::recv_frame`], but frames with a rejected
    /// signature or a replayed timestamp are dropped, and so are unsigned frames when signing is configured
    /// without `accept_unsigned`.
    pub async fn recv(&self) -> Result<(MavHeader, MavMessage), LinkError> {
        loop {
            let r = self.recv_frame().await?;
            let accept = match (r.signature, &self.signing) {
                (SignatureStatus::Rejected | SignatureStatus::Replayed, _) => false,
                (SignatureStatus::Unsigned, Some(s)) => s.0.accept_unsigned,
                _ => true,
            };
            if accept {
                return Ok((r.header, r.message));
            }
            log::warn!(
                "dropping {} from {}/{}: signature {:?}",
                r.message.message_name(),
                r.header.system_id,
                r.header.component_id,
                r.signature
            );
            self.skipped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_parsing() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF\n";
        let c = SigningConfig::from_hex(hex, 3).unwrap();
        assert_eq!(c.key[0], 0x00);
        assert_eq!(c.key[15], 0xff);
        assert_eq!(c.key[31], 0xff);
        assert_eq!(c.link_id, 3);
        assert!(c.sign_outgoing && !c.accept_unsigned);
        assert!(!format!("{c:?}").contains("aabb"), "key stays out of Debug");
        assert!(SigningConfig::from_hex("abcd", 0).is_err());
        let bad = "zz".repeat(32);
        assert!(SigningConfig::from_hex(&bad, 0).is_err());
        let multi = "é".repeat(32);
        assert!(SigningConfig::from_hex(&multi, 0).is_err());
    }
}
