//! The flight daemon's decisions, below its runtime: every module here takes values and
//! the instant they are handled at and returns values. No socket, no clock read, no tokio,
//! no DDS (`.ci/layering` checks the dependency graph); the daemon (`crates/daemon`) is the
//! shell around it that receives, ticks, sends and records.
//!
//! - [`accept`]: the acceptance rule every received MAVLink frame is judged by;
//! - [`core`]: the decision core, [`core::Core::handle`] `(input, now) -> outputs`;
//! - [`handshake`]: the offboard/arm handshake and the disarm retries;
//! - [`failsafe`]: the failsafe rules and their verdicts;
//! - [`state`]: the latest-state store, its freshness and the measurement it makes;
//!   [`estimator`]: the rate derivative and the vertical acceleration;
//! - [`inbound`]: the gates a received sample passes before it is stored;
//! - [`motor_check`]: the dead-motor check on the ESC readings;
//! - the values they trade with the daemon: [`tick::Tick`], [`options`] (the clock and the
//!   handshake's timing), [`snapshot`] (what the robot tasks get), [`metrics`] (the run's
//!   counters, with [`hist`]'s histograms), [`rate_limit`], [`recorder_fault`].

pub mod accept;
pub mod core;
pub mod estimator;
pub mod failsafe;
pub mod handshake;
pub mod hist;
pub mod inbound;
pub mod metrics;
pub mod motor_check;
pub mod options;
pub mod rate_limit;
pub mod recorder_fault;
pub mod snapshot;
pub mod state;
pub mod tick;
