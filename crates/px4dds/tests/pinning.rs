//! Real participants on 127.0.0.1 (rustdds, one process): the companion reads PX4's state
//! only from the pinned agent, and nothing it receives ends its input.
//!
//! An 8-byte vehicle_status from the agent is dropped with an error naming the message,
//! and the agent's next good sample is read; a good sample from a stranger is refused,
//! naming the stranger.

mod common;

use std::time::{Duration, Instant};

use px4dds::offboard::Input;
use px4dds::topics::Px4Topic;
use px4dds::transport::{DdsConfig, Polled, Px4Dds};

use common::{R, participant, status};

/// Polls `c` until `done` says so of everything polled so far, for at most 10 s.
fn poll_until(c: &mut Px4Dds, mut step: impl FnMut(), done: impl Fn(&Polled) -> bool) -> Polled {
    let mut all = Polled::default();
    let start = Instant::now();
    while !done(&all) {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "{} inputs, bad {:?}, strangers {:?}",
            all.inputs.len(),
            all.bad,
            all.strangers
        );
        step();
        std::thread::sleep(Duration::from_millis(20));
        let p = c.poll();
        all.inputs.extend(p.inputs);
        all.bad.extend(p.bad);
        all.strangers.extend(p.strangers);
    }
    all
}

fn statuses(p: &Polled) -> Vec<u8> {
    p.inputs
        .iter()
        .filter_map(|i| match i {
            Input::Status(s) => Some(s.nav_state),
            _ => None,
        })
        .collect()
}

#[test]
fn only_the_pinned_agent_is_read_and_a_bad_sample_is_dropped() {
    let domain = 90 + (std::process::id() % 60) as u16;
    let mut companion = participant(DdsConfig::gate(domain, None, R));
    let agent = participant(DdsConfig::px4_side(domain, None, R));
    let stranger = participant(DdsConfig::px4_side(domain, None, R));
    assert_ne!(agent.id(), stranger.id());
    companion.pin(agent.id());

    // Discovery: the agent's samples arrive.
    let publish = |p: &Px4Dds, sample: &[u8]| p.publish(Px4Topic::VehicleStatus, sample).unwrap();
    poll_until(
        &mut companion,
        || publish(&agent, &status(14)),
        |p| !statuses(p).is_empty(),
    );
    // The stranger's samples (once it is matched too) are refused, naming it.
    let p = poll_until(
        &mut companion,
        || publish(&stranger, &status(4)),
        |p| !p.strangers.is_empty(),
    );
    assert!(!statuses(&p).contains(&4), "{p:?}");
    assert_eq!(p.strangers[0], (Px4Topic::VehicleStatus, stranger.id()));
    // An 8-byte sample from the agent: dropped, named; the next good one is read.
    let p = poll_until(
        &mut companion,
        || {
            publish(&agent, &[0, 1, 0, 0, 0xde, 0xad, 0xbe, 0xef]);
            publish(&agent, &status(14))
        },
        |p| !p.bad.is_empty() && !statuses(p).is_empty(),
    );
    let e = p.bad[0].to_string();
    assert!(e.contains("VehicleStatus") && e.contains("8 bytes"), "{e}");
}
