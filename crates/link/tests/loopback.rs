//! Two `Link`s over UDP on 127.0.0.1: messages and frame conversion end to end, garbage
//! tolerance, and signing.

use std::time::Duration;

use link::encode;
use link::mav::MavMessage;
use link::*;
use nalgebra::{UnitQuaternion, Vector3};

const WAIT: Duration = Duration::from_secs(5);

/// The port a `udpin:127.0.0.1:0` link was given.
fn port_of(l: &Link) -> u16 {
    l.local_addr().expect("a UDP link").port()
}

async fn pair(sign_a: Option<SigningConfig>, sign_b: Option<SigningConfig>) -> (Link, Link, u16) {
    let daemon = Link::connect_with("udpin:127.0.0.1:0", 1, 191, sign_a)
        .await
        .unwrap();
    let port = port_of(&daemon);
    let bridge = Link::connect_with(&format!("udpout:127.0.0.1:{port}"), 7, 1, sign_b)
        .await
        .unwrap();
    (daemon, bridge, port)
}

async fn recv_decoded(l: &Link) -> (Endpoint, Inbound) {
    let (h, m) = tokio::time::timeout(WAIT, l.recv())
        .await
        .expect("timed out")
        .unwrap();
    (
        Endpoint::new(h.system_id, h.component_id),
        decode(&h, &m).unwrap(),
    )
}

#[tokio::test(flavor = "current_thread")]
async fn heartbeat_odometry_and_ack() {
    let (daemon, bridge, _) = pair(None, None).await;

    bridge
        .send(&encode::heartbeat_px4(
            encode::VehicleType::Quadrotor,
            false,
            3,
        ))
        .await
        .unwrap();
    let pose = PoseSample {
        time_us: 42_000_000,
        position: Vector3::new(1.0, -2.0, 0.5),
        velocity: Some(Vector3::new(0.1, 0.2, -0.3)),
        attitude: UnitQuaternion::from_euler_angles(0.05, -0.1, 1.2),
        body_rates: Some(Vector3::new(0.0, 0.1, -0.2)),
    };
    bridge.send(&encode::odometry(&pose)).await.unwrap();

    let (from, hb) = recv_decoded(&daemon).await;
    assert_eq!(from, Endpoint::new(7, 1));
    let Inbound::Heartbeat(hb) = hb else {
        panic!("{hb:?}")
    };
    assert_eq!((hb.system, hb.component, hb.armed), (7, 1, false));
    assert_eq!(hb.px4_main_mode(), Some(3));

    let (_, od) = recv_decoded(&daemon).await;
    let Inbound::Pose(got) = od else {
        panic!("{od:?}")
    };
    assert_eq!(got.time_us, pose.time_us);
    assert!((got.position - pose.position).norm() < 1e-5);
    assert!((got.velocity.unwrap() - pose.velocity.unwrap()).norm() < 1e-5);
    assert!(got.attitude.angle_to(&pose.attitude) < 1e-6);
    assert!((got.body_rates.unwrap() - pose.body_rates.unwrap()).norm() < 1e-6);

    // The udpin side replies to whoever spoke last.
    let ack = encode::command_ack(from, 400, CommandResult::Accepted).unwrap();
    assert!(daemon.send(&ack).await.unwrap() > 0);
    let (from, ack) = recv_decoded(&bridge).await;
    assert_eq!(from, Endpoint::new(1, 191));
    let Inbound::CommandAck(ack) = ack else {
        panic!("{ack:?}")
    };
    assert_eq!(ack.target, Endpoint::new(7, 1));
    assert_eq!(
        ack.body,
        CommandAck {
            command: 400,
            result: CommandResult::Accepted
        }
    );
}

#[tokio::test(flavor = "current_thread")]
async fn sequence_numbers_increment() {
    let (daemon, bridge, _) = pair(None, None).await;
    for _ in 0..3 {
        bridge.send(&encode::heartbeat_onboard()).await.unwrap();
    }
    let mut seqs = Vec::new();
    for _ in 0..3 {
        let (h, _) = tokio::time::timeout(WAIT, daemon.recv())
            .await
            .unwrap()
            .unwrap();
        seqs.push(h.sequence);
    }
    assert_eq!(seqs, [0, 1, 2]);
}

