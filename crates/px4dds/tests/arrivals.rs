//! Real participants on 127.0.0.1 (rustdds, one process): the waker given to
//! `wake_on_arrival` is woken when a sample reaches a drained reader, and not while none
//! comes, so a receive loop can sleep until there is something to take.

mod common;

use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::{Duration, Instant};

use px4dds::offboard::Input;
use px4dds::topics::Px4Topic;
use px4dds::transport::{DdsConfig, Px4Dds, waker_calling};

use common::{R, participant, status};

fn statuses(c: &mut Px4Dds) -> Vec<u8> {
    c.poll()
        .inputs
        .into_iter()
        .filter_map(|i| match i {
            Input::Status(s) => Some(s.nav_state),
            _ => None,
        })
        .collect()
}

#[test]
fn a_sample_wakes_the_waker_and_is_there_to_take() {
    let domain = 150 + (std::process::id() % 60) as u16;
    let mut companion = participant(DdsConfig::gate(domain, None, R));
    let agent = participant(DdsConfig::px4_side(domain, None, R));
    let (tx, woken) = mpsc::channel();
    let tx = std::sync::Mutex::new(tx);
    companion.wake_on_arrival(waker_calling(move || {
        let _ = tx.lock().unwrap().send(Instant::now());
    }));
    // The readers keep the waker once a poll has drained them.
    assert!(statuses(&mut companion).is_empty());

    // Discovery: publish until the first wake; the sample that woke it is there to take.
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "no wake in 10 s of publishing"
        );
        agent.publish(Px4Topic::VehicleStatus, &status(14)).unwrap();
        if woken.recv_timeout(Duration::from_millis(50)).is_ok() {
            break;
        }
    }
    assert!(statuses(&mut companion).contains(&14));
    while woken.try_recv().is_ok() {}

    // Nothing sent: no wake.
    assert_eq!(
        woken.recv_timeout(Duration::from_millis(300)),
        Err(RecvTimeoutError::Timeout),
        "woken with nothing sent"
    );

    // One sample: one wake, and the sample is taken right after it.
    agent.publish(Px4Topic::VehicleStatus, &status(4)).unwrap();
    woken
        .recv_timeout(Duration::from_secs(5))
        .expect("a published sample wakes the watch");
    assert_eq!(statuses(&mut companion), vec![4]);

    // Not polled since the last wake: rustdds holds no waker, so a second sample does not
    // wake again until a poll has drained the reader; that poll takes both.
    agent.publish(Px4Topic::VehicleStatus, &status(5)).unwrap();
    woken
        .recv_timeout(Duration::from_secs(5))
        .expect("the drained reader wakes again");
    agent.publish(Px4Topic::VehicleStatus, &status(6)).unwrap();
    assert_eq!(
        woken.recv_timeout(Duration::from_millis(300)),
        Err(RecvTimeoutError::Timeout),
        "one wake per drain"
    );
    assert_eq!(statuses(&mut companion), vec![5, 6]);
}
