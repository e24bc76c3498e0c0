//! A file written by its own thread: recording never blocks the caller. A record (a byte
//! string) goes into a bounded queue ([`QUEUE_RECORDS`]) to the writer thread, and when the
//! queue is full (the disk or the pipe is slower than the caller) it is dropped and counted
//! ([`RecordFile::dropped`]). Queuing a record is a lock and a push, no system call: the
//! thread takes what has queued every [`DRAIN_INTERVAL`] (sooner when the queue is half
//! full), instead of being woken for each record (a daemon in lockstep records tens of
//! thousands of frames a second; a wake-up per frame cost as much CPU as the flight
//! itself). The thread flushes every [`FLUSH_INTERVAL`], so a killed
//! process loses at most the records of the last interval; dropping the last handle
//! flushes what is left (waiting at most [`CLOSE_TIMEOUT`]). The file is opened by the
//! thread too, and [`RecordFile::create`] waits at most [`OPEN_TIMEOUT`] for it: a FIFO
//! with no reader is an error at start-up, not a silent hang. A write error is an event:
//! logged (`tracing::error`, the first one) and counted ([`RecordFile::errors`]).
//!
//! The `.tlog` ([`crate::TlogWriter`]) and the daemon's controller record are such files.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// How often the writer thread flushes its buffer to the file.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(500);
/// How often the writer thread takes the queued records (sooner at half a queue).
pub const DRAIN_INTERVAL: Duration = Duration::from_millis(20);
/// Records the queue to the writer thread holds; more are dropped (and counted).
pub const QUEUE_RECORDS: usize = 4096;
/// How long [`RecordFile::create`] waits for the file to open.
pub const OPEN_TIMEOUT: Duration = Duration::from_secs(2);
/// How long a flush (and the close at the last handle's drop) waits for the thread.
pub const CLOSE_TIMEOUT: Duration = Duration::from_secs(2);

/// What the handles leave for the writer thread.
#[derive(Default)]
struct Queue {
    records: Vec<Vec<u8>>,
    /// Flushes asked for since the thread last looked, each answered once done.
    flushes: Vec<SyncSender<io::Result<()>>>,
    /// The last handle is gone: write what is left, flush and end.
    closed: bool,
}

/// The queue and the writer thread's wake-up (for a flush, the close, half a queue).
#[derive(Default)]
struct Shared {
    queue: Mutex<Queue>,
    wake: Condvar,
}

impl Shared {
    fn queue(&self) -> MutexGuard<'_, Queue> {
        // Every update of the queue is a push or a swap: a poisoned lock is still usable.
        self.queue.lock().unwrap_or_else(|p| p.into_inner())
    }
}

struct Counters {
    /// What the file is, for the log lines ("tlog", "controller record").
    what: &'static str,
    path: PathBuf,
    records: AtomicU64,
    dropped: AtomicU64,
    errors: AtomicU64,
    /// Records not written because the file reached its cap.
    capped: AtomicU64,
    /// The first error, as "write: No space left on device".
    first_error: Mutex<Option<String>>,
}

impl Counters {
    fn error(&self, op: &str, e: &io::Error) {
        if self.errors.fetch_add(1, Ordering::Relaxed) == 0 {
            *self.first_error.lock().unwrap_or_else(|p| p.into_inner()) =
                Some(format!("{op}: {e}"));
            tracing::error!(
                "{} {}: {op}: {e} (recording goes on; errors are counted)",
                self.what,
                self.path.display()
            );
        }
    }
}

struct Inner {
    counters: Arc<Counters>,
    shared: Arc<Shared>,
    /// Closed by the thread when it has flushed and ended.
    done: Mutex<Receiver<()>>,
}

impl Drop for Inner {
    fn drop(&mut self) {
        self.shared.queue().closed = true;
        self.shared.wake.notify_one();
        let done = self.done.lock().unwrap_or_else(|p| p.into_inner());
        // The thread only closes the channel; a timeout means the last writes are stuck
        // (a stalled pipe): give up on them.
        if let Err(RecvTimeoutError::Timeout) = done.recv_timeout(CLOSE_TIMEOUT) {
            tracing::warn!(
                "{} {}: the last records were not written within {CLOSE_TIMEOUT:?}",
                self.counters.what,
                self.counters.path.display()
            );
        }
    }
}

/// A file written by its own thread; a cheap handle (clones share the file).
#[derive(Clone)]
pub struct RecordFile {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for RecordFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordFile")
            .field("what", &self.inner.counters.what)
            .field("path", &self.inner.counters.path)
            .field("records", &self.records())
            .field("dropped", &self.dropped())
            .finish()
    }
}

