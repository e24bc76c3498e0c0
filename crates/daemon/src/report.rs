//! The run's self-measurement: shared counters and histograms, the periodic log line and
//! the [`FlightReport`] returned (and written as JSON) at shutdown.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::clock::TickReport;
use crate::failsafe::FailsafeEvent;
use crate::flight_thread::FlightThreadReport;
use crate::hist::Stats;

/// What the daemon measured of itself over the run.
#[derive(Debug, Clone, Serialize)]
pub struct FlightReport {
    /// `monotonic`, `pose` or `link`.
    pub clock: String,
    /// What the tick thread (monotonic; the pose clock's fallback) asked for and got:
    /// its wait, spin and whether SCHED_FIFO / mlockall / pinning were granted.
    pub tick_thread: Option<TickReport>,
    /// What the flight thread (the core, the robot tasks, the writer) asked for and got.
    pub flight_thread: FlightThreadReport,
    /// Robot ids this daemon hosted.
    pub robots: Vec<u32>,
    /// Wall time from start-up to shutdown [s].
    pub duration_s: f64,
    /// Ticks handled (pre-flight streaming included).
    pub ticks: u64,
    /// Ticks on which the controllers ran.
    pub flying_ticks: u64,
    /// Ticks lost: gaps in the tick index seen by the snapshot task (a deadline the tick
    /// thread overran by a whole period, or a tick not picked up before the next one;
    /// monotonic clock), plus snapshots the writer fell behind on.
    pub skipped_ticks: u64,
    /// Of `skipped_ticks`, the deadlines the tick thread itself overran by a whole period
    /// and skipped (monotonic clock; 0 on the pose clock, whose fallback deadline follows
    /// the last tick); the rest were ticks that the snapshot task did not pick up before
    /// the next one.
    pub tick_thread_skipped: Option<u64>,
    /// Tick thread: emission time minus the absolute deadline (monotonic clock; the pose
    /// clock's fallback ticks).
    pub tick_lateness_us: Option<Stats>,
    /// Deadline (a pose tick: the pose's arrival) to the moment the snapshot task handles
    /// the tick (monotonic and pose clocks).
    pub tick_dispatch_us: Option<Stats>,
    /// Snapshot built -> motor message(s) sent, per tick.
    pub compute_time_us: Stats,
    /// Tick deadline (monotonic), pose or deadline (pose) or IMU arrival (link) -> motor
    /// message(s) sent.
    pub tick_to_send_us: Stats,
    /// `Clock::Pose`: the instant a mocap pose was received to the instant the motor
    /// message(s) of its tick were sent, over the ticks poses made.
    pub pose_to_send_us: Option<Stats>,
    /// `Clock::Pose`: how the pose stream ticked.
    pub pose_clock: Option<PoseClockReport>,
    /// Age of the pose (mocap, or LOCAL_POSITION_NED) at use: tick time minus receive instant.
    pub pose_age_us: Stats,
    /// Age of the IMU sample at use.
    pub imu_age_us: Stats,
    /// Robot results that missed the writer's deadline (their last value was sent).
    pub late_robot_results: u64,
    pub late_results_by_robot: BTreeMap<u32, u64>,
    /// Per robot id: how often PX4's ESC telemetry reported its motor at 0 rpm while the
    /// daemon commanded it thrust (a motor failed outside the daemon: `motor_check`).
    pub dead_motor_reports: BTreeMap<u32, u64>,
    /// Flying ticks without a current pose: the last snapshot was held.
    pub stale_ticks: u64,
    /// Ticks whose position came from LOCAL_POSITION_NED (mocap stale or absent).
    pub fallback_ticks: u64,
    /// Inbound messages `link::decode` rejected.
    pub decode_errors: u64,
    /// Frames the links skipped (undecodable payload, signature).
    pub link_skipped_frames: u64,
    /// Moves of a link's reply peer to another address (`link::PeerRule`; the first peer
    /// of a link is not a move). Each is announced as a critical STATUSTEXT.
    pub link_peer_moves: u64,
    /// `--tlog` records dropped because the writer was behind (slow disk, stalled pipe),
    /// and its write errors.
    pub tlog_dropped: u64,
    pub tlog_errors: u64,
    /// `--controller-csv` rows dropped because the writer was behind, and its write errors.
    pub controller_csv_dropped: u64,
    pub controller_csv_errors: u64,
    /// Records not written because the file reached `--record-max-mb` (tlog, CSV).
    pub tlog_capped: u64,
    pub controller_csv_capped: u64,
    /// Announcements (STATUSTEXT + log line) of a failing record: write errors or drops
    /// of the tlog or the controller CSV, at most one per record every 5 s.
    pub recorder_faults: u64,
    /// Motor messages sent to PX4.
    pub motor_messages: u64,
    /// Motor messages that could not be encoded or sent.
    pub motor_send_errors: u64,
    /// Offboard + arm handshakes completed / failed.
    pub handshakes_completed: u64,
    pub handshakes_failed: u64,
    /// PX4 heartbeat losses (motors stopped).
    pub px4_heartbeat_losses: u64,
    /// Ground-station heartbeat losses (the link-loss rule).
    pub gcs_losses: u64,
    /// What the failsafe did, in order (docs/safety.md).
    pub failsafe_events: Vec<FailsafeEvent>,
    /// Commands addressed to this daemon.
    pub commands: u64,
    /// DISARMs refused because the payload was airborne and the force flag was not set.
    pub disarms_refused: u64,
    /// Ground-station messages (COMMAND_LONG, SET_POSITION_TARGET_LOCAL_NED) dropped
    /// because they were unsigned while a signing key is set; with `--require-signed`,
    /// also PX4's or the mocap bridge's unsigned frames.
    pub rejected_unsigned: u64,
    /// Signed frames (any message) dropped because the signature did not verify.
    pub rejected_bad_signature: u64,
    /// Signed frames (any message) dropped as replays: timestamp not newer than the
    /// stream's last one, or a new stream older than `link::signing::NEW_STREAM_WINDOW`.
    pub rejected_replay: u64,
    /// Ground-station messages dropped because their system is not in `--allow-system`.
    pub rejected_system: u64,
    /// PX4's or the mocap bridge's frames on another link than the one it was first
    /// heard on.
    pub rejected_link: u64,
    /// Sensor samples not stored because a newer one of their stream was there.
    pub overtaken_samples: u64,
    /// Sensor samples stamped more than `daemon::inbound::MAX_STAMP_LEAD_US` ahead of
    /// the receive clock: refused.
    pub refused_future_stamps: u64,
    /// Mocap poses held by the position-jump gate.
    pub held_pose_jumps: u64,
    /// Mocap poses or PX4 attitudes held by the attitude gate.
    pub held_attitude_jumps: u64,
    /// PX4 "disarmed" reports not believed yet (`daemon::failsafe::DISARM_CONFIRM`).
    pub px4_disarms_held: u64,
    /// `--px4 dds`: PX4 samples dropped because they did not decode (docs/security.md).
    pub dds_bad_samples: u64,
    /// `--px4 dds`: samples on PX4's topics from a participant other than PX4's agent,
    /// refused.
    pub dds_refused_strangers: u64,
    /// `--px4 dds`: PX4 state samples saying disarmed or out of offboard, not believed yet
    /// (`DOWN_CONFIRM`, 0.5 s without a sample saying armed and offboard).
    pub dds_downs_held: u64,
    /// Sources the operator let send unsigned frames although the daemon has a key
    /// (`--allow-unsigned`: "px4", "mocap", "gcs"); empty without a key (then nothing is
    /// signed) or in the secure default.
    pub unsigned_allowed: Vec<String>,
}

