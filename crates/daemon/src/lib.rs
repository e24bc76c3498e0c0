//! `scratchteam fly`: the flight daemon on the companion computer.
//!
//! Start-up checks (team config, gain file and its RFC certificate, hosted robots, motor
//! message layout), then the task layout of docs/daemon.md:
//!
//! ```text
//! link rx tasks (1 per link) --decode--> latest-state store  +  ordered events
//!  (multi-thread runtime)                          |                 |
//! tick (thread, pose or IMU) -----------> snapshot task (core): estimator, reference,
//!                                          handshake, commands, heartbeat, logs
//!                                                  | Arc<Snapshot> (broadcast: same for all)
//!                           robot task 1..n (own RobotController) --mpsc--> writer --> PX4
//!                           (the core, the robot tasks and the writer: the flight thread)
//! ```
//!
//! [`fly`] returns a [`FlightReport`] of what the daemon measured of itself.

pub mod clock;
mod dds;
mod error;
mod fanout;
#[doc(hidden)]
pub mod fanout_bench;
pub mod flight_thread;
pub mod options;
mod record;
mod recorders;
pub mod report;
mod robot;
mod rx;
mod shell;
pub mod startup;
mod writer;

// The decisions (crates/decide), under the names the daemon's modules and its users know.
use decide::{accept, core, motor_check};
pub use decide::{estimator, failsafe, hist, inbound, state};

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use link::{Endpoint, LinkSet, SigningConfig};
use tokio::sync::{broadcast, mpsc, watch};

pub use clock::Tick;
pub use core::StopRequest;
pub use error::Error;
pub use hist::Stats;
pub use options::{
    AllowUnsigned, Clock, DEFAULT_ALLOWED_SYSTEMS, DEFAULT_MAVLINK, DEFAULT_STOP_DESCENT_MAX,
    DdsOptions, FlyOptions, HandshakeOptions, Px4Backend, RequireSigned,
};
pub use report::{FlightReport, Rejections, summary_path_ok};
pub use startup::{Setup, prepare};

use crate::core::{Core, CoreConfig};
use crate::failsafe::Failsafe;
use crate::fanout::{FanOut, Hosting};
use crate::report::{Metrics, Outside};
use crate::rx::{Rx, Shared};
use crate::shell::Shell;
use crate::state::{Estimator, Freshness};
use crate::writer::Writer;

/// How long the writer waits for the robots' results of one tick: half a period on the
/// monotonic clock (then the last value goes out and the robot is counted late), longer in
/// lockstep, where nothing is real-time but every step should carry fresh results.
fn result_wait(clock: Clock, period: Duration) -> Duration {
    match clock {
        Clock::Monotonic | Clock::Pose => period / 2,
        Clock::Link => Duration::from_millis(200),
    }
}

