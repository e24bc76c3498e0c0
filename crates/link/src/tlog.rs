//! MAVLink telemetry logs (`.tlog`), the format MAVProxy, QGroundControl and pymavlink's
//! `mavlogdump.py` read: every raw MAVLink frame as it went on or came off the wire,
//! prefixed with a 64-bit big-endian UNIX time stamp in microseconds. Nothing else (no
//! header, no direction flag).
//!
//! A [`TlogWriter`] is a cheap handle (clone it to let several [`crate::Link`]s of one
//! process share one file). Recording never blocks a link: the file is a
//! [`crate::RecordFile`], written by its own thread through a bounded queue; a record
//! that does not fit is dropped and counted ([`TlogWriter::dropped`]), a write error is
//! logged and counted ([`TlogWriter::errors`]), and a FIFO with no reader is an error at
//! start-up.

use std::io;
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use crate::record_file::RecordFile;

/// A shared `.tlog` file, written by its own thread ([`RecordFile`]).
#[derive(Clone, Debug)]
pub struct TlogWriter {
    file: RecordFile,
}

/// Microseconds since the UNIX epoch, now.
pub fn unix_time_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

impl TlogWriter {
    /// Create (truncate) `path` and start the writer thread. An error names the file; a
    /// file that does not open within [`crate::record_file::OPEN_TIMEOUT`] (a FIFO nobody
    /// reads) is an error.
    pub fn create(path: impl AsRef<Path>) -> io::Result<Self> {
        Self::create_capped(path, None)
    }

    /// [`TlogWriter::create`] with a size cap ([`RecordFile::create_capped`]).
    pub fn create_capped(path: impl AsRef<Path>, cap: Option<u64>) -> io::Result<Self> {
        Ok(Self {
            file: RecordFile::create_capped(path, "tlog", cap)?,
        })
    }

    /// The file written to.
    pub fn path(&self) -> &Path {
        self.file.path()
    }

    /// Record one raw frame, stamped now.
    pub fn record(&self, frame: &[u8]) {
        self.record_at(unix_time_us(), frame);
    }

    /// Queue one raw frame with the given UNIX time stamp [us] for the writer thread.
    /// Never blocks: with the queue full the record is dropped and counted
    /// ([`TlogWriter::dropped`]).
    pub fn record_at(&self, unix_us: u64, frame: &[u8]) {
        let mut record = Vec::with_capacity(8 + frame.len());
        record.extend_from_slice(&unix_us.to_be_bytes());
        record.extend_from_slice(frame);
        self.file.write(record);
    }

    /// Write what is queued and flush it, waiting at most
    /// [`crate::record_file::CLOSE_TIMEOUT`].
    pub fn flush(&self) -> io::Result<()> {
        self.file.flush()
    }

    /// Frames queued for writing so far.
    pub fn frames(&self) -> u64 {
        self.file.records()
    }

    /// Frames dropped because the writer was behind.
    pub fn dropped(&self) -> u64 {
        self.file.dropped()
    }

    /// Write or flush errors so far.
    pub fn errors(&self) -> u64 {
        self.file.errors()
    }

    /// The file underneath (its counters and first error).
    pub fn file(&self) -> &RecordFile {
        &self.file
    }
}

/// One record of a `.tlog`: the time stamp and the raw frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlogRecord {
    pub unix_us: u64,
    pub frame: Vec<u8>,
}