/// The DDS receive side's counters of [`FlightReport`] (zero over MAVLink).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DdsRejections {
    pub bad_samples: u64,
    pub strangers: u64,
    pub downs_held: u64,
}

impl FlightReport {
    /// Write the report as JSON to `path`, atomically: into a temporary file beside it,
    /// synced, then renamed over `path`. A reader sees the old file or the whole new one,
    /// never an empty or a partial one (a full disk fails the write and leaves `path` as
    /// it was). Only a regular file is replaced ([`summary_path_ok`]).
    pub fn write_json(&self, path: &Path) -> Result<(), crate::Error> {
        let text = serde_json::to_string_pretty(self).expect("a FlightReport serializes") + "\n";
        summary_path_ok(path)
            .and_then(|()| write_atomically(path, text.as_bytes()))
            .map_err(|error| crate::Error::Summary {
                path: path.to_path_buf(),
                error,
            })
    }
}

/// Ok if the summary may be written at `path`: nothing there yet, or a regular file. A
/// device, a FIFO or a directory is refused (the atomic write renames over whatever is
/// there: as root, `--summary /dev/full` would replace the device node with a file).
/// `fly` checks it at start-up too, so a bad path is refused before the flight.
pub fn summary_path_ok(path: &Path) -> std::io::Result<()> {
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
        Ok(_) => team::diagnostics::regular_file(path),
    }
}

/// `bytes` to `path` through `.<name>.tmp` beside it, synced, renamed; the temporary file
/// is removed on failure.
fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("not a file name"))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(".tmp");
    let tmp = path.with_file_name(tmp_name);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// How `Clock::Pose` ticked: the period now follows the pose stream.
#[derive(Debug, Clone, Serialize)]
pub struct PoseClockReport {
    /// Ticks the fallback deadline made (no pose within a period + `clock::POSE_GRACE`).
    pub fallback_ticks: u64,
    /// Poses that came too soon after a tick to make one (`clock::POSE_MIN_SPACING`).
    pub poses_too_soon: u64,
    /// Interval between consecutive ticks [us]: the period the controller actually ran at.
    pub interval_us: Stats,
}

/// The authentication counters of [`FlightReport`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rejections {
    pub unsigned: u64,
    pub bad_signature: u64,
    pub replay: u64,
    pub system: u64,
    pub wrong_link: u64,
    pub overtaken: u64,
    pub ahead_of_clock: u64,
    pub pose_jumps: u64,
    pub attitude_jumps: u64,
}

