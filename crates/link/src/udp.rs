//! The UDP transport of a [`crate::Link`] (`udpin:` / `udpout:` addresses).
//!
//! rust-mavlink's UDP connection reads datagrams as one byte stream and points its replies
//! at the sender of the last datagram read, whatever it held. Two consequences on a
//! network where anyone can send a datagram: a garbage datagram whose first bytes look like
//! a frame header swallows the next real frame, and a single garbage datagram redirects the
//! link's output (the motor stream to PX4) to its sender. Here a datagram is parsed on its
//! own (a frame never spans two datagrams, as the MAVLink UDP convention has it), and the
//! reply address of a `udpin` link only moves when the link says so: on a CRC-valid frame
//! that parses (docs/security.md).

use std::collections::VecDeque;
use std::io;
use std::net::SocketAddr;
use std::sync::Mutex;

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkMessageRaw, MavlinkReader, MavlinkVersion};
use tokio::net::UdpSocket;

/// A MAVLink datagram is at most one 280-byte frame per MTU in practice; take any size.
const MAX_DATAGRAM: usize = 65_536;

/// `udpin:` listens and answers whoever sent the last accepted frame; `udpout:` sends to a
/// fixed address (and takes frames from anyone).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum UdpMode {
    In,
    Out,
}

/// Whether `address` is one this transport opens: `Some((mode, "host:port"))`.
pub(crate) fn parse_address(address: &str) -> Option<(UdpMode, &str)> {
    if let Some(rest) = address.strip_prefix("udpin:") {
        Some((UdpMode::In, rest))
    } else {
        address.strip_prefix("udpout:").map(|r| (UdpMode::Out, r))
    }
}

/// One datagram's frames and its sender.
struct Datagram {
    frames: VecDeque<MAVLinkMessageRaw>,
    from: SocketAddr,
}

pub(crate) struct UdpTransport {
    socket: UdpSocket,
    mode: UdpMode,
    peer: Mutex<Option<SocketAddr>>,
    /// Frames of the last datagram not handed out yet (and the datagram's sender).
    pending: tokio::sync::Mutex<Option<Datagram>>,
}

/// Every CRC-valid MAVLink 2 frame of one datagram, in order, and how many stretches of
/// bytes were skipped (bad CRC, MAVLink 1, garbage). A partial frame at the end is dropped.
pub(crate) fn datagram_frames(bytes: &[u8]) -> (VecDeque<MAVLinkMessageRaw>, u64) {
    let mut reader = MavlinkReader::new(bytes);
    let mut frames = VecDeque::new();
    let mut skipped = 0;
    loop {
        match reader.read_raw_message::<MavMessage>(MavlinkVersion::V2) {
            Ok(raw) => frames.push_back(raw),
            Err(mavlink::error::MessageReadError::Io(_)) => return (frames, skipped),
            Err(_) => skipped += 1,
        }
    }
}

impl UdpTransport {
    pub async fn open(mode: UdpMode, address: &str) -> io::Result<Self> {
        let target = tokio::net::lookup_host(address)
            .await?
            .next()
            .ok_or_else(|| {
                io::Error::new(io::ErrorKind::InvalidInput, "address resolves to nothing")
            })?;
        let (socket, peer) = match mode {
            UdpMode::In => (UdpSocket::bind(target).await?, None),
            UdpMode::Out => {
                let any: SocketAddr = if target.is_ipv4() {
                    "0.0.0.0:0".parse().expect("literal")
                } else {
                    "[::]:0".parse().expect("literal")
                };
                (UdpSocket::bind(any).await?, Some(target))
            }
        };
        Ok(Self {
            socket,
            mode,
            peer: Mutex::new(peer),
            pending: tokio::sync::Mutex::new(None),
        })
    }

    fn peer(&self) -> Option<SocketAddr> {
        *self.peer.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Answer `from` from now on (`udpin` only; a `udpout` link keeps its address).
    pub fn reply_to(&self, from: SocketAddr) {
        if self.mode == UdpMode::In {
            *self.peer.lock().unwrap_or_else(|p| p.into_inner()) = Some(from);
        }
    }

    /// The next CRC-valid frame and its sender. `skipped` counts datagrams (or stretches of
    /// one) that held no valid frame.
    pub async fn recv_raw(
        &self,
        skipped: &std::sync::atomic::AtomicU64,
    ) -> io::Result<(MAVLinkMessageRaw, SocketAddr)> {
        let mut pending = self.pending.lock().await;
        loop {
            if let Some(d) = pending.as_mut() {
                if let Some(raw) = d.frames.pop_front() {
                    return Ok((raw, d.from));
                }
            }
            let mut buf = vec![0u8; MAX_DATAGRAM];
            let (n, from) = self.socket.recv_from(&mut buf).await?;
            let (frames, bad) = datagram_frames(&buf[..n]);
            skipped.fetch_add(
                bad + u64::from(frames.is_empty() && bad == 0),
                std::sync::atomic::Ordering::Relaxed,
            );
            *pending = Some(Datagram { frames, from });
        }
    }

    /// Send one frame's bytes as one datagram; 0 when there is no one to send to yet.
    pub async fn send(&self, bytes: &[u8]) -> io::Result<usize> {
        match self.peer() {
            Some(to) => self.socket.send_to(bytes, to).await,
            None => Ok(0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode;
    use mavlink::MavHeader;

    fn frame(seq: u8) -> Vec<u8> {
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        crate::frame_bytes(header, &encode::heartbeat_onboard(), None)
    }

    #[test]
    fn frames_of_a_datagram_do_not_reach_into_the_next() {
        let mut two = frame(1);
        two.extend(frame(2));
        let (f, bad) = datagram_frames(&two);
        assert_eq!((f.len(), bad), (2, 0));
        // A header announcing a long payload, cut short: nothing, and the next datagram's
        // frame is whole (it is parsed on its own).
        let mut cut = frame(3);
        cut.truncate(6);
        let (f, _) = datagram_frames(&cut);
        assert!(f.is_empty());
        let (f, _) = datagram_frames(&frame(4));
        assert_eq!(f.len(), 1);
    }

    #[tokio::test]
    async fn garbage_does_not_move_the_reply_address() {
        let link = UdpTransport::open(UdpMode::In, "127.0.0.1:0")
            .await
            .unwrap();
        let port = link.socket.local_addr().unwrap().port();
        let friend = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let stranger = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let skipped = std::sync::atomic::AtomicU64::new(0);
        friend.send_to(&frame(1), ("127.0.0.1", port)).unwrap();
        let (_, from) = link.recv_raw(&skipped).await.unwrap();
        link.reply_to(from);
        // A datagram of garbage that starts like a frame header, then a real frame.
        stranger
            .send_to(
                &[0xfd, 200, 0, 0, 1, 1, 1, 0, 0, 0, 9, 9],
                ("127.0.0.1", port),
            )
            .unwrap();
        friend.send_to(&frame(2), ("127.0.0.1", port)).unwrap();
        let (raw, from2) = link.recv_raw(&skipped).await.unwrap();
        let MAVLinkMessageRaw::V2(raw) = raw else {
            panic!()
        };
        assert_eq!(raw.sequence(), 2, "the real frame came through whole");
        assert_eq!(from2, from);
        assert!(skipped.load(std::sync::atomic::Ordering::Relaxed) >= 1);
        assert_eq!(link.peer(), Some(friend.local_addr().unwrap()));
    }
}