#[tokio::test(flavor = "current_thread")]
async fn garbage_does_not_stop_the_receiver() {
    let (daemon, bridge, port) = pair(None, None).await;
    let raw = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    // Deterministic pseudo-random bytes, sprinkled with MAVLink 2 start markers and a
    // truncated frame header, so the frame decoder has to resynchronize.
    let mut x: u32 = 0x1234_5678;
    for i in 0..200 {
        let len = 1 + (i * 37) % 300;
        let mut buf: Vec<u8> = (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                x as u8
            })
            .collect();
        if i % 3 == 0 {
            buf[0] = 0xFD;
        }
        if i % 5 == 0 && len > 10 {
            buf[..4].copy_from_slice(&[0xFD, 0x09, 0x00, 0x00]);
        }
        raw.send_to(&buf, ("127.0.0.1", port)).unwrap();
    }
    // A valid but unknown message id with a correct-looking header is garbage too.
    raw.send_to(
        &[
            0xFD, 0x01, 0x00, 0x00, 0x00, 0x01, 0x01, 0xFF, 0xFF, 0x00, 0x00, 0x00, 0x00,
        ],
        ("127.0.0.1", port),
    )
    .unwrap();
    // A dangling partial frame from the garbage may hold back (not lose) the bytes that
    // follow until it is complete (at most 280 bytes) and fails its CRC, as on a serial
    // line; keep sending heartbeats until one arrives.
    for _ in 0..50 {
        bridge.send(&encode::heartbeat_onboard()).await.unwrap();
        if let Ok(r) = tokio::time::timeout(Duration::from_millis(100), daemon.recv()).await {
            let (h, m) = r.unwrap();
            assert_eq!((h.system_id, h.component_id), (7, 1));
            let hb = decode(&h, &m).unwrap();
            assert!(matches!(hb, Inbound::Heartbeat(h) if h.mav_type == 18));
            return;
        }
    }
    panic!("no heartbeat after the garbage");
}

fn key() -> [u8; 32] {
    let mut k = [0u8; 32];
    for (i, b) in k.iter_mut().enumerate() {
        *b = i as u8 * 7;
    }
    k
}

#[tokio::test(flavor = "current_thread")]
async fn signed_frames_are_verified() {
    let (daemon, bridge, _) = pair(
        Some(SigningConfig::new(key(), 1)),
        Some(SigningConfig::new(key(), 2)),
    )
    .await;
    bridge.send(&encode::heartbeat_onboard()).await.unwrap();
    let r = tokio::time::timeout(WAIT, daemon.recv_frame())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(r.signature, SignatureStatus::Verified);
    assert!(matches!(r.message, MavMessage::HEARTBEAT(_)));
}

