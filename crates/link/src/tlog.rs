//! MAVLink telemetry logs (`.tlog`), the format MAVProxy, QGroundControl and pymavlink's
//! `mavlogdump.py` read: every raw MAVLink frame as it went on or came off the wire,
//! prefixed with a 64-bit big-endian UNIX time stamp in microseconds. Nothing else (no
//! header, no direction flag).
//!
//! A [`TlogWriter`] is a cheap handle (clone it to let several [`crate::Link`]s of one
//! process share one file). Frames go into a buffer in memory; a background thread flushes
//! it every [`FLUSH_INTERVAL`], so a killed process loses at most the frames of the last
//! flush interval. Dropping the last handle flushes what is left.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Weak};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// How often the background thread flushes the buffer to the file.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(500);

struct Inner {
    file: Mutex<BufWriter<File>>,
    path: PathBuf,
    frames: AtomicU64,
    errors: AtomicU64,
}

impl Inner {
    fn lock(&self) -> std::sync::MutexGuard<'_, BufWriter<File>> {
        self.file.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn flush(&self) -> io::Result<()> {
        let r = self.lock().flush();
        if r.is_err() {
            self.errors.fetch_add(1, Ordering::Relaxed);
        }
        r
    }
}

/// A shared, buffered `.tlog` file.
#[derive(Clone)]
pub struct TlogWriter {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for TlogWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TlogWriter")
            .field("path", &self.inner.path)
            .field("frames", &self.frames())
            .finish()
    }
}

/// Microseconds since the UNIX epoch, now.
pub fn unix_time_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

impl TlogWriter {
    /// Create (truncate) `path` and start the flushing thread.
    pub fn create(path: impl AsRef<Path>) -> io::Result<Self> {
        let path = path.as_ref();
        let file = File::create(path)
            .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        let inner = Arc::new(Inner {
            file: Mutex::new(BufWriter::with_capacity(64 * 1024, file)),
            path: path.to_path_buf(),
            frames: AtomicU64::new(0),
            errors: AtomicU64::new(0),
        });
        let weak: Weak<Inner> = Arc::downgrade(&inner);
        std::thread::Builder::new()
            .name("tlog-flush".into())
            .spawn(move || {
                loop {
                    std::thread::sleep(FLUSH_INTERVAL);
                    match weak.upgrade() {
                        Some(inner) => {
                            if let Err(e) = inner.flush() {
                                tracing::warn!("tlog {}: {e}", inner.path.display());
                            }
                        }
                        None => return,
                    }
                }
            })?;
        Ok(Self { inner })
    }

    /// The file written to.
    pub fn path(&self) -> &Path {
        &self.inner.path
    }

    /// Record one raw frame, stamped now.
    pub fn record(&self, frame: &[u8]) {
        self.record_at(unix_time_us(), frame);
    }

    /// Record one raw frame with the given UNIX time stamp [us]. A write error is counted
    /// (see [`TlogWriter::errors`]) and logged, never returned: a recorder must not stop
    /// the link it records.
    pub fn record_at(&self, unix_us: u64, frame: &[u8]) {
        let r = {
            let mut f = self.inner.lock();
            f.write_all(&unix_us.to_be_bytes())
                .and_then(|_| f.write_all(frame))
        };
        match r {
            Ok(()) => {
                self.inner.frames.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => {
                if self.inner.errors.fetch_add(1, Ordering::Relaxed) == 0 {
                    tracing::warn!("tlog {}: {e}", self.inner.path.display());
                }
            }
        }
    }

    /// Write the buffer to the file now.
    pub fn flush(&self) -> io::Result<()> {
        self.inner.flush()
    }

    /// Frames recorded so far.
    pub fn frames(&self) -> u64 {
        self.inner.frames.load(Ordering::Relaxed)
    }

    /// Write or flush errors so far.
    pub fn errors(&self) -> u64 {
        self.inner.errors.load(Ordering::Relaxed)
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
}
