//! MAVLink telemetry logs (`.tlog`), the format MAVProxy, QGroundControl and pymavlink's
//! `mavlogdump.py` read: every raw MAVLink frame as it went on or came off the wire,
//! prefixed with a 64-bit big-endian UNIX time stamp in microseconds. Nothing else (no
//! header, no direction flag).
//!
//! A [`TlogWriter`] is a cheap handle (clone it to let several [`crate::Link`]s of one
//! process share one file). Recording never blocks a link: a record goes into a bounded
//! queue ([`QUEUE_RECORDS`]) to a writer thread, and when the queue is full (the disk or
//! the pipe is slower than the links) the record is dropped and counted
//! ([`TlogWriter::dropped`]). The thread flushes every [`FLUSH_INTERVAL`], so a killed
//! process loses at most the frames of the last interval; dropping the last handle
//! flushes what is left (waiting at most [`CLOSE_TIMEOUT`]). The file is opened by the
//! thread too, and [`TlogWriter::create`] waits at most [`OPEN_TIMEOUT`] for it: a FIFO
//! with no reader is an error at start-up, not a silent hang. A write error is an event:
//! logged (`tracing::error`, the first of each kind) and counted ([`TlogWriter::errors`]).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// How often the writer thread flushes its buffer to the file.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(500);
/// Records the queue to the writer thread holds; more are dropped (and counted).
pub const QUEUE_RECORDS: usize = 4096;
/// How long [`TlogWriter::create`] waits for the file to open.
pub const OPEN_TIMEOUT: Duration = Duration::from_secs(2);
/// How long a flush (and the close at the last handle's drop) waits for the thread.
pub const CLOSE_TIMEOUT: Duration = Duration::from_secs(2);

enum Job {
    Record(u64, Vec<u8>),
    Flush(SyncSender<io::Result<()>>),
}

struct Counters {
    path: PathBuf,
    frames: AtomicU64,
    dropped: AtomicU64,
    errors: AtomicU64,
}

impl Counters {
    fn error(&self, what: &str, e: &io::Error) {
        if self.errors.fetch_add(1, Ordering::Relaxed) == 0 {
            tracing::error!(
                "tlog {}: {what}: {e} (recording goes on; errors are counted)",
                self.path.display()
            );
        }
    }
}

struct Inner {
    counters: Arc<Counters>,
    jobs: Mutex<Option<SyncSender<Job>>>,
    /// Closed by the thread when it has flushed and ended.
    done: Mutex<Receiver<()>>,
}

