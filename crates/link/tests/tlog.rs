//! `.tlog` recording of two `Link`s sharing one writer over UDP: every frame sent and
//! received, byte for byte, signed frames included.

use std::time::Duration;

use link::mav::MavMessage;
use link::tlog::{TlogWriter, parse};
use link::*;
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};

const WAIT: Duration = Duration::from_secs(5);
const KEY: &str = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";

fn message_of(frame: &[u8]) -> (MavHeader, MavMessage) {
    let mut bytes = [0u8; mavlink::consts::MAX_FRAME_SIZE];
    bytes[..frame.len()].copy_from_slice(frame);
    let raw = MAVLinkV2MessageRaw::from_bytes_unparsed(bytes);
    assert!(raw.has_valid_crc::<MavMessage>(), "CRC of a recorded frame");
    let h = MavHeader {
        system_id: raw.system_id(),
        component_id: raw.component_id(),
        sequence: raw.sequence(),
    };
    let m = MavMessage::parse(MavlinkVersion::V2, raw.message_id(), raw.payload()).unwrap();
    (h, m)
}

#[tokio::test(flavor = "current_thread")]
async fn two_links_record_every_frame_into_one_tlog() {
    let dir = std::env::temp_dir().join(format!("link-tlog-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("shared.tlog");
    let tlog = TlogWriter::create(&path).unwrap();
    let sign = || Some(SigningConfig::from_hex(KEY, 1).unwrap());
    let a = Link::connect_with("udpin:127.0.0.1:0", 1, 191, sign())
        .await
        .unwrap()
        .record_to(tlog.clone());
    let port = a.local_addr().unwrap().port();
    let b = Link::connect_with(&format!("udpout:127.0.0.1:{port}"), 7, 1, sign())
        .await
        .unwrap()
        .record_to(tlog.clone());
    assert!(a.tlog().is_some());

    // a (udpin) has no peer yet: nothing goes on the wire, nothing is recorded.
    let hb = encode::heartbeat_px4(encode::VehicleType::Quadrotor, false, 3);
    assert_eq!(a.send(&hb).await.unwrap(), 0);
    assert_eq!(tlog.frames(), 0);

    let before = tlog::unix_time_us();
    b.send(&hb).await.unwrap();
    let (h, _) = tokio::time::timeout(WAIT, a.recv()).await.unwrap().unwrap();
    assert_eq!((h.system_id, h.component_id), (7, 1));
    let ack = encode::command_ack(Endpoint::new(7, 1), 400, CommandResult::Accepted).unwrap();
    assert!(a.send(&ack).await.unwrap() > 0);
    tokio::time::timeout(WAIT, b.recv()).await.unwrap().unwrap();
    assert_eq!(tlog.frames(), 4, "b sent, a received, a sent, b received");
    drop((a, b));
    drop(tlog);

    let recs = parse(&std::fs::read(&path).unwrap());
    assert_eq!(recs.len(), 4);
    let after = tlog::unix_time_us();
    for r in &recs {
        assert!(
            r.unix_us >= before && r.unix_us <= after,
            "UNIX microseconds"
        );
        assert_eq!(r.frame[0], 0xFD, "MAVLink 2");
        assert_eq!(r.frame[2] & 1, 1, "signed, signature recorded");
        assert_eq!(r.frame.len(), 12 + r.frame[1] as usize + 13);
    }
    // What was sent is what was received, byte for byte.
    assert_eq!(recs[0].frame, recs[1].frame);
    assert_eq!(recs[2].frame, recs[3].frame);
    let (h, m) = message_of(&recs[0].frame);
    assert_eq!((h.system_id, h.component_id), (7, 1));
    assert!(matches!(m, MavMessage::HEARTBEAT(_)));
    let (h, m) = message_of(&recs[2].frame);
    assert_eq!((h.system_id, h.component_id), (1, 191));
    assert!(matches!(m, MavMessage::COMMAND_ACK(_)));
    std::fs::remove_dir_all(&dir).ok();
}
