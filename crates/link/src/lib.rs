//! The MAVLink boundary of scratchteam: PX4 / mocap / ground-station messages to and from
//! paper-frame domain types.
//!
//! - [`frames`]: the only place that converts NED/FRD <-> the paper's frame;
//! - [`types`]: domain values (no MAVLink type in them);
//! - [`decode()`]: MAVLink message -> [`Inbound`], every float checked;
//! - [`encode`]: outbound message builders, motor output (pluggable), telemetry;
//! - [`connection`]: an async MAVLink 2 [`Link`] with optional signing, and the same
//!   frame reading over a byte buffer ([`parse_frames`]);
//! - [`tlog`]: `.tlog` flight records of every frame a [`Link`] sends and receives.
//!
//! The MAVLink dialect is rust-mavlink's `common`, re-exported as [`mav`].

pub mod connection;
pub mod decode;
pub mod encode;
pub mod frames;
pub mod tlog;
pub mod types;
mod udp;

pub use connection::{
    FrameParser, Link, LinkError, Received, SignatureStatus, SigningConfig, frame_bytes,
    parse_frames,
};
pub use decode::{DecodeError, decode};
pub use encode::{EncodeError, MotorOutput, decode_motor, motor_message};
pub use tlog::TlogWriter;
pub use types::*;

/// The MAVLink `common` dialect (messages, enums) and the frame header.
pub mod mav {
    pub use mavlink::MavHeader;
    pub use mavlink::dialects::common::*;
}