/// Fly until a stop request on `stops` has been carried out (docs/safety.md): `Land`
/// while flying lands the team first (the controlled descent, cut at touchdown or after
/// [`FlyOptions::stop_descent_max`]), `Now` or a second request cuts at once; not flying,
/// either stops at once. A closed channel asks nothing. Refuses to start (an `Err` naming the reason) on an
/// invalid config, a gain file whose certificate does not verify against it, unknown
/// `robots` ids, or a motor layout the link cannot carry. On shutdown: one last motor
/// message with every hosted channel 0 and disarmed, PX4 disarmed if this daemon armed it.
/// The caller shows the report before it writes any file of it
/// ([`FlightReport::write_json`]): a full disk does not lose it.
pub async fn fly(
    opts: FlyOptions,
    stops: mpsc::UnboundedReceiver<StopRequest>,
) -> Result<FlightReport, Error> {
    let started = Instant::now();
    // The certificate check is a few hundred eigenvalue problems: keep it off the runtime.
    let setup = {
        let o = opts.clone();
        tokio::task::spawn_blocking(move || prepare(&o))
            .await
            .map_err(|_| Error::StartupPanicked)??
    };
    let team = &setup.team;
    let failsafe = opts.failsafe.unwrap_or(team.config.failsafe);
    let period = Duration::from_secs_f64(team.config.flight.control_period);
    let hosted_ids = setup.hosted_ids();
    tracing::info!(
        "team {:?}: hosting robots {:?} of {}; clock {}; output {:?}",
        team.config.name,
        hosted_ids,
        team.robots.len(),
        opts.clock.name(),
        opts.output
    );

    if opts.mavlink.is_empty() {
        return Err(Error::Refused("no --mavlink address given".into()));
    }
    let tlog = match &opts.tlog {
        Some(p) => Some(
            link::TlogWriter::create_capped(p, opts.record_max_bytes)
                .map_err(Error::io(format!("creating the --tlog {}", p.display())))?,
        ),
        None => None,
    };
    let record = match &opts.controller_csv {
        Some(p) => Some(
            record::ControllerCsv::create(
                p,
                &hosted_ids,
                opts.controller_csv_every,
                opts.record_max_bytes,
            )
            .map_err(Error::io(format!(
                "creating the --controller-csv {}",
                p.display()
            )))?,
        ),
        None => None,
    };
    // The writer owns the record; its counters are read from this handle at the end.
    let record_file = record.as_ref().map(record::ControllerCsv::file);
    let signing = signing_config(&opts)?;
    let require_signed = required_signatures(&opts, &team.config.security, signing.is_some())?;
    let me = Endpoint::new(opts.system_id, opts.component_id);
    let rule = accept::Rule {
        me,
        mocap_system: opts.mocap_system,
        allowed_systems: opts.allowed_systems.clone(),
        signed: require_signed,
        px4_source: match opts.px4 {
            Px4Backend::Mavlink => accept::Px4Source::Mavlink,
            Px4Backend::Dds(_) => accept::Px4Source::Dds,
        },
    };
    let mut set = LinkSet::new(signing.clone(), tlog.clone());
    let mut links = Vec::with_capacity(opts.mavlink.len());
    for addr in &opts.mavlink {
        let l = set
            .open(addr, me)
            .await
            .map_err(|error| Error::Link {
                address: addr.clone(),
                error,
            })?
            .with_peer_rule(rule.peer_rule())
            .with_judged_peer(accept::peer_hold(links.len()));
        tracing::info!("link {}: {addr}", links.len());
        links.push(Arc::new(l));
    }

    let dds = match &opts.px4 {
        Px4Backend::Mavlink => None,
        Px4Backend::Dds(o) => {
            let side = dds::Px4DdsSide::new(o)?;
            side.check_formats(dds::FORMAT_TIMEOUT).await?;
            Some(side)
        }
    };
    tracing::info!(
        "wiring: {}; clock {} ({})",
        opts.mavlink
            .iter()
            .enumerate()
            .map(|(k, a)| format!("link {k} {a}"))
            .collect::<Vec<_>>()
            .join(", "),
        opts.clock.name(),
        match opts.clock {
            Clock::Monotonic => "real flight, or `scratchteam sitl` in real time, its default",
            Clock::Pose =>
                "real flight or `scratchteam sitl` in real time, ticking on each mocap pose",
            Clock::Link => "lockstep: `scratchteam sitl --lockstep`",
        }
    );
    let shared = Arc::new(Shared::new(opts.clock));
    let pose_clock = (opts.clock == Clock::Pose).then(|| clock::PoseClock::new(period));
    let metrics = Arc::new(Mutex::new(Metrics::default()));
    let (events_tx, events_rx) = mpsc::channel(1024);
    let (snap_tx, _) = broadcast::channel(64);

    let mut rx_tasks = Vec::new();
    for (index, link) in links.iter().enumerate() {
        let rx = Rx {
            index,
            link: link.clone(),
            shared: shared.clone(),
            events: events_tx.clone(),
            rule: rule.clone(),
            clock: opts.clock,
            pose_clock: pose_clock.clone(),
        };
        rx_tasks.push(tokio::spawn(rx.run()));
    }
    if let Some(side) = &dds {
        // PX4 as on the first link: stream requests go there, sensors stay on MAVLink.
        let px4 = Endpoint::new(opts.system_id, link::MAV_COMP_ID_AUTOPILOT1);
        rx_tasks.push(tokio::spawn(side.clone().receive(
            events_tx.clone(),
            px4,
            me,
            0,
        )));
    }
    drop(events_tx);

    let hosting = Hosting::new(&setup.hosted);
    let writer = Writer {
        output: opts.output,
        links: links.clone(),
        robots: hosting.writer,
        result_wait: result_wait(opts.clock, period),
        metrics: metrics.clone(),
        record,
        dds: match &dds {
            Some(side) => Some(dds::DdsWriter {
                side: side.clone(),
                stream: dds::MotorStream::new(startup::dds_motor_map(&setup.hosted)?),
            }),
            None => None,
        },
        shared: shared.clone(),
    };
    let core = Core::new(
        CoreConfig {
            clock: opts.clock,
            metrics: metrics.clone(),
            team_ids: team.robots.iter().map(|r| r.id).collect(),
            quadrants: team.robots.iter().map(|r| (r.id, r.quadrant)).collect(),
            hosted_ids: hosted_ids.clone(),
            estimator: Estimator::new(
                opts.angular_accel_cutoff_hz,
                period.as_secs_f64(),
                team.config.flight.g,
            ),
            freshness: Freshness {
                clock: opts.clock,
                max_age: Duration::from_secs_f64(failsafe.max_input_age),
            },
            failsafe: Failsafe::new(failsafe),
            handshake: opts.handshake,
            stats_interval: opts.stats_interval,
            stop_descent_max: opts.stop_descent_max,
        },
        Instant::now(),
    );
    let dds_side = dds.clone();
    let shell = Shell {
        core,
        clock: opts.clock,
        links: links.clone(),
        shared: shared.clone(),
        metrics: metrics.clone(),
        robot_cmds: hosting.cmds,
        snapshots: None,
        dds,
        me,
        recorders: tlog
            .iter()
            .map(|t| t.file().clone())
            .chain(record_file.clone())
            .map(recorders::RecorderWatch::new)
            .collect(),
    };

    // The real-time clocks' thread: the deadlines (monotonic) or the pose clock's fallback.
    let (tick_thread, tick_rx) = match opts.clock {
        Clock::Link => (None, None),
        Clock::Monotonic | Clock::Pose => {
            let (tx, rx) = watch::channel(None);
            let t = match &pose_clock {
                Some(pose) => clock::spawn_pose_fallback(pose.clone(), tx),
                None => clock::spawn_monotonic(period, tx),
            }
            .map_err(Error::io("starting the tick thread"))?;
            let got = t.report();
            if got.refused() {
                tracing::warn!(
                    "tick thread: {}; its deadlines are kept without it, less tightly under load",
                    got.describe()
                );
            } else {
                tracing::info!("tick thread: {}", got.describe());
            }
            (Some(t), Some(rx))
        }
    };
    let tick_report = tick_thread.as_ref().map(|t| t.report().clone());

    // The shell, the robot tasks and the writer on the flight thread; the receive tasks
    // stay here.
    let robot_tasks = hosting.tasks;
    let ((shell, tick_thread_skipped), flight_thread) =
        flight_thread::run(opts.clock != Clock::Link, move |got| async move {
            tracing::info!("flight thread: {}", got.describe());
            let mut fanout = FanOut::start(robot_tasks, writer, &snap_tx);
            // The shell gets the snapshot sender once the fan-out has subscribed.
            let shell = Shell {
                snapshots: Some(snap_tx),
                ..shell
            };
            let mut shell = shell.run(events_rx, tick_rx, stops).await;
            // Deadlines the thread skipped also show up as gaps in the tick index (counted
            // by the core with the ticks it did not pick up in time); the report gives both.
            let tick_thread_skipped = tick_thread.map(|t| t.stop());
            // The writer sends the last (zero, disarmed) motor message, then ends.
            fanout.writer_done().await;
            shell.finish().await;
            fanout.join().await;
            (shell, tick_thread_skipped)
        })
        .await?;
    for t in &rx_tasks {
        t.abort();
    }
    if let Some(t) = &tlog {
        match t.flush() {
            Ok(()) => tracing::info!("tlog: {} frames in {}", t.frames(), t.path().display()),
            Err(e) => tracing::error!("tlog {}: {e}", t.path().display()),
        }
    }

    let decode_errors = shared
        .decode_errors
        .load(std::sync::atomic::Ordering::Relaxed);
    let skipped_frames = links.iter().map(|l| l.skipped()).sum();
    let report = {
        let m = metrics.lock().unwrap_or_else(|p| p.into_inner());
        report::flight_report(
            &m,
            opts.clock,
            hosted_ids,
            started.elapsed().as_secs_f64(),
            Outside {
                tick_thread: tick_report,
                tick_thread_skipped,
                flight_thread,
                pose_clock: pose_clock.map(|p| report::PoseClockReport {
                    fallback_ticks: p.fallbacks(),
                    poses_too_soon: p.too_soon(),
                    interval_us: p.intervals(),
                }),
                decode_errors,
                link_skipped_frames: skipped_frames,
                link_peer_moves: links.iter().map(|l| l.peer_changes()).sum(),
                tlog_dropped: tlog.as_ref().map_or(0, |t| t.dropped()),
                tlog_errors: tlog.as_ref().map_or(0, |t| t.errors()),
                tlog_capped: tlog.as_ref().map_or(0, |t| t.file().capped()),
                controller_csv_capped: record_file.as_ref().map_or(0, |f| f.capped()),
                controller_csv_dropped: record_file.as_ref().map_or(0, |f| f.dropped()),
                controller_csv_errors: record_file.as_ref().map_or(0, |f| f.errors()),
                rejected: shared.rejections(),
                dds: dds_side.map(|d| d.counters.snapshot()).unwrap_or_default(),
                failsafe_events: shell.core.failsafe_events().to_vec(),
                unsigned_allowed: match &opts.signing_key {
                    Some(_) => opts
                        .allow_unsigned
                        .names()
                        .iter()
                        .map(|n| n.to_string())
                        .collect(),
                    None => Vec::new(),
                },
            },
        )
    };
    tracing::info!(
        "stopped after {:.1} s: {} ticks ({} flying), compute {}, late robot results {}",
        report.duration_s,
        report.ticks,
        report.flying_ticks,
        report.compute_time_us,
        report.late_robot_results
    );
    Ok(report)
}

