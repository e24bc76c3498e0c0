//! One module per subcommand.

pub mod check;
pub mod design;
pub mod plot;
pub mod sim;
pub mod sweep;
pub mod verify;
