//! The UDP transport of a [`crate::Link`] (`udpin:` / `udpout:` addresses).
//!
//! rust-mavlink's UDP connection reads datagrams as one byte stream and points its replies
//! at the sender of the last datagram read, whatever it held. Two consequences on a
//! network where anyone can send a datagram: a garbage datagram whose first bytes look like
//! a frame header swallows the next real frame, and a single datagram redirects the link's
//! output (the motor stream to PX4) to its sender. Here a datagram is parsed on its own (a
//! frame never spans two datagrams, as the MAVLink UDP convention has it), and the reply
//! address of a `udpin` link is the link's [`crate::peer`] state: it moves only on a frame
//! the link's [`crate::PeerRule`] lets move it (docs/security.md).

use std::collections::VecDeque;
use std::io;
use std::net::SocketAddr;
use std::sync::{Mutex, MutexGuard};

use mavlink::MAVLinkMessageRaw;
use tokio::net::UdpSocket;

use crate::peer::Peers;
use crate::wire::RawFrames;

/// A MAVLink datagram is at most one 280-byte frame per MTU in practice; take any size.
const MAX_DATAGRAM: usize = 65_536;

/// `udpin:` listens and answers its peer (see [`crate::peer`]); `udpout:` sends to a fixed
/// address (and takes frames from anyone).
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

/// The frames of the last datagram not handed out yet, its sender, and the receive buffer
/// (kept, so that a datagram costs no allocation).
struct Pending {
    buf: Vec<u8>,
    frames: VecDeque<MAVLinkMessageRaw>,
    from: Option<SocketAddr>,
}

pub(crate) struct UdpTransport {
    socket: UdpSocket,
    peers: Mutex<Peers>,
    pending: tokio::sync::Mutex<Pending>,
}

impl UdpTransport {
    pub async fn open(mode: UdpMode, address: &str, has_key: bool) -> io::Result<Self> {
        let target = tokio::net::lookup_host(address)
            .await?
            .next()
            .ok_or_else(|| {
                io::Error::new(io::ErrorKind::InvalidInput, "address resolves to nothing")
            })?;
        let (socket, fixed) = match mode {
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
            peers: Mutex::new(Peers::new(fixed, has_key)),
            pending: tokio::sync::Mutex::new(Pending {
                buf: vec![0; MAX_DATAGRAM],
                frames: VecDeque::new(),
                from: None,
            }),
        })
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    pub fn peers(&self) -> MutexGuard<'_, Peers> {
        // Every update of Peers leaves it consistent: a poisoned lock is still usable.
        self.peers.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The next CRC-valid frame and its sender. `skipped` counts datagrams (or stretches of
    /// one) that held no valid frame.
    pub async fn recv_raw(
        &self,
        skipped: &std::sync::atomic::AtomicU64,
    ) -> io::Result<(MAVLinkMessageRaw, SocketAddr)> {
        let mut pending = self.pending.lock().await;
        let p = &mut *pending;
        loop {
            if let (Some(raw), Some(from)) = (p.frames.pop_front(), p.from) {
                return Ok((raw, from));
            }
            let (n, from) = self.socket.recv_from(&mut p.buf).await?;
            let mut frames = RawFrames::new(&p.buf[..n]);
            p.frames.extend(frames.by_ref());
            let bad = frames.skipped();
            skipped.fetch_add(
                bad + u64::from(p.frames.is_empty() && bad == 0),
                std::sync::atomic::Ordering::Relaxed,
            );
            p.from = Some(from);
        }
    }

    /// Send one frame's bytes as one datagram to the peer; 0 when there is none yet.
    pub async fn send(&self, bytes: &[u8]) -> io::Result<usize> {
        let peer = self.peers().current();
        match peer {
            Some(to) => self.socket.send_to(bytes, to).await,
            None => Ok(0),
        }
    }

    /// Send one frame's bytes as one datagram to `to`.
    pub async fn send_to(&self, bytes: &[u8], to: SocketAddr) -> io::Result<usize> {
        self.socket.send_to(bytes, to).await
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

    #[tokio::test]
    async fn a_garbage_datagram_does_not_swallow_the_next_frame() {
        let link = UdpTransport::open(UdpMode::In, "127.0.0.1:0", false)
            .await
            .unwrap();
        let port = link.local_addr().unwrap().port();
        let friend = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let stranger = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let skipped = std::sync::atomic::AtomicU64::new(0);
        friend.send_to(&frame(1), ("127.0.0.1", port)).unwrap();
        let (_, from) = link.recv_raw(&skipped).await.unwrap();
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
    }
}
