//! MAVLink 2 signing: the key, our signature timestamp and the replay-protection state.
//!
//! Signing is done by this crate rather than inside rust-mavlink's connection: a link is
//! opened without signing (so it hands over every CRC-valid frame), and [`crate::wire`]
//! signs outgoing frames and verifies incoming ones with [`Signing`] (the SHA-256
//! signature is rust-mavlink's `calculate_signature`). That way the caller learns, per
//! frame, whether it was unsigned, signed and verified, signed with a wrong signature, or a
//! replay.
//!
//! Replay protection follows the MAVLink 2 signing spec (and the reference C library): a
//! logical stream is (link id, system id, component id) as carried in the frame; a signed
//! frame is accepted only if its timestamp is strictly greater than the last accepted one
//! of its stream. The first frame of a stream is accepted only if its timestamp is at most
//! [`NEW_STREAM_WINDOW`] behind our own timestamp. The spec suggests a minute; that lets a
//! captured frame of a stream the daemon has not heard yet (a signed DISARM held back)
//! through for a minute, so the window here is a few seconds: the signers (ground station,
//! SITL shim, a signing PX4) must keep their clocks within that of ours (NTP), see
//! docs/security.md. The state is shared by every clone of one [`SigningConfig`], i.e. by
//! all the links of a process that use it, so a frame captured on one link cannot be
//! replayed on another (rust-mavlink's `SigningData` keeps it per connection, which lets
//! that through).

use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime};

use mavlink::MAVLinkV2MessageRaw;

use crate::error::KeyError;

/// How far behind our timestamp the first signed frame of a stream may be.
pub const NEW_STREAM_WINDOW: Duration = Duration::from_secs(5);

/// [`NEW_STREAM_WINDOW`] in signature-timestamp units (10 us).
const NEW_STREAM_WINDOW_UNITS: u64 = NEW_STREAM_WINDOW.as_micros() as u64 / 10;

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
    /// Let [`crate::Link::recv`] return unsigned frames (signed frames that fail
    /// verification are always dropped by `recv`).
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
    pub fn from_hex(hex: &str, link_id: u8) -> Result<Self, KeyError> {
        let hex = hex.trim();
        if hex.len() != 64 || !hex.is_ascii() {
            return Err(KeyError::Length {
                got: hex.chars().count(),
            });
        }
        let mut key = [0u8; 32];
        for (i, byte) in key.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16)
                .map_err(|_| KeyError::NotHex { position: 2 * i })?;
        }
        Ok(Self::new(key, link_id))
    }

    /// The key from a file holding 64 hexadecimal characters.
    pub fn from_key_file(path: impl AsRef<Path>, link_id: u8) -> Result<Self, KeyError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| KeyError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_hex(&text, link_id).map_err(|e| KeyError::File {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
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
    /// its stream (link id, system, component), or, for a stream's first frame, more than
    /// [`NEW_STREAM_WINDOW`] behind our timestamp: a replay.
    Replayed,
    /// Signed, but this link has no key to check it with.
    Unchecked,
}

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

/// A link's signing: signs and verifies frames with the config's key and shared state.
pub(crate) struct Signing(pub SigningConfig);

impl Signing {
    fn state(&self) -> std::sync::MutexGuard<'_, ReplayState> {
        // Every update is a plain assignment: a poisoned lock holds consistent state.
        self.0.replay.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn signs_outgoing(&self) -> bool {
        self.0.sign_outgoing
    }

    #[cfg(feature = "io")]
    pub fn accepts_unsigned(&self) -> bool {
        self.0.accept_unsigned
    }

    /// Sign a frame serialized for signing, with our next timestamp.
    pub fn sign(&self, raw: &mut MAVLinkV2MessageRaw) {
        let mut st = self.state();
        st.timestamp = st.timestamp.max(wall_timestamp());
        let ts = st.timestamp;
        st.timestamp += 1;
        drop(st);
        self.sign_at(raw, ts);
    }

    /// Sign with the timestamp `ts` (10 us units since 2015), leaving the state alone.
    pub fn sign_at(&self, raw: &mut MAVLinkV2MessageRaw, ts: u64) {
        raw.signature_timestamp_bytes_mut()
            .copy_from_slice(&ts.to_le_bytes()[..6]);
        *raw.signature_link_id_mut() = self.0.link_id;
        let mut sig = [0u8; 6];
        raw.calculate_signature(&self.0.key, &mut sig);
        raw.signature_value_mut().copy_from_slice(&sig);
    }

    /// Signature first (a forged frame must not touch the state), then freshness.
    pub fn verify(&self, raw: &MAVLinkV2MessageRaw) -> SignatureStatus {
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
            None => ts + NEW_STREAM_WINDOW_UNITS >= st.timestamp,
        };
        if !fresh {
            return SignatureStatus::Replayed;
        }
        st.streams.insert(stream, ts);
        st.timestamp = st.timestamp.max(ts);
        SignatureStatus::Verified
    }
}

/// Our signature timestamp `ago` in the past (for tests that forge a held-back frame).
pub(crate) fn timestamp_ago(ago: Duration) -> u64 {
    wall_timestamp().saturating_sub(ago.as_micros() as u64 / 10)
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
        assert!(matches!(
            SigningConfig::from_hex("abcd", 0),
            Err(KeyError::Length { got: 4 })
        ));
        let bad = "zz".repeat(32);
        assert!(matches!(
            SigningConfig::from_hex(&bad, 0),
            Err(KeyError::NotHex { position: 0 })
        ));
        let multi = "é".repeat(32);
        assert!(SigningConfig::from_hex(&multi, 0).is_err());
    }
}
