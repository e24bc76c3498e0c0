//! The MAVLink boundary of scratchteam: PX4 / mocap / ground-station messages to and from
//! paper-frame domain types.
//!
//! - [`ned`]: the only place that converts coordinates, NED/FRD <-> the paper's z-up frame
//!   ("frame" in this crate always means a MAVLink wire frame);
//! - [`types`]: domain values (no MAVLink type in them);
//! - [`decode()`]: MAVLink message -> [`Inbound`], every float checked;
//! - [`encode`]: outbound message builders and telemetry; [`motor`]: the motor output;
//!   [`autopilot`]: what a PX4-like autopilot sends to standard clients (the SITL shim);
//! - [`wire`]: MAVLink 2 framing without a socket (message <-> frame bytes,
//!   [`parse_frames`]); [`signing`]: the key and the replay protection;
//! - [`connection`]: the async [`Link`], whose reply peer [`peer`] pins; [`setup`]: the
//!   links of a process with one key and one recorder ([`LinkSet`]);
//! - [`error`]: [`LinkError`], [`KeyError`];
//! - [`record_file`]: a file written by its own thread through a bounded queue;
//! - [`tlog`]: `.tlog` flight records of every frame a [`Link`] sends and receives.
//!
//! Module imports run one way: `connection` -> `udp` -> `peer`, `wire` -> `signing` ->
//! `error`; nothing imports `connection` but `setup`.
//!
//! The MAVLink dialect is rust-mavlink's `common`, re-exported as [`mav`].
//!
//! `connection`, `udp` and `setup` (the sockets, tokio, rust-mavlink's transports) are the
//! `io` feature, on by default; without it the crate is pure (the decision crate's view).

pub mod autopilot;
#[cfg(feature = "io")]
pub mod connection;
pub mod decode;
pub mod encode;
pub mod error;
pub mod motor;
pub mod ned;
pub mod peer;
pub mod record_file;
#[cfg(feature = "io")]
pub mod setup;
pub mod signing;
pub mod tlog;
pub mod types;
#[cfg(feature = "io")]
mod udp;
pub mod wire;

#[cfg(feature = "io")]
pub use connection::Link;
pub use decode::{DecodeError, decode};
pub use encode::EncodeError;
pub use error::{KeyError, LinkError};
pub use motor::{MotorOutput, decode_motor, motor_message};
pub use peer::{Observed, PeerChange, PeerRule, PeerSender, PeerVerdict, Peers};
pub use record_file::RecordFile;
#[cfg(feature = "io")]
pub use setup::LinkSet;
pub use signing::{SignatureStatus, SigningConfig};
pub use tlog::TlogWriter;
pub use types::*;
pub use wire::{FrameParser, Received, frame_bytes, frame_bytes_signed_ago, parse_frames};

/// The MAVLink `common` dialect (messages, enums) and the frame header.
pub mod mav {
    pub use mavlink::MavHeader;
    pub use mavlink::dialects::common::*;
}
