//! The reply peer of a `udpin` link over real UDP sockets on 127.0.0.1 (docs/security.md):
//! frames that may not move it (unsigned or wrongly signed with a key, a foreign identity,
//! a replay) never change where the link sends; a move is counted; the authenticated
//! senders heard recently can all be reached; a held-back signed frame of a stream never
//! seen is a replay.

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use link::encode;
use link::mav::MavHeader;
use link::*;

const WAIT: Duration = Duration::from_secs(5);

fn key() -> [u8; 32] {
    *b"peer-test key, 32 bytes long...."
}

fn wrong_key() -> [u8; 32] {
    let mut k = key();
    k[3] ^= 0x10;
    k
}

fn header(system_id: u8, component_id: u8) -> MavHeader {
    MavHeader {
        system_id,
        component_id,
        sequence: 0,
    }
}

/// A `udpin` link on a port the kernel picks, and its address.
async fn listen(signing: Option<SigningConfig>) -> (Link, SocketAddr) {
    let link = Link::connect_with("udpin:127.0.0.1:0", 1, 191, signing)
        .await
        .unwrap();
    let at = link.local_addr().expect("a UDP link has a local address");
    assert_ne!(at.port(), 0, "the bound port, not the requested 0");
    (link, at)
}

/// A plain socket that can read what the link sends it.
fn socket() -> UdpSocket {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    s
}

/// Receive `n` frames on `link` (whatever their signature), with a deadline.
async fn drain(link: &Link, n: usize) -> Vec<SignatureStatus> {
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let r = tokio::time::timeout(WAIT, link.recv_frame())
            .await
            .expect("frames lost on loopback")
            .unwrap();
        out.push(r.signature);
    }
    out
}

/// Datagrams `s` receives until it has been quiet for its read timeout.
fn received(s: &UdpSocket) -> usize {
    let mut buf = [0u8; 512];
    let mut n = 0;
    while s.recv(&mut buf).is_ok() {
        n += 1;
    }
    n
}

async fn send_n(link: &Link, n: usize) {
    for _ in 0..n {
        link.send(&encode::heartbeat_onboard()).await.unwrap();
    }
}

#[tokio::test(flavor = "current_thread")]
async fn with_a_key_unsigned_and_forged_frames_do_not_divert_the_output() {
    let (daemon, at) = listen(Some(SigningConfig::new(key(), 0))).await;
    let px4 = socket();
    let signed = SigningConfig::new(key(), 1);
    px4.send_to(
        &frame_bytes(header(1, 1), &encode::heartbeat_onboard(), Some(&signed)),
        at,
    )
    .unwrap();
    assert_eq!(drain(&daemon, 1).await, [SignatureStatus::Verified]);
    assert_eq!(daemon.peer(), Some(px4.local_addr().unwrap()));

    // The attack of the issue: a burst from a foreign socket, PX4's identity claimed,
    // unsigned and signed with another key, interleaved with the motor stream.
    let attacker = socket();
    let forged = SigningConfig::new(wrong_key(), 1);
    let unsigned = frame_bytes(header(1, 1), &encode::heartbeat_onboard(), None);
    const BURST: usize = 500;
    let mut rejected = 0;
    for k in 0..BURST {
        let bytes = if k % 2 == 0 {
            unsigned.clone()
        } else {
            frame_bytes(header(1, 1), &encode::heartbeat_onboard(), Some(&forged))
        };
        attacker.send_to(&bytes, at).unwrap();
        if k % 50 == 49 {
            // What the link has read so far, then a motor message.
            let statuses = drain(&daemon, 50).await;
            rejected += statuses
                .iter()
                .filter(|s| **s == SignatureStatus::Rejected)
                .count();
            send_n(&daemon, 1).await;
        }
    }
    assert_eq!(rejected, BURST / 2);
    send_n(&daemon, 10).await;
    assert_eq!(received(&attacker), 0, "nothing went to the attacker");
    assert_eq!(received(&px4), 10 + BURST / 50, "all of it went to PX4");
    assert_eq!(daemon.peer(), Some(px4.local_addr().unwrap()));
    assert_eq!(daemon.peer_changes(), 0);
}