/// Which sources must sign. With a key: every one (PX4, the mocap bridge, the ground
/// stations) but those the operator names in `--allow-unsigned`, each opt-out a warning
/// that says what it leaves open; `--require-signed` and the config's `[security]
/// require_signed` are the explicit form, and contradict an opt-out of the same source.
/// Without a key, none (the start-up warning of [`signing_config`] says what that means),
/// and a requirement is a start-up error naming where it came from. The one place all of
/// this is checked.
fn required_signatures(
    opts: &FlyOptions,
    config: &team::SecurityConfig,
    have_key: bool,
) -> Result<RequireSigned, Error> {
    let explicit = opts.require_signed.join(config);
    let from = || match (opts.require_signed.any(), !config.require_signed.is_empty()) {
        (true, true) => format!(
            "--require-signed and [security] require_signed in {}",
            opts.config.display()
        ),
        (true, false) => "--require-signed".to_owned(),
        _ => format!("[security] require_signed in {}", opts.config.display()),
    };
    if !have_key {
        if explicit.any() {
            return Err(Error::Refused(format!(
                "{} needs a --signing-key to check the signatures with",
                from()
            )));
        }
        if opts.allow_unsigned.any() {
            tracing::warn!(
                "--allow-unsigned has no effect without a --signing-key: nothing is signed"
            );
        }
        return Ok(RequireSigned::default());
    }
    let allow = opts.allow_unsigned;
    let both = RequireSigned {
        px4: explicit.px4 && allow.px4,
        mocap: explicit.mocap && allow.mocap,
        gcs: false,
    };
    if both.any() {
        return Err(Error::Refused(format!(
            "{} and --allow-unsigned both name {}",
            from(),
            both.names().join(", ")
        )));
    }
    let required = RequireSigned {
        px4: !allow.px4,
        mocap: !allow.mocap,
        gcs: !allow.gcs,
    };
    for name in allow.names() {
        let open = match name {
            "px4" => {
                "anyone who can send to PX4's link can claim PX4: feed the estimator attitude and IMU within the input gates, move the motor stream's peer, and keep saying \"disarmed\" (believed after 2.5 s without PX4's own \"armed\")"
            }
            "mocap" => {
                "anyone who can send to the mocap link can claim the bridge and walk the team's pose within the gates (0.1 m + 10 m/s per sample)"
            }
            _ => {
                "anyone who can reach a ground-station link and claim an --allow-system id can arm, disarm, inject failures and move the reference"
            }
        };
        tracing::warn!(
            "--allow-unsigned {name}: {name}'s unsigned frames are believed: {open} (docs/security.md)"
        );
    }
    tracing::info!("signatures required of: {}", required.names().join(", "));
    Ok(required)
}