/// What the report takes from outside the metrics: the receive side's counters and the
/// failsafe's events.
pub(crate) struct Outside {
    pub tick_thread: Option<TickReport>,
    pub tick_thread_skipped: Option<u64>,
    pub flight_thread: FlightThreadReport,
    pub pose_clock: Option<PoseClockReport>,
    pub decode_errors: u64,
    pub link_skipped_frames: u64,
    pub link_peer_moves: u64,
    pub tlog_dropped: u64,
    pub tlog_errors: u64,
    pub controller_csv_dropped: u64,
    pub controller_csv_errors: u64,
    pub tlog_capped: u64,
    pub controller_csv_capped: u64,
    pub rejected: Rejections,
    pub dds: DdsRejections,
    pub failsafe_events: Vec<FailsafeEvent>,
    pub unsigned_allowed: Vec<String>,
}

pub(crate) use decide::metrics::Metrics;

/// The [`FlightReport`] of the core's metrics `m` and what the shell measured outside them.
pub(crate) fn flight_report(
    m: &Metrics,
    clock: crate::Clock,
    robots: Vec<u32>,
    duration_s: f64,
    outside: Outside,
) -> FlightReport {
    let Outside {
        tick_thread,
        tick_thread_skipped,
        flight_thread,
        pose_clock,
        decode_errors,
        link_skipped_frames,
        link_peer_moves,
        tlog_dropped,
        tlog_errors,
        controller_csv_dropped,
        controller_csv_errors,
        tlog_capped,
        controller_csv_capped,
        rejected,
        dds,
        failsafe_events,
        unsigned_allowed,
    } = outside;
    let monotonic = clock.real_time();
    FlightReport {
        clock: clock.name().to_owned(),
        tick_thread,
        flight_thread,
        robots,
        duration_s,
        ticks: m.ticks,
        flying_ticks: m.flying_ticks,
        skipped_ticks: m.skipped_ticks,
        tick_thread_skipped,
        tick_lateness_us: monotonic.then(|| m.lateness.total.stats()),
        tick_dispatch_us: monotonic.then(|| m.dispatch.total.stats()),
        compute_time_us: m.compute.total.stats(),
        tick_to_send_us: m.tick_to_send.total.stats(),
        pose_to_send_us: (clock == crate::Clock::Pose).then(|| m.pose_to_send.total.stats()),
        pose_clock,
        pose_age_us: m.pose_age.total.stats(),
        imu_age_us: m.imu_age.total.stats(),
        late_robot_results: m.late_results.values().sum(),
        late_results_by_robot: m.late_results.clone(),
        dead_motor_reports: m.dead_motors.clone(),
        stale_ticks: m.stale_ticks,
        fallback_ticks: m.fallback_ticks,
        decode_errors,
        link_skipped_frames,
        link_peer_moves,
        tlog_dropped,
        tlog_errors,
        controller_csv_dropped,
        controller_csv_errors,
        tlog_capped,
        controller_csv_capped,
        recorder_faults: m.recorder_faults,
        motor_messages: m.motor_messages,
        motor_send_errors: m.motor_send_errors,
        handshakes_completed: m.handshakes_completed,
        handshakes_failed: m.handshakes_failed,
        px4_heartbeat_losses: m.px4_heartbeat_losses,
        gcs_losses: m.gcs_losses,
        failsafe_events,
        commands: m.commands,
        disarms_refused: m.disarms_refused,
        rejected_unsigned: rejected.unsigned,
        rejected_bad_signature: rejected.bad_signature,
        rejected_replay: rejected.replay,
        rejected_system: rejected.system,
        rejected_link: rejected.wrong_link,
        overtaken_samples: rejected.overtaken,
        refused_future_stamps: rejected.ahead_of_clock,
        held_pose_jumps: rejected.pose_jumps,
        held_attitude_jumps: rejected.attitude_jumps,
        px4_disarms_held: m.disarms_held,
        dds_bad_samples: dds.bad_samples,
        dds_refused_strangers: dds.strangers,
        dds_downs_held: dds.downs_held,
        unsigned_allowed,
    }
}

#[cfg(test)]
mod tests {
    use super::write_atomically;

    #[test]
    fn an_atomic_write_replaces_the_whole_file_or_leaves_it() {
        let dir = std::env::temp_dir().join(format!("daemon-summary-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("daemon.json");
        std::fs::write(&path, "{\"old\": 1}\n").unwrap();
        write_atomically(&path, b"{\"new\": 2}\n").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"new\": 2}\n");
        assert!(
            !dir.join(".daemon.json.tmp").exists(),
            "no temporary file left"
        );
        // The temporary file cannot be made (a directory holds its name): the write
        // fails and the old file is whole.
        std::fs::create_dir(dir.join(".daemon.json.tmp")).unwrap();
        assert!(write_atomically(&path, b"{\"newer\": 3}\n").is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"new\": 2}\n");
        std::fs::remove_dir_all(&dir).ok();
    }
}
