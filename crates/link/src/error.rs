//! The errors of a [`crate::Link`] and of its signing key.

use std::io;
use std::path::PathBuf;

use thiserror::Error;

/// A connection failure.
#[derive(Debug, Error)]
pub enum LinkError {
    #[error("cannot open MAVLink address {address:?}: {source}")]
    Connect {
        address: String,
        #[source]
        source: io::Error,
    },
    #[error("MAVLink I/O: {0}")]
    Io(#[from] io::Error),
    #[error("MAVLink write: {0}")]
    Write(#[source] mavlink::error::MessageWriteError),
    #[error("MAVLink connection closed by the peer")]
    Closed,
    #[error("signing key: {0}")]
    Key(#[from] KeyError),
    #[error("creating the tlog {}: {source}", path.display())]
    Record {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("more than 256 links share one signing key (the signature's link id is a byte)")]
    TooManyLinks,
}

/// Why a signing key could not be read.
#[derive(Debug, Error)]
pub enum KeyError {
    #[error("expected 64 hex characters, got {got} characters")]
    Length { got: usize },
    #[error("not hexadecimal at position {position}")]
    NotHex { position: usize },
    #[error("{}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("{}: {source}", path.display())]
    File {
        path: PathBuf,
        #[source]
        source: Box<KeyError>,
    },
}
