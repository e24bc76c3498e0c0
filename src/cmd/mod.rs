//! One module per subcommand.

pub mod check;
pub mod design;
pub mod sim;
pub mod verify;