/// The writer thread: open, then every [`DRAIN_INTERVAL`] (or when woken) write what has
/// queued, flushing every [`FLUSH_INTERVAL`] and when asked, until the last handle is gone.
fn run(
    path: PathBuf,
    cap: Option<u64>,
    opened: SyncSender<io::Result<()>>,
    shared: Arc<Shared>,
    c: Arc<Counters>,
) {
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
    let mut written = 0u64;
    let mut flushed = Instant::now();
    let mut records = Vec::new();
    loop {
        let (flushes, closed) = {
            let mut q = shared.queue();
            if q.flushes.is_empty() && !q.closed {
                q = shared
                    .wake
                    .wait_timeout(q, DRAIN_INTERVAL)
                    .unwrap_or_else(|p| p.into_inner())
                    .0;
            }
            // The records go back emptied: their allocation is reused.
            std::mem::swap(&mut records, &mut q.records);
            (std::mem::take(&mut q.flushes), q.closed)
        };
        for bytes in records.drain(..) {
            let len = bytes.len() as u64;
            if cap.is_some_and(|cap| written + len > cap) {
                if c.capped.fetch_add(1, Ordering::Relaxed) == 0 {
                    tracing::warn!(
                        "{} {}: reached its cap of {} bytes; later records are counted, not written",
                        c.what,
                        c.path.display(),
                        cap.unwrap_or(0)
                    );
                }
            } else if let Err(e) = out.write_all(&bytes) {
                c.error("write", &e);
            } else {
                written += len;
            }
        }
        if !flushes.is_empty() || closed || flushed.elapsed() >= FLUSH_INTERVAL {
            let r = out.flush();
            if let Err(e) = &r {
                c.error("flush", e);
            }
            flushed = Instant::now();
            for reply in flushes {
                let _ = reply.send(match &r {
                    Ok(()) => Ok(()),
                    Err(e) => Err(io::Error::new(e.kind(), e.to_string())),
                });
            }
        }
        if closed {
            return;
        }
    }
}

impl RecordFile {
    /// Create (truncate) `path` and start the writer thread; `what` names the file in log
    /// lines. An error names the file; a file that does not open within [`OPEN_TIMEOUT`]
    /// (a FIFO nobody reads) is an error.
    pub fn create(path: impl AsRef<Path>, what: &'static str) -> io::Result<Self> {
        Self::create_capped(path, what, None)
    }

    /// [`RecordFile::create`] with a cap: a record that would take the file beyond `cap`
    /// bytes is not written but counted ([`RecordFile::capped`]; the first one logged), so
    /// a long flight cannot fill the disk and the file ends on a whole record.
    pub fn create_capped(
        path: impl AsRef<Path>,
        what: &'static str,
        cap: Option<u64>,
    ) -> io::Result<Self> {
        let path = path.as_ref().to_path_buf();
        let named = |e: io::Error| io::Error::new(e.kind(), format!("{}: {e}", path.display()));
        let counters = Arc::new(Counters {
            what,
            path: path.clone(),
            records: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            errors: AtomicU64::new(0),
            capped: AtomicU64::new(0),
            first_error: Mutex::new(None),
        });
        let shared = Arc::new(Shared::default());
        let (opened_tx, opened_rx) = mpsc::sync_channel(1);
        let (done_tx, done_rx) = mpsc::channel::<()>();
        let (p, q, c) = (path.clone(), shared.clone(), counters.clone());
        std::thread::Builder::new()
            .name(format!("{what} writer"))
            .spawn(move || {
                let _done = done_tx;
                run(p, cap, opened_tx, q, c);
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
                shared,
                done: Mutex::new(done_rx),
            }),
        })
    }

    /// The file written to.
    pub fn path(&self) -> &Path {
        &self.inner.counters.path
    }

    /// Queue one record for the writer thread. Never blocks: with the queue full the
    /// record is dropped and counted ([`RecordFile::dropped`]).
    pub fn write(&self, record: Vec<u8>) {
        let c = &self.inner.counters;
        let queued = {
            let mut q = self.inner.shared.queue();
            if q.records.len() < QUEUE_RECORDS {
                q.records.push(record);
                Some(q.records.len())
            } else {
                None
            }
        };
        match queued {
            Some(n) => {
                c.records.fetch_add(1, Ordering::Relaxed);
                if n == QUEUE_RECORDS / 2 {
                    self.inner.shared.wake.notify_one();
                }
            }
            None => {
                if c.dropped.fetch_add(1, Ordering::Relaxed) == 0 {
                    tracing::error!(
                        "{} {}: the writer is behind, dropping records (counted)",
                        c.what,
                        c.path.display()
                    );
                }
            }
        }
    }

    /// Write what is queued and flush it, waiting at most [`CLOSE_TIMEOUT`].
    pub fn flush(&self) -> io::Result<()> {
        let (tx, rx) = mpsc::sync_channel(1);
        self.inner.shared.queue().flushes.push(tx);
        self.inner.shared.wake.notify_one();
        rx.recv_timeout(CLOSE_TIMEOUT).unwrap_or_else(|_| {
            Err(io::Error::new(
                io::ErrorKind::TimedOut,
                format!("not flushed within {CLOSE_TIMEOUT:?}"),
            ))
        })
    }

    /// Records queued for writing so far.
    pub fn records(&self) -> u64 {
        self.inner.counters.records.load(Ordering::Relaxed)
    }

    /// Records dropped because the writer was behind.
    pub fn dropped(&self) -> u64 {
        self.inner.counters.dropped.load(Ordering::Relaxed)
    }

    /// Write or flush errors so far.
    pub fn errors(&self) -> u64 {
        self.inner.counters.errors.load(Ordering::Relaxed)
    }

    /// Records not written because the file reached its cap.
    pub fn capped(&self) -> u64 {
        self.inner.counters.capped.load(Ordering::Relaxed)
    }

    /// The first write or flush error ("write: No space left on device"), if any.
    pub fn first_error(&self) -> Option<String> {
        self.inner
            .counters
            .first_error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// What the file is ("tlog", "controller record").
    pub fn what(&self) -> &'static str {
        self.inner.counters.what
    }
}
