//! Why [`crate::fly`] or [`crate::prepare`] refused to start or could not finish. Every
//! message names the option, file or field at fault, and carries its cause in the text
//! (so `to_string()` is the whole story, in a log line or a test).

use std::path::PathBuf;

/// The daemon's error.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The team config does not load (file, line and field named).
    #[error("{0}")]
    Config(#[from] team::ConfigError),
    /// An option or a config value the daemon cannot fly with (`--robots`, the motor
    /// layout, the control period, no `--mavlink`).
    #[error("{0}")]
    Refused(String),
    /// The gain file does not load, was designed for another config, or its certificate
    /// does not hold (the error names the file and the first violation).
    #[error("refusing to fly with team config {}: {error}", config.display())]
    Gains {
        config: PathBuf,
        error: rfc::CertifiedError,
    },
    #[error("building the robot controllers: {0}")]
    Controllers(control::from_team::TeamError),
    /// A file the daemon writes or a thread it starts: `what` names it.
    #[error("{what}: {error}")]
    Io { what: String, error: std::io::Error },
    #[error("opening --mavlink {address}: {error}")]
    Link {
        address: String,
        error: link::LinkError,
    },
    #[error("--signing-key {}: {error}", path.display())]
    SigningKey {
        path: PathBuf,
        error: link::KeyError,
    },
    #[error("writing the summary {}: {error}", path.display())]
    Summary {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("the start-up checks panicked")]
    StartupPanicked,
    /// The flight thread (the core, the robot tasks and the writer) panicked: its panic
    /// message is in the log before this.
    #[error("the flight thread panicked")]
    FlightThreadPanicked,
}

impl Error {
    pub(crate) fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> Error {
        let what = what.into();
        move |error| Error::Io { what, error }
    }
}
