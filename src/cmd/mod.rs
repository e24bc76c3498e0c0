//! One module per subcommand.

pub mod check;
pub mod demo;
pub mod design;
pub mod flight;
pub mod fly;
pub mod inject;
pub mod output;
pub mod plot;
pub mod px4_args;
pub mod sim;
pub mod sitl;
pub mod status;
pub mod sweep;
pub mod to_daemon;
pub mod verify;
