//! The driver of the fan-out benchmark (`cargo bench -p daemon --bench fanout`): the real
//! robot tasks (the team's own controllers from `prepare`) and the real actuator writer,
//! sending real motor messages over a loopback UDP link to a socket that reads them, fed
//! with synthetic snapshots at a fixed period where the daemon's core would feed them.
//! What it times is the daemon's own "compute" figure: snapshot built to motor message sent.

use std::net::UdpSocket;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use control::{BroadcastError, Measurement, Reference};
use link::{Endpoint, LinkSet};
use nalgebra::Vector3;
use tokio::sync::broadcast;

use crate::clock::Tick;
use crate::fanout::{FanOut, Hosting};
use crate::hist::Stats;
use crate::options::{Clock, FlyOptions};
use crate::record::ControllerCsv;
use crate::report::Metrics;
use crate::robot::Snapshot;
use crate::rx::Shared;
use crate::writer::Writer;

/// Where the snapshot source (the core's stand-in), the robot tasks and the writer run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Design {
    /// All on one 2-worker multi-thread runtime (the daemon's layout before the flight
    /// thread).
    MultiThread,
    /// The source on a 2-worker multi-thread runtime, the robot tasks and the writer on a
    /// current-thread runtime of their own thread.
    Dedicated,
    /// All on one current-thread runtime, no thread crossed: the daemon's flight thread,
    /// where the core builds the snapshot beside the robot tasks and the writer.
    SingleThread,
}

/// What one run measured.
#[derive(Debug, Clone, Copy)]
pub struct Run {
    /// Snapshot built to motor message sent, per flying tick.
    pub compute: Stats,
    /// Robot results that missed their tick's motor message.
    pub late_results: u64,
    /// Motor messages the writer sent.
    pub sent: u64,
    /// Datagrams the PX4 end received.
    pub received: u64,
}

/// Fly `ticks` synthetic flying snapshots, one per `period`, through the robots of
/// `config`/`gains`, laid out as `design`. With `records` (a directory), the flight
/// records `demo` writes go there as well: every frame sent to a `.tlog`, every flying
/// tick a controller-CSV row.
pub fn run(
    design: Design,
    config: &Path,
    gains: &Path,
    ticks: u64,
    period: Duration,
    records: Option<&Path>,
) -> Result<Run, Box<dyn std::error::Error>> {
    let setup = crate::prepare(&FlyOptions::new(config, gains))?;
    let rt = match design {
        Design::MultiThread | Design::Dedicated => tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?,
        Design::SingleThread => tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?,
    };
    // Design::Dedicated: the fan-out's runtime, driven by a thread of its own.
    let fanout_rt = match design {
        Design::Dedicated => Some(
            tokio::runtime::Builder::new_current_thread()
                .enable_time()
                .build()?,
        ),
        Design::MultiThread | Design::SingleThread => None,
    };

    // PX4's end of the link: reads every datagram, as the SITL shim does.
    let px4 = UdpSocket::bind("127.0.0.1:0")?;
    px4.set_read_timeout(Some(Duration::from_millis(50)))?;
    let port = px4.local_addr()?.port();
    let stop = Arc::new(AtomicBool::new(false));
    let received = Arc::new(AtomicU64::new(0));
    let reader = {
        let (stop, received) = (stop.clone(), received.clone());
        std::thread::spawn(move || {
            let mut buf = [0u8; 512];
            while !stop.load(Ordering::Relaxed) {
                if px4.recv(&mut buf).is_ok() {
                    received.fetch_add(1, Ordering::Relaxed);
                }
            }
        })
    };

    let metrics = Arc::new(Mutex::new(Metrics::default()));
    let result = rt.block_on(async {
        let me = Endpoint::new(1, 191);
        let (tlog, record) = match records {
            Some(dir) => (
                Some(link::TlogWriter::create_capped(
                    dir.join("fanout.tlog"),
                    None,
                )?),
                Some(ControllerCsv::create(
                    &dir.join("fanout.csv"),
                    &setup.hosted_ids(),
                    1,
                    None,
                )?),
            ),
            None => (None, None),
        };
        let link = LinkSet::new(None, tlog.clone())
            .open(&format!("udpout:127.0.0.1:{port}"), me)
            .await?;
        let (snap_tx, _) = broadcast::channel(64);
        let hosting = Hosting::new(&setup.hosted);
        let writer = Writer {
            output: FlyOptions::new(config, gains).output,
            links: vec![Arc::new(link)],
            robots: hosting.writer,
            result_wait: period / 2,
            metrics: metrics.clone(),
            record,
            dds: None,
            shared: Arc::new(Shared::new(Clock::Monotonic)),
        };
        let (mut fanout, driver) = match fanout_rt {
            Some(rt) => {
                let fanout = {
                    let _on = rt.enter();
                    FanOut::start(hosting.tasks, writer, &snap_tx)
                };
                let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
                let t = std::thread::spawn(move || {
                    rt.block_on(async {
                        let _ = stopped.await;
                    });
                });
                (fanout, Some((stop, t)))
            }
            None => (FanOut::start(hosting.tasks, writer, &snap_tx), None),
        };
        drive(&snap_tx, ticks, period).await;
        fanout.writer_done().await;
        drop(snap_tx);
        fanout.join().await;
        drop(hosting.cmds);
        if let Some((stop, t)) = driver {
            let _ = stop.send(());
            let _ = t.join();
        }
        if let Some(t) = &tlog {
            t.flush()?;
        }
        Ok::<_, Box<dyn std::error::Error>>(())
    });
    // Let the last datagrams land before counting.
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    let _ = reader.join();
    result?;
    let m = metrics.lock().unwrap_or_else(|p| p.into_inner());
    Ok(Run {
        compute: m.compute.total.stats(),
        late_results: m.late_results.values().sum(),
        sent: m.motor_messages,
        received: received.load(Ordering::Relaxed),
    })
}

