//! The run's counters and histograms, updated by the core and the writer; the daemon's
//! report turns them into its `FlightReport`.

use std::collections::BTreeMap;
use std::time::Instant;

use crate::hist::Windowed;
use crate::tick::Tick;

/// Shared, updated by the snapshot task and the writer.
#[derive(Debug, Default)]
pub struct Metrics {
    pub lateness: Windowed,
    pub dispatch: Windowed,
    pub compute: Windowed,
    pub tick_to_send: Windowed,
    pub pose_to_send: Windowed,
    pub pose_age: Windowed,
    pub imu_age: Windowed,
    pub ticks: u64,
    pub flying_ticks: u64,
    pub skipped_ticks: u64,
    pub late_results: BTreeMap<u32, u64>,
    pub window_late: u64,
    pub stale_ticks: u64,
    pub fallback_ticks: u64,
    pub motor_messages: u64,
    pub motor_send_errors: u64,
    pub handshakes_completed: u64,
    pub handshakes_failed: u64,
    pub px4_heartbeat_losses: u64,
    pub gcs_losses: u64,
    pub commands: u64,
    pub recorder_faults: u64,
    pub disarms_refused: u64,
    /// PX4 "disarmed" reports the core held back (`failsafe::DisarmConfirm`).
    pub disarms_held: u64,
    /// Per robot id: episodes of its motor at 0 rpm while commanded (`motor_check`).
    pub dead_motors: BTreeMap<u32, u64>,
}

impl Metrics {
    /// The motor message(s) of `tick` went out at `done`.
    pub fn sent(&mut self, tick: &Tick, done: Instant) {
        let waited = done.saturating_duration_since(tick.deadline);
        self.tick_to_send.record_duration(waited);
        if tick.by_pose {
            self.pose_to_send.record_duration(waited);
        }
    }

    /// One log line for the window since the last call, then a new window.
    pub fn log_window(&mut self, monotonic: bool, decode_errors: u64) {
        let w = |h: &mut Windowed| {
            let s = h.window.stats();
            h.window.reset();
            s
        };
        let compute = w(&mut self.compute);
        let pose = w(&mut self.pose_age);
        let imu = w(&mut self.imu_age);
        let e2e = w(&mut self.tick_to_send);
        let pose_e2e = w(&mut self.pose_to_send);
        if pose_e2e.count > 0 {
            tracing::info!("pose->send {pose_e2e}");
        }
        if monotonic {
            let late = w(&mut self.lateness);
            let dispatch = w(&mut self.dispatch);
            tracing::info!(
                "ticks {} (flying {}, skipped {}); lateness {late}; dispatch {dispatch}; compute {compute}; tick->send {e2e}; pose age {pose}; imu age {imu}; late robot results {}; decode errors {decode_errors}",
                self.ticks,
                self.flying_ticks,
                self.skipped_ticks,
                self.window_late
            );
        } else {
            tracing::info!(
                "ticks {} (flying {}); compute {compute}; imu->send {e2e}; pose age {pose}; imu age {imu}; late robot results {}; decode errors {decode_errors}",
                self.ticks,
                self.flying_ticks,
                self.window_late
            );
        }
        self.window_late = 0;
    }
}
