//! The flight records (`--tlog`, `--controller-csv`) watched for failures: a write error
//! (disk full, I/O error) or records dropped because the writer is behind is an event for
//! the core (STATUSTEXT and a log line, docs/safety.md), not only a counter at exit. The
//! shell polls every record at its housekeeping beat; a record that keeps failing is
//! announced again at most every [`REPORT_EVERY`], with the counts so far.

use std::time::{Duration, Instant};

use link::RecordFile;

pub(crate) use decide::recorder_fault::RecorderFault;

/// A failing record is announced at most this often.
pub(crate) const REPORT_EVERY: Duration = Duration::from_secs(5);

/// One record and what of its failures was announced.
pub(crate) struct RecorderWatch {
    file: RecordFile,
    seen: (u64, u64),
    last: Option<Instant>,
}

impl RecorderWatch {
    pub fn new(file: RecordFile) -> Self {
        Self {
            file,
            seen: (0, 0),
            last: None,
        }
    }

    /// A fault to announce now: new errors or drops since the last announcement, and
    /// none in the last [`REPORT_EVERY`].
    pub fn poll(&mut self, now: Instant) -> Option<RecorderFault> {
        let counts = (self.file.errors(), self.file.dropped());
        if counts == self.seen
            || self
                .last
                .is_some_and(|t| now.saturating_duration_since(t) < REPORT_EVERY)
        {
            return None;
        }
        self.seen = counts;
        self.last = Some(now);
        Some(RecorderFault {
            what: self.file.what(),
            path: self.file.path().display().to_string(),
            first_error: self.file.first_error(),
            errors: counts.0,
            dropped: counts.1,
        })
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    #[test]
    fn a_full_disk_is_announced_then_again_only_after_the_interval() {
        let file = RecordFile::create("/dev/full", "controller record").unwrap();
        let mut w = RecorderWatch::new(file.clone());
        let t0 = Instant::now();
        assert_eq!(w.poll(t0), None, "nothing failed yet");
        for _ in 0..100 {
            file.write(vec![b'x'; 1000]);
        }
        let _ = file.flush();
        let f = w.poll(t0).expect("the first error is announced");
        assert_eq!(
            (f.what, f.path.as_str()),
            ("controller record", "/dev/full")
        );
        assert!(f.errors > 0 && f.first_error.unwrap().contains("No space left"));
        file.write(vec![b'x'; 70_000]);
        let _ = file.flush();
        assert_eq!(
            w.poll(t0 + Duration::from_secs(1)),
            None,
            "within the interval"
        );
        let again = w
            .poll(t0 + REPORT_EVERY)
            .expect("more errors, interval over");
        assert!(again.errors > f.errors);
        assert_eq!(w.poll(t0 + REPORT_EVERY * 3), None, "no new errors");
    }
}
