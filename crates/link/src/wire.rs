//! MAVLink 2 wire framing, without a socket: a message to the bytes of its frame (signed
//! or not), and bytes to frames (rust-mavlink's frame decoder, CRC checked, MAVLink 2 only)
//! with each frame's signature status. The async [`crate::Link`] and the UDP transport
//! read and write through these functions, and so do tests, tools and the fuzz target.

use std::time::Duration;

use mavlink::dialects::common::MavMessage;
use mavlink::{
    MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkReader, MavlinkVersion, Message,
};

use crate::signing::{self, SignatureStatus, Signing, SigningConfig};

/// A received frame with its signature status.
#[derive(Debug, Clone)]
pub struct Received {
    pub header: MavHeader,
    pub message: MavMessage,
    pub signature: SignatureStatus,
    /// The datagram's source address (UDP links; `None` on serial and TCP).
    pub from: Option<std::net::SocketAddr>,
}

/// One message as the MAVLink 2 frame [`crate::Link::send`] puts on the wire: signed with
/// `signing` when it signs outgoing frames.
pub(crate) fn serialize(
    header: MavHeader,
    msg: &MavMessage,
    signing: Option<&Signing>,
) -> MAVLinkV2MessageRaw {
    let mut raw = MAVLinkV2MessageRaw::new();
    match signing {
        Some(s) if s.signs_outgoing() => {
            raw.serialize_message_for_signing(header, msg);
            s.sign(&mut raw);
        }
        _ => raw.serialize_message(header, msg),
    }
    raw
}

/// The raw bytes of a frame as read.
#[cfg(feature = "io")]
pub(crate) fn raw_bytes(raw: &MAVLinkMessageRaw) -> &[u8] {
    match raw {
        MAVLinkMessageRaw::V1(r) => r.raw_bytes(),
        MAVLinkMessageRaw::V2(r) => r.raw_bytes(),
    }
}

/// What a link makes of one CRC-valid frame: its header, parsed message and signature
/// status (checked with `signing`, which records an accepted timestamp). `None` (the
/// frame is skipped) for a MAVLink 1 frame or a payload that does not parse (unknown
/// message id, invalid enum value).
pub(crate) fn receive_raw(raw: &MAVLinkMessageRaw, signing: Option<&Signing>) -> Option<Received> {
    let MAVLinkMessageRaw::V2(raw) = raw else {
        // MAVLink 1: no signing, no extensions; the link logs its sender and skips it.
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
            from: None,
        }),
        Err(e) => {
            tracing::debug!(
                "skipping MAVLink message {} from {}/{}: {e}",
                raw.message_id(),
                header.system_id,
                header.component_id
            );
            None
        }
    }
}

/// One message as the bytes of the MAVLink 2 frame a [`crate::Link`] with `signing` would
/// send (signed when `signing` signs outgoing frames; the signature timestamp advances the
/// config's shared state as [`crate::Link::send`] does). For tests, fuzz seeds and tools.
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

/// One message signed with `signing`'s key as if it had been signed `ago` before now (a
/// frame captured and held back), without touching the config's state. For tests of the
/// replay window ([`signing::NEW_STREAM_WINDOW`]).
pub fn frame_bytes_signed_ago(
    header: MavHeader,
    msg: &MavMessage,
    signing: &SigningConfig,
    ago: Duration,
) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_for_signing(header, msg);
    Signing(signing.clone()).sign_at(&mut raw, signing::timestamp_ago(ago));
    raw.raw_bytes().to_vec()
}

/// The frames in a byte stream, read and checked exactly as [`crate::Link::recv_frame`]
/// reads them off a transport (the same rust-mavlink frame decoder, MAVLink 2 only, CRC
/// checked, signature status from `signing`, undecodable payloads skipped), without a
/// socket: for replaying recorded bytes, tests and the fuzz target (fuzz/).
pub fn parse_frames<'a>(bytes: &'a [u8], signing: Option<&SigningConfig>) -> FrameParser<'a> {
    FrameParser {
        raw: RawFrames::new(bytes),
        signing: signing.map(|c| Signing(c.clone())),
        skipped: 0,
    }
}

/// The CRC-valid MAVLink frames in a byte buffer, in order (rust-mavlink's frame decoder,
/// MAVLink 1 frames included so that the link can name their sender before skipping them);
/// stretches that hold none (bad CRC, garbage) are counted. A partial frame at the end is
/// dropped.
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
            match self.reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => return Some(raw),
                // The end of the bytes.
                Err(mavlink::error::MessageReadError::Io(_)) => return None,
                Err(e) => {
                    tracing::debug!("skipping unreadable MAVLink frame: {e}");
                    self.skipped += 1;
                }
            }
        }
    }
}

/// Iterator of [`parse_frames`]: every frame [`crate::Link::recv_frame`] would return, in
/// order.
pub struct FrameParser<'a> {
    raw: RawFrames<'a>,
    signing: Option<Signing>,
    /// CRC-valid frames that did not parse.
    skipped: u64,
}

impl FrameParser<'_> {
    /// Frames skipped so far (unreadable, MAVLink 1, undecodable payload), as
    /// [`crate::Link::skipped`] counts them (without the signature checks of
    /// [`crate::Link::recv`]).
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode;

    fn frame(seq: u8) -> Vec<u8> {
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        frame_bytes(header, &encode::heartbeat_onboard(), None)
    }

    #[test]
    fn frames_of_a_buffer_do_not_reach_into_the_next() {
        let mut two = frame(1);
        two.extend(frame(2));
        let mut frames = RawFrames::new(&two);
        assert_eq!(frames.by_ref().count(), 2);
        assert_eq!(frames.skipped(), 0);
        // A header announcing a long payload, cut short: nothing, and the next buffer's
        // frame is whole (it is parsed on its own).
        let mut cut = frame(3);
        cut.truncate(6);
        assert_eq!(RawFrames::new(&cut).count(), 0);
        assert_eq!(RawFrames::new(&frame(4)).count(), 1);
    }

    #[test]
    fn a_held_back_frame_of_a_new_stream_is_a_replay_beyond_the_window() {
        let key = SigningConfig::new([7; 32], 0);
        let header = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let msg = encode::heartbeat_gcs();
        let status = |bytes: &[u8]| {
            // A fresh state per check: the frame opens a stream never seen.
            let fresh = SigningConfig::new([7; 32], 0);
            parse_frames(bytes, Some(&fresh)).next().unwrap().signature
        };
        let recent = frame_bytes_signed_ago(header, &msg, &key, Duration::from_secs(1));
        assert_eq!(status(&recent), SignatureStatus::Verified);
        let held = frame_bytes_signed_ago(
            header,
            &msg,
            &key,
            signing::NEW_STREAM_WINDOW + Duration::from_secs(1),
        );
        assert_eq!(status(&held), SignatureStatus::Replayed);
    }
}
