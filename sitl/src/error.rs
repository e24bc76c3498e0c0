//! Why [`crate::run`] could not start or finish. Every message names the option, file or
//! field at fault and carries its cause in the text.

use std::path::PathBuf;

/// The shim's error.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The scenario file does not load (file, line and field named).
    #[error("{0}")]
    Scenario(#[from] scenario::ScenarioError),
    #[error("team config {}: {error}", path.display())]
    Team {
        path: PathBuf,
        error: team::ConfigError,
    },
    /// The faults file's values (file and field named).
    #[error("{0}")]
    Faults(team::ConfigError),
    /// The plant cannot be built from the scenario and team.
    #[error("{0}")]
    Plant(#[from] scenario::run::RunError),
    /// An option the shim cannot run with.
    #[error("{0}")]
    Refused(String),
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
    /// A file the shim writes: `what` names it.
    #[error("{what}: {error}")]
    Io { what: String, error: std::io::Error },
}

impl Error {
    pub(crate) fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> Error {
        let what = what.into();
        move |error| Error::Io { what, error }
    }
}
