//! What the participant tests share: loopback-only participants and a vehicle_status sample.

use px4dds::Release;
use px4dds::transport::{DdsConfig, Px4Dds, only_networks};
use px4dds::wire::{self, Status};

/// The release the tests speak.
pub const R: Release = Release::V1_16;

/// A participant of `config` on 127.0.0.1 only.
pub fn participant(config: DdsConfig) -> Px4Dds {
    let mut config = config;
    config.only_networks = only_networks(&[]);
    Px4Dds::new(&config).unwrap()
}

/// A vehicle_status sample, armed, in `nav_state`.
pub fn status(nav_state: u8) -> Vec<u8> {
    wire::vehicle_status(
        R,
        &Status {
            timestamp_us: 0,
            nav_state,
            arming_state: 2,
            failsafe: false,
        },
    )
}
