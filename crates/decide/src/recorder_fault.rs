//! What went wrong with a flight record (`.tlog`, controller record) since it was opened:
//! the daemon's recorder watch finds it, the core announces it.

/// What went wrong with a record since it was opened.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecorderFault {
    /// "tlog", "controller record".
    pub what: &'static str,
    pub path: String,
    /// The first write error, if any ("write: No space left on device").
    pub first_error: Option<String>,
    pub errors: u64,
    pub dropped: u64,
}
