//! A thin async wrapper over rust-mavlink's tokio connection: MAVLink 2 only, our own
//! sequence numbers, garbage-tolerant receive, optional MAVLink 2 signing with a
//! per-frame verification result.
//!
//! Signing is done here rather than inside rust-mavlink's connection: the connection is
//! opened without signing (so it hands over every CRC-valid frame), and this wrapper signs
//! outgoing frames and verifies incoming ones with rust-mavlink's `SigningData` (which also
//! keeps the per-stream timestamps that reject replays). That way the caller learns, per
//! frame, whether it was unsigned, signed and verified, or signed and rejected.

use std::io;
use std::path::Path;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};

use mavlink::dialects::common::MavMessage;
use mavlink::{
    AsyncMavConnection, MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message,
    SigningData,
};
use thiserror::Error;

use crate::types::Endpoint;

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

/// MAVLink 2 signing set-up of one link.
#[derive(Clone)]
pub struct SigningConfig {
    key: [u8; 32],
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
            link_id,
            sign_outgoing: true,
            accept_unsigned: false,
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
    /// Signed, but the signature is wrong, or its timestamp is a replay.
    Rejected,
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

struct Signing {
    data: SigningData,
    sign_outgoing: bool,
    accept_unsigned: bool,
}

/// An open MAVLink 2 link. All methods take `&self`, so one `Link` can be shared
/// (e.g. in an `Arc`) by a receiving task and a sending task.
pub struct Link {
    conn: Box<dyn AsyncMavConnection<MavMessage> + Sync + Send>,
    me: Endpoint,
    sequence: AtomicU8,
    signing: Option<Signing>,
    skipped: AtomicU64,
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
        let mut conn = mavlink::connect_async::<MavMessage>(address)
            .await
            .map_err(|source| LinkError::Connect {
                address: address.to_owned(),
                source,
            })?;
        conn.set_protocol_version(MavlinkVersion::V2);
        conn.set_allow_recv_any_version(false);
        let signing = signing.map(|c| Signing {
            sign_outgoing: c.sign_outgoing,
            accept_unsigned: c.accept_unsigned,
            data: SigningData::from_config(mavlink::SigningConfig::new(
                c.key,
                c.link_id,
                c.sign_outgoing,
                c.accept_unsigned,
            )),
        });
        Ok(Self {
            conn,
            me: Endpoint::new(system_id, component_id),
            sequence: AtomicU8::new(0),
            signing,
            skipped: AtomicU64::new(0),
        })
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
        let header = MavHeader {
            system_id: self.me.system,
            component_id: self.me.component,
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
        };
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.signing {
            Some(s) if s.sign_outgoing => {
                raw.serialize_message_for_signing(header, msg);
                s.data.sign_message(&mut raw);
            }
            _ => raw.serialize_message(header, msg),
        }
        self.conn
            .send_raw(&MAVLinkMessageRaw::V2(raw))
            .await
            .map_err(|e| match e {
                mavlink::error::MessageWriteError::Io(io) => LinkError::Io(io),
                other => LinkError::Write(other.to_string()),
            })
    }

    /// The next CRC-valid, decodable MAVLink 2 frame with its signature status, including
    /// frames whose signature was rejected (the caller decides). Undecodable payloads
    /// (unknown message id, invalid enum value) are logged and skipped; this never panics
    /// on garbage input.
    pub async fn recv_frame(&self) -> Result<Received, LinkError> {
        loop {
            let raw = match self.conn.recv_raw().await {
                Ok(raw) => raw,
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
                    continue;
                }
            };
            let MAVLinkMessageRaw::V2(raw) = raw else {
                // The connection is set to MAVLink 2 only; be defensive all the same.
                self.skipped.fetch_add(1, Ordering::Relaxed);
                continue;
            };
            let signed = raw.incompatibility_flags() & mavlink::consts::v2::IFLAG_SIGNED != 0;
            let signature = match (&self.signing, signed) {
                (_, false) => SignatureStatus::Unsigned,
                (None, true) => SignatureStatus::Unchecked,
                (Some(s), true) => {
                    if s.data.verify_signature(&raw) {
                        SignatureStatus::Verified
                    } else {
                        SignatureStatus::Rejected
                    }
                }
            };
            let header = MavHeader {
                system_id: raw.system_id(),
                component_id: raw.component_id(),
                sequence: raw.sequence(),
            };
            match MavMessage::parse(MavlinkVersion::V2, raw.message_id(), raw.payload()) {
                Ok(message) => {
                    return Ok(Received {
                        header,
                        message,
                        signature,
                    });
                }
                Err(e) => {
                    log::debug!(
                        "skipping MAVLink message {} from {}/{}: {e}",
                        raw.message_id(),
                        header.system_id,
                        header.component_id
                    );
                    self.skipped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// The next accepted message: like [`Link::recv_frame`], but frames with a rejected
    /// signature are dropped, and so are unsigned frames when signing is configured
    /// without `accept_unsigned`.
    pub async fn recv(&self) -> Result<(MavHeader, MavMessage), LinkError> {
        loop {
            let r = self.recv_frame().await?;
            let accept = match (r.signature, &self.signing) {
                (SignatureStatus::Rejected, _) => false,
                (SignatureStatus::Unsigned, Some(s)) => s.accept_unsigned,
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