/// The links' signing set-up from `--signing-key` (an error names the file), and the
/// start-up line saying whether commands are authenticated.
fn signing_config(opts: &FlyOptions) -> Result<Option<SigningConfig>, Error> {
    let Some(path) = &opts.signing_key else {
        tracing::warn!(
            "no --signing-key: nothing is authenticated. Anyone who can send a datagram to a link can claim a ground station in {:?} and arm, disarm, inject failures and move the reference; claim PX4 and feed attitude and IMU within the input gates, or say \"disarmed\" until it is believed (2.5 s without PX4's own \"armed\"); claim the mocap bridge and walk the pose within the gates. An on-path sender can also drop, delay and rewrite every frame (docs/security.md)",
            opts.allowed_systems
        );
        return Ok(None);
    };
    let mut c = SigningConfig::from_key_file(path, 0).map_err(|error| Error::SigningKey {
        path: path.clone(),
        error,
    })?;
    // Unsigned frames reach the receive tasks, which decide per message: PX4's serial link
    // and the mocap bridge may be unsigned, ground-station commands may not.
    c.accept_unsigned = true;
    tracing::info!(
        "MAVLink signing on: commands must be signed with the key in {} and come from systems {:?}; outgoing frames are signed",
        path.display(),
        opts.allowed_systems
    );
    Ok(Some(c))
}