#[tokio::test(flavor = "current_thread")]
async fn wrong_key_and_unsigned_frames_are_dropped() {
    let mut other = key();
    other[0] ^= 1;
    let daemon = Link::connect_with(
        "udpin:127.0.0.1:0",
        1,
        191,
        Some(SigningConfig::new(key(), 1)),
    )
    .await
    .unwrap();
    let port = port_of(&daemon);
    let forger = Link::connect_with(
        &format!("udpout:127.0.0.1:{port}"),
        9,
        1,
        Some(SigningConfig::new(other, 1)),
    )
    .await
    .unwrap();
    let plain = Link::connect(&format!("udpout:127.0.0.1:{port}"), 8, 1)
        .await
        .unwrap();
    let good = Link::connect_with(
        &format!("udpout:127.0.0.1:{port}"),
        7,
        1,
        Some(SigningConfig::new(key(), 3)),
    )
    .await
    .unwrap();

    forger.send(&encode::heartbeat_onboard()).await.unwrap();
    let r = tokio::time::timeout(WAIT, daemon.recv_frame())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(r.signature, SignatureStatus::Rejected);

    forger.send(&encode::heartbeat_onboard()).await.unwrap();
    plain.send(&encode::heartbeat_onboard()).await.unwrap();
    good.send(&encode::heartbeat_onboard()).await.unwrap();
    let (h, _) = tokio::time::timeout(WAIT, daemon.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(
        h.system_id, 7,
        "only the correctly signed frame passes recv()"
    );
    assert_eq!(daemon.skipped(), 2);

    // Without a key the receiver still sees that a frame was signed.
    let open = Link::connect("udpin:127.0.0.1:0", 1, 191).await.unwrap();
    let port2 = port_of(&open);
    let signer = Link::connect_with(
        &format!("udpout:127.0.0.1:{port2}"),
        7,
        1,
        Some(SigningConfig::new(key(), 3)),
    )
    .await
    .unwrap();
    signer.send(&encode::heartbeat_onboard()).await.unwrap();
    let r = tokio::time::timeout(WAIT, open.recv_frame())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(r.signature, SignatureStatus::Unchecked);
}

#[tokio::test(flavor = "current_thread")]
async fn bad_address_is_an_error() {
    assert!(Link::connect("nonsense:1:2", 1, 191).await.is_err());
}

#[tokio::test(flavor = "current_thread")]
async fn replays_are_refused_on_every_link_of_one_key() {
    let cfg = SigningConfig::new(key(), 0);
    let a = Link::connect_with("udpin:127.0.0.1:0", 1, 191, Some(cfg.with_link_id(0)))
        .await
        .unwrap();
    let b = Link::connect_with("udpin:127.0.0.1:0", 1, 191, Some(cfg.with_link_id(1)))
        .await
        .unwrap();
    let (p1, p2) = (port_of(&a), port_of(&b));

    // Capture one signed frame's bytes.
    let cap = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    cap.set_read_timeout(Some(WAIT)).unwrap();
    let signer = Link::connect_with(
        &format!("udpout:{}", cap.local_addr().unwrap()),
        255,
        190,
        Some(SigningConfig::new(key(), 5)),
    )
    .await
    .unwrap();
    signer.send(&encode::heartbeat_onboard()).await.unwrap();
    let mut buf = [0u8; 512];
    let n = cap.recv(&mut buf).unwrap();
    let frame = &buf[..n];

    let out = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    out.send_to(frame, ("127.0.0.1", p1)).unwrap();
    assert_eq!(status(&a).await, SignatureStatus::Verified);
    out.send_to(frame, ("127.0.0.1", p1)).unwrap();
    assert_eq!(status(&a).await, SignatureStatus::Replayed);
    // The other link of the same key knows the stream too.
    out.send_to(frame, ("127.0.0.1", p2)).unwrap();
    assert_eq!(status(&b).await, SignatureStatus::Replayed);
    // recv() drops replays; the next fresh frame passes.
    out.send_to(frame, ("127.0.0.1", p1)).unwrap();
    signer.send(&encode::heartbeat_onboard()).await.unwrap();
    let m = cap.recv(&mut buf).unwrap();
    out.send_to(&buf[..m], ("127.0.0.1", p1)).unwrap();
    let (h, _) = tokio::time::timeout(WAIT, a.recv()).await.unwrap().unwrap();
    assert_eq!(h.system_id, 255);
    assert_eq!(a.skipped(), 1);
}

async fn status(l: &Link) -> SignatureStatus {
    tokio::time::timeout(WAIT, l.recv_frame())
        .await
        .unwrap()
        .unwrap()
        .signature
}

#[tokio::test(flavor = "current_thread")]
async fn mavlink1_frames_are_counted_and_skipped() {
    let daemon = Link::connect("udpin:127.0.0.1:0", 1, 191).await.unwrap();
    let port = port_of(&daemon);
    let client = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let header = |sequence| mavlink::MavHeader {
        system_id: 255,
        component_id: 190,
        sequence,
    };
    let arm = encode::command_long(Endpoint::new(1, 191), Command::Arm(true)).unwrap();
    for seq in 0..3 {
        let mut v1 = mavlink::MAVLinkV1MessageRaw::new();
        v1.serialize_message(header(seq), &arm);
        client.send_to(v1.raw_bytes(), ("127.0.0.1", port)).unwrap();
    }
    let v2 = frame_bytes(header(3), &encode::heartbeat_gcs(), None);
    client.send_to(&v2, ("127.0.0.1", port)).unwrap();
    let (from, inbound) = recv_decoded(&daemon).await;
    assert_eq!(from, Endpoint::new(255, 190));
    assert!(matches!(inbound, Inbound::Heartbeat(_)), "{inbound:?}");
    assert_eq!(
        daemon.mavlink1_frames(),
        3,
        "the MAVLink 1 ARM was not taken"
    );
    assert_eq!(daemon.skipped(), 3);
}

#[tokio::test(flavor = "current_thread")]
async fn a_batch_is_one_datagram_of_frames_in_order_split_at_the_mtu() {
    let raw = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    raw.set_read_timeout(Some(WAIT)).unwrap();
    let port = raw.local_addr().unwrap().port();
    let shim = Link::connect(&format!("udpout:127.0.0.1:{port}"), 1, 1)
        .await
        .unwrap();
    let mocap = Endpoint::new(200, 197);
    let pose = PoseSample {
        time_us: 5_000,
        position: Vector3::new(1.0, -2.0, 0.5),
        velocity: Some(Vector3::new(0.1, 0.2, -0.3)),
        attitude: UnitQuaternion::from_euler_angles(0.05, -0.1, 1.2),
        body_rates: Some(Vector3::new(0.0, 0.1, -0.2)),
    };
    let hb = encode::heartbeat_onboard();
    let odometry = encode::odometry(&pose);
    let me = shim.endpoint();
    let mut buf = [0u8; 65_536];
    let mut datagram = || {
        let n = raw.recv(&mut buf).unwrap();
        parse_frames(&buf[..n], None)
            .map(|r| (r.header.sequence, r.header.system_id, r.message))
            .collect::<Vec<_>>()
    };

    let sent = shim
        .send_batch(&[(me, &hb), (mocap, &odometry), (me, &hb)])
        .await
        .unwrap();
    let frames = datagram();
    assert_eq!(frames.len(), 3, "one datagram holds the whole batch");
    let seqs: Vec<u8> = frames.iter().map(|f| f.0).collect();
    assert_eq!(seqs, [0, 1, 2]);
    assert_eq!(frames[1].1, 200, "each frame from its own sender");
    assert!(matches!(frames[1].2, MavMessage::ODOMETRY(_)));
    assert!(sent > 3 * 12, "{sent} bytes");

    // More than fits in an Ethernet MTU: several datagrams, none larger, nothing lost.
    let many = vec![(mocap, &odometry); 12];
    let sent = shim.send_batch(&many).await.unwrap();
    assert!(sent > connection::MAX_BATCH_DATAGRAM, "{sent} bytes");
    let mut got = Vec::new();
    while got.len() < many.len() {
        let n = raw.recv(&mut buf).unwrap();
        assert!(n <= connection::MAX_BATCH_DATAGRAM, "a {n}-byte datagram");
        got.extend(parse_frames(&buf[..n], None).map(|r| r.header.sequence));
    }
    assert_eq!(
        got,
        (3..15).collect::<Vec<u8>>(),
        "in order, every frame once"
    );

    // A MAVLink receiver (our Link) takes each frame of a batch.
    let (daemon, bridge, _) = pair(None, None).await;
    bridge
        .send_batch(&[(bridge.endpoint(), &hb), (mocap, &odometry)])
        .await
        .unwrap();
    let (from, first) = recv_decoded(&daemon).await;
    assert!(matches!(first, Inbound::Heartbeat(_)), "{first:?}");
    assert_eq!(from, bridge.endpoint());
    let (from, second) = recv_decoded(&daemon).await;
    assert!(matches!(second, Inbound::Pose(_)), "{second:?}");
    assert_eq!(from, mocap);
}