/// Split a `.tlog` into its records (MAVLink 1 and 2 frames, signature included). Stops at
/// the first record that is not a whole frame (e.g. the truncated tail of a killed
/// process) and returns what came before it.
pub fn parse(bytes: &[u8]) -> Vec<TlogRecord> {
    let mut out = Vec::new();
    let mut at = 0;
    while at + 8 < bytes.len() {
        let stamp = u64::from_be_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
        let f = &bytes[at + 8..];
        let len = match f[0] {
            mavlink::MAV_STX_V2 if f.len() >= 10 => {
                let signed = f[2] & mavlink::consts::v2::IFLAG_SIGNED != 0;
                10 + f[1] as usize
                    + 2
                    + if signed {
                        mavlink::consts::v2::SIGNATURE_SIZE
                    } else {
                        0
                    }
            }
            mavlink::MAV_STX if f.len() >= 6 => 6 + f[1] as usize + 2,
            _ => break,
        };
        if f.len() < len {
            break;
        }
        out.push(TlogRecord {
            unix_us: stamp,
            frame: f[..len].to_vec(),
        });
        at += 8 + len;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record_file::{CLOSE_TIMEOUT, FLUSH_INTERVAL, OPEN_TIMEOUT, QUEUE_RECORDS};
    use std::fs::File;
    use std::path::PathBuf;
    use std::time::Duration;

    #[test]
    fn records_are_stamped_frames_and_shared_handles_share_a_file() {
        let dir = std::env::temp_dir().join(format!("tlog-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.tlog");
        let w = TlogWriter::create(&path).unwrap();
        let w2 = w.clone();
        let f1 = [0xFD, 1, 0, 0, 7, 1, 1, 0, 0, 0, 42, 0xAA, 0xBB];
        let f2 = [0xFE, 0, 3, 1, 1, 0, 0x11, 0x22];
        w.record_at(0x0102_0304_0506_0708, &f1);
        w2.record_at(5, &f2);
        assert_eq!(w.frames(), 2);
        drop(w);
        drop(w2);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], &[1, 2, 3, 4, 5, 6, 7, 8], "big-endian stamp");
        let recs = parse(&bytes);
        assert_eq!(recs.len(), 2);
        assert_eq!(recs[0].frame, f1);
        assert_eq!(recs[1].unix_us, 5);
        assert_eq!(recs[1].frame, f2);
        // A truncated tail is dropped, not misread.
        assert_eq!(parse(&bytes[..bytes.len() - 3]).len(), 1);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_flush_thread_writes_without_a_drop() {
        let dir = std::env::temp_dir().join(format!("tlog-flush-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("b.tlog");
        let w = TlogWriter::create(&path).unwrap();
        w.record(&[0xFE, 0, 0, 1, 1, 0, 0, 0]);
        std::thread::sleep(FLUSH_INTERVAL * 3);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 16);
        drop(w);
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A FIFO at a fresh path (the `mkfifo` tool of coreutils).
    #[cfg(unix)]
    fn fifo(tag: &str) -> (PathBuf, PathBuf) {
        let dir = std::env::temp_dir().join(format!("tlog-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.tlog");
        let _ = std::fs::remove_file(&path);
        let ok = std::process::Command::new("mkfifo")
            .arg(&path)
            .status()
            .unwrap()
            .success();
        assert!(ok, "mkfifo {}", path.display());
        (dir, path)
    }

    #[cfg(unix)]
    #[test]
    fn a_stalled_reader_never_blocks_recording_and_drops_are_counted() {
        let (dir, path) = fifo("stall");
        // A reader that opens the pipe and then never reads.
        let reader_path = path.clone();
        let reader = std::thread::spawn(move || File::open(reader_path).unwrap());
        let w = TlogWriter::create(&path).unwrap();
        let _reader = reader.join().unwrap();
        let frame = [0xFDu8; 280];
        let t0 = std::time::Instant::now();
        let n = 4 * QUEUE_RECORDS + 1000;
        for _ in 0..n {
            w.record(&frame);
        }
        let took = t0.elapsed();
        assert!(
            took < Duration::from_millis(500),
            "recording blocked: {took:?}"
        );
        assert!(w.dropped() > 0, "the full queue drops");
        assert_eq!(
            w.frames() + w.dropped(),
            n as u64,
            "every record accounted for"
        );
        let t0 = std::time::Instant::now();
        assert!(w.flush().is_err(), "a stuck flush is an error");
        assert!(t0.elapsed() < CLOSE_TIMEOUT + Duration::from_secs(1));
        drop(w);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_with_no_reader_is_an_error_at_create() {
        let (dir, path) = fifo("noreader");
        let t0 = std::time::Instant::now();
        let e = TlogWriter::create(&path).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::TimedOut);
        assert!(e.to_string().contains("t.tlog"), "{e}");
        assert!(t0.elapsed() < OPEN_TIMEOUT + Duration::from_secs(1));
        // Let the thread blocked in open go.
        drop(File::open(&path));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_full_disk_is_counted_and_its_first_error_kept() {
        // /dev/full opens and refuses every write with ENOSPC.
        let w = TlogWriter::create("/dev/full").unwrap();
        for _ in 0..300 {
            w.record(&[0xFDu8; 280]); // 86 kB: more than the 64 kB buffer
        }
        assert!(w.flush().is_err(), "the flush reports the full disk");
        assert!(w.errors() > 0);
        let first = w.file().first_error().unwrap();
        assert!(first.contains("No space left"), "{first}");
        assert_eq!(w.file().what(), "tlog");
    }

    #[test]
    fn a_capped_tlog_ends_on_a_whole_frame_and_counts_the_rest() {
        let dir = std::env::temp_dir().join(format!("tlog-cap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("c.tlog");
        let frame = [0xFE, 0, 0, 1, 1, 0, 0, 0]; // 16 bytes a record with its stamp
        let w = TlogWriter::create_capped(&path, Some(100)).unwrap();
        for _ in 0..10 {
            w.record(&frame);
        }
        w.flush().unwrap();
        assert_eq!(
            std::fs::metadata(&path).unwrap().len(),
            96,
            "6 whole records"
        );
        assert_eq!(w.file().capped(), 4);
        assert_eq!(parse(&std::fs::read(&path).unwrap()).len(), 6);
        drop(w);
        std::fs::remove_dir_all(&dir).ok();
    }
}