/// The core's stand-in: a flying snapshot with a slowly varying error every `period`
/// (absolute deadlines), then the last one.
async fn drive(tx: &broadcast::Sender<Arc<Snapshot>>, ticks: u64, period: Duration) {
    let reference = Reference {
        position: Vector3::new(0.0, 0.0, 2.0),
        yaw: 0.0,
    };
    let start = tokio::time::Instant::now() + period;
    let period_us = period.as_micros() as u64;
    for k in 0..=ticks {
        let deadline = start + period * k as u32;
        tokio::time::sleep_until(deadline).await;
        let t = k as f64 * period.as_secs_f64();
        let m = Measurement {
            position: Vector3::new(0.01 * t.sin(), 0.01 * t.cos(), 2.0 + 0.02 * t.sin()),
            velocity: Vector3::new(0.01 * t.cos(), -0.01 * t.sin(), 0.02 * t.cos()),
            euler: Vector3::new(0.01 * t.sin(), 0.01 * t.cos(), 0.0),
            euler_rates: Vector3::zeros(),
            euler_accel: Vector3::zeros(),
            zddot: 0.0,
        };
        let now = Instant::now();
        let last = k == ticks;
        let _ = tx.send(Arc::new(Snapshot {
            tick: Tick {
                index: k,
                deadline: deadline.into_std(),
                lateness: now.saturating_duration_since(deadline.into_std()),
                time_us: k * period_us,
                fresh: true,
                by_pose: false,
            },
            flying: !last,
            error: (!last).then(|| BroadcastError::new(&m, &reference)),
            reference: Some(reference),
            failed: 0,
            px4: Some((0, Endpoint::new(1, link::MAV_COMP_ID_AUTOPILOT1))),
            built: now,
            last,
        }));
    }
}

/// How the floor of "compute" was measured: the one `sendto` of a tick alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Idle {
    /// The thread sleeps a period between sends, as the flight thread waits for its tick.
    Asleep,
    /// The thread spins through the period, never leaving the core.
    Spinning,
}

/// One plain `std` `sendto` of a motor datagram's size (120 bytes) on loopback after each
/// of `n` idle periods of `period`, to a socket nobody reads: what the kernel's send path
/// costs when it starts cold after a period asleep (its caches evicted by whoever ran on
/// the core meanwhile), against the same send from a thread that never left the core.
pub fn sendto_floor(
    idle: Idle,
    period: Duration,
    n: u32,
) -> Result<Stats, Box<dyn std::error::Error>> {
    let rx = UdpSocket::bind("127.0.0.1:0")?;
    rx.set_nonblocking(true)?;
    let tx = UdpSocket::bind("127.0.0.1:0")?;
    let to = rx.local_addr()?;
    let datagram = [0x5au8; 120];
    let mut hist = crate::hist::Histogram::new();
    let mut buf = [0u8; 512];
    for _ in 0..n {
        match idle {
            Idle::Asleep => std::thread::sleep(period),
            Idle::Spinning => {
                let until = Instant::now() + period;
                while Instant::now() < until {
                    std::hint::spin_loop();
                }
            }
        }
        let t = Instant::now();
        tx.send_to(&datagram, to)?;
        hist.record_duration(t.elapsed());
        while rx.recv(&mut buf).is_ok() {}
    }
    Ok(hist.stats())
}
