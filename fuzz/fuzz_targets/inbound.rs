//! Fuzz target `inbound`: hostile bytes through the daemon's inbound path, from the frame
//! decoder to the controller input; the check is [`scratchteam_fuzz::check_inbound_bytes`]
//! (fuzz/src/lib.rs). Run: `.ci/fuzz [SECONDS]` (stable) or `cargo fuzz run inbound`.

#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    scratchteam_fuzz::check_inbound_bytes(data);
});