#[tokio::test(flavor = "current_thread")]
async fn without_a_key_only_pinned_identities_move_the_peer_and_a_move_is_counted() {
    let (daemon, at) = listen(None).await;
    let daemon = daemon.with_peer_rule(PeerRule::Senders(vec![PeerSender {
        system: 1,
        component: Some(1),
        unsigned: true,
    }]));
    let hb = |s, c| frame_bytes(header(s, c), &encode::heartbeat_onboard(), None);
    let px4 = socket();
    px4.send_to(&hb(1, 1), at).unwrap();
    drain(&daemon, 1).await;
    let stranger = socket();
    for (s, c) in [(9, 9), (1, 191), (255, 190), (1, 2)] {
        stranger.send_to(&hb(s, c), at).unwrap();
    }
    drain(&daemon, 4).await;
    send_n(&daemon, 3).await;
    assert_eq!(received(&stranger), 0);
    assert_eq!(received(&px4), 3);
    assert_eq!(daemon.peer_changes(), 0);

    // PX4 restarted on another socket: the peer follows it, and the move is an event.
    let restarted = socket();
    restarted.send_to(&hb(1, 1), at).unwrap();
    drain(&daemon, 1).await;
    assert_eq!(daemon.peer_changes(), 1);
    let change = daemon.last_peer_change().unwrap();
    assert_eq!(change.from, px4.local_addr().unwrap());
    assert_eq!(change.to, restarted.local_addr().unwrap());
    assert_eq!(change.sender, Endpoint::new(1, 1));
    send_n(&daemon, 2).await;
    assert_eq!(received(&restarted), 2);
}

#[tokio::test(flavor = "current_thread")]
async fn an_identity_that_signed_cannot_move_the_peer_unsigned() {
    let (daemon, at) = listen(Some(SigningConfig::new(key(), 0))).await;
    let daemon = daemon.with_peer_rule(PeerRule::Senders(vec![PeerSender {
        system: 1,
        component: Some(1),
        unsigned: true,
    }]));
    let px4 = socket();
    let signed = SigningConfig::new(key(), 1);
    px4.send_to(
        &frame_bytes(header(1, 1), &encode::heartbeat_onboard(), Some(&signed)),
        at,
    )
    .unwrap();
    drain(&daemon, 1).await;
    let spoofer = socket();
    spoofer
        .send_to(
            &frame_bytes(header(1, 1), &encode::heartbeat_onboard(), None),
            at,
        )
        .unwrap();
    assert_eq!(drain(&daemon, 1).await, [SignatureStatus::Unsigned]);
    send_n(&daemon, 2).await;
    assert_eq!(received(&spoofer), 0);
    assert_eq!(received(&px4), 2);
}

#[tokio::test(flavor = "current_thread")]
async fn critical_messages_reach_every_authenticated_ground_station() {
    let (daemon, at) = listen(Some(SigningConfig::new(key(), 0))).await;
    let gcs = |link_id| SigningConfig::new(key(), link_id);
    let (a, b, forger) = (socket(), socket(), socket());
    let hb = encode::heartbeat_gcs();
    a.send_to(&frame_bytes(header(255, 190), &hb, Some(&gcs(1))), at)
        .unwrap();
    b.send_to(&frame_bytes(header(254, 190), &hb, Some(&gcs(2))), at)
        .unwrap();
    // The operator-blinding attempt: a wrongly signed frame after them.
    let forged = SigningConfig::new(wrong_key(), 3);
    forger
        .send_to(&frame_bytes(header(255, 190), &hb, Some(&forged)), at)
        .unwrap();
    drain(&daemon, 3).await;
    assert_eq!(
        daemon.recent_peers(Duration::from_secs(5)),
        vec![b.local_addr().unwrap(), a.local_addr().unwrap()]
    );
    let off = encode::statustext(Severity::Critical, "motors off").remove(0);
    let n = daemon
        .send_to_recent_peers(&off, Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(n, 2);
    send_n(&daemon, 1).await;
    assert_eq!(
        received(&a),
        1,
        "the earlier station gets the critical message"
    );
    assert_eq!(
        received(&b),
        2,
        "the last one gets it and the ordinary reply"
    );
    assert_eq!(received(&forger), 0);
}

#[tokio::test(flavor = "current_thread")]
async fn a_held_back_signed_frame_of_a_new_stream_is_refused() {
    let (daemon, at) = listen(Some(SigningConfig::new(key(), 0))).await;
    let gcs = SigningConfig::new(key(), 4);
    let disarm = encode::command_long(Endpoint::new(1, 191), Command::Arm(false)).unwrap();
    let s = socket();
    // Captured 25 s ago and delivered now (the attack), then one signed 1 s ago on
    // another stream (a ground station whose clock is a second behind).
    let held = frame_bytes_signed_ago(header(255, 190), &disarm, &gcs, Duration::from_secs(25));
    s.send_to(&held, at).unwrap();
    let recent = frame_bytes_signed_ago(header(255, 191), &disarm, &gcs, Duration::from_secs(1));
    s.send_to(&recent, at).unwrap();
    assert_eq!(
        drain(&daemon, 2).await,
        [SignatureStatus::Replayed, SignatureStatus::Verified]
    );
    assert!(link::signing::NEW_STREAM_WINDOW <= Duration::from_secs(5));
}