impl Inner {
    fn jobs(&self) -> Option<SyncSender<Job>> {
        self.jobs.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

impl Drop for Inner {
    fn drop(&mut self) {
        self.jobs.lock().unwrap_or_else(|p| p.into_inner()).take();
        let done = self.done.lock().unwrap_or_else(|p| p.into_inner());
        // The thread only closes the channel; a timeout means the last writes are stuck
        // (a stalled pipe): give up on them.
        if let Err(RecvTimeoutError::Timeout) = done.recv_timeout(CLOSE_TIMEOUT) {
            tracing::warn!(
                "tlog {}: the last records were not written within {CLOSE_TIMEOUT:?}",
                self.counters.path.display()
            );
        }
    }
}

/// A shared `.tlog` file, written by its own thread.
#[derive(Clone)]
pub struct TlogWriter {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for TlogWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TlogWriter")
            .field("path", &self.inner.counters.path)
            .field("frames", &self.frames())
            .field("dropped", &self.dropped())
            .finish()
    }
}

/// Microseconds since the UNIX epoch, now.
pub fn unix_time_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// The writer thread: open, then write records and flush every interval until the last
/// handle is gone.
fn run(path: PathBuf, opened: SyncSender<io::Result<()>>, jobs: Receiver<Job>, c: Arc<Counters>) {
    let file = match File::create(&path) {
        Ok(f) => f,
        Err(e) => {
            let _ = opened.send(Err(e));
            return;
        }
    };
    if opened.send(Ok(())).is_err() {
        return; // create gave up waiting
    }
    let mut out = BufWriter::with_capacity(64 * 1024, file);
    loop {
        match jobs.recv_timeout(FLUSH_INTERVAL) {
            Ok(Job::Record(us, frame)) => {
                if let Err(e) = out
                    .write_all(&us.to_be_bytes())
                    .and_then(|_| out.write_all(&frame))
                {
                    c.error("write", &e);
                }
            }
            Ok(Job::Flush(reply)) => {
                let r = out.flush();
                if let Err(e) = &r {
                    c.error("flush", e);
                }
                let _ = reply.send(r);
            }
            Err(RecvTimeoutError::Timeout) => {
                if let Err(e) = out.flush() {
                    c.error("flush", &e);
                }
            }
            Err(RecvTimeoutError::Disconnected) => {
                if let Err(e) = out.flush() {
                    c.error("flush", &e);
                }
                return;
            }
        }
    }
}

impl TlogWriter {
    /// Create (truncate) `path` and start the writer thread. An error names the file; a
    /// file that does not open within [`OPEN_TIMEOUT`] (a FIFO nobody reads) is an error.
    pub fn create(path: impl AsRef<Path>) -> io::Result<Self> {
        let path = path.as_ref().to_path_buf();
        let named = |e: io::Error| io::Error::new(e.kind(), format!("{}: {e}", path.display()));
        let counters = Arc::new(Counters {
            path: path.clone(),
            frames: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            errors: AtomicU64::new(0),
        });
        let (jobs_tx, jobs_rx) = mpsc::sync_channel(QUEUE_RECORDS);
        let (opened_tx, opened_rx) = mpsc::sync_channel(1);
        let (done_tx, done_rx) = mpsc::channel::<()>();
        let (p, c) = (path.clone(), counters.clone());
        std::thread::Builder::new()
            .name("tlog-writer".into())
            .spawn(move || {
                let _done = done_tx;
                run(p, opened_tx, jobs_rx, c);
            })
            .map_err(named)?;
        match opened_rx.recv_timeout(OPEN_TIMEOUT) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(named(e)),
            Err(_) => {
                return Err(named(io::Error::new(
                    io::ErrorKind::TimedOut,
                    format!("not open after {OPEN_TIMEOUT:?} (a FIFO with no reader?)"),
                )));
            }
        }
        Ok(Self {
            inner: Arc::new(Inner {
                counters,
                jobs: Mutex::new(Some(jobs_tx)),
                done: Mutex::new(done_rx),
            }),
        })
    }

    /// The file written to.
    pub fn path(&self) -> &Path {
        &self.inner.counters.path
    }

    /// Record one raw frame, stamped now.
    pub fn record(&self, frame: &[u8]) {
        self.record_at(unix_time_us(), frame);
    }

    /// Queue one raw frame with the given UNIX time stamp [us] for the writer thread.
    /// Never blocks: with the queue full the record is dropped and counted
    /// ([`TlogWriter::dropped`]).
    pub fn record_at(&self, unix_us: u64, frame: &[u8]) {
        let c = &self.inner.counters;
        let Some(jobs) = self.inner.jobs() else {
            return;
        };
        match jobs.try_send(Job::Record(unix_us, frame.to_vec())) {
            Ok(()) => {
                c.frames.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Full(_)) => {
                if c.dropped.fetch_add(1, Ordering::Relaxed) == 0 {
                    tracing::error!(
                        "tlog {}: the writer is behind, dropping records (counted)",
                        c.path.display()
                    );
                }
            }
            Err(TrySendError::Disconnected(_)) => {
                c.error("record", &io::Error::other("the writer thread ended"));
            }
        }
    }

    /// Write what is queued and flush it, waiting at most [`CLOSE_TIMEOUT`].
    pub fn flush(&self) -> io::Result<()> {
        let Some(jobs) = self.inner.jobs() else {
            return Ok(());
        };
        let (tx, rx) = mpsc::sync_channel(1);
        jobs.try_send(Job::Flush(tx)).map_err(|e| match e {
            TrySendError::Full(_) => {
                io::Error::new(io::ErrorKind::WouldBlock, "the writer is behind")
            }
            TrySendError::Disconnected(_) => io::Error::other("the writer thread ended"),
        })?;
        rx.recv_timeout(CLOSE_TIMEOUT).unwrap_or_else(|_| {
            Err(io::Error::new(
                io::ErrorKind::TimedOut,
                format!("not flushed within {CLOSE_TIMEOUT:?}"),
            ))
        })
    }

    /// Frames queued for writing so far.
    pub fn frames(&self) -> u64 {
        self.inner.counters.frames.load(Ordering::Relaxed)
    }

    /// Frames dropped because the writer was behind.
    pub fn dropped(&self) -> u64 {
        self.inner.counters.dropped.load(Ordering::Relaxed)
    }

    /// Write or flush errors so far.
    pub fn errors(&self) -> u64 {
        self.inner.counters.errors.load(Ordering::Relaxed)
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
}
