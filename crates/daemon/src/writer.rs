//! The actuator writer: gathers the tick's thrusts from every hosted robot task (with a
//! deadline), maps newtons to normalized commands through each robot type's thrust curve,
//! and sends the motor message(s) stamped with the tick's time to PX4. Also sends the
//! per-robot telemetry at 10 Hz.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use control::RobotStep;
use link::{Link, MotorOutput, encode};
use team::thrust::ThrustCurve;
use tokio::sync::{broadcast, mpsc};

use crate::record::ControllerCsv;
use crate::report::Metrics;
use crate::robot::{RobotResult, Snapshot};
use crate::rx::RateLimited;

/// Per-robot telemetry interval [us of tick time].
pub(crate) const TELEMETRY_INTERVAL_US: u64 = 100_000;

pub(crate) struct WriterRobot {
    pub id: u32,
    pub channel: u32,
    pub curve: ThrustCurve,
}

pub(crate) struct Writer {
    pub output: MotorOutput,
    pub links: Vec<Arc<Link>>,
    pub robots: Vec<WriterRobot>,
    /// How long to wait for the robots' results of a tick.
    pub result_wait: Duration,
    pub metrics: Arc<Mutex<Metrics>>,
    /// The controller record (`--controller-csv`), written after the motor message.
    pub record: Option<ControllerCsv>,
}

fn lock(m: &Mutex<Metrics>) -> std::sync::MutexGuard<'_, Metrics> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Writer {
    pub async fn run(
        mut self,
        mut snapshots: broadcast::Receiver<Arc<Snapshot>>,
        mut results: mpsc::Receiver<RobotResult>,
    ) {
        let n = self.robots.len();
        let all: u64 = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
        let mut thrust = vec![0.0f64; n];
        let mut steps: Vec<Option<RobotStep>> = vec![None; n];
        // Results not yet matched to their tick's snapshot, per robot, oldest first.
        let mut queued: Vec<VecDeque<RobotResult>> = vec![VecDeque::new(); n];
        let mut next_telemetry = 0u64;
        // Largest tick lateness since the last telemetry, sent as `late_us` for operators.
        let mut late_max = Duration::ZERO;
        let mut warn = RateLimited::new(Duration::from_secs(1));
        let mut sent_any = false;
        let mut record = self.record.take();
        loop {
            let s = match snapshots.recv().await {
                Ok(s) => s,
                Err(broadcast::error::RecvError::Lagged(k)) => {
                    lock(&self.metrics).skipped_ticks += k;
                    continue;
                }
                Err(broadcast::error::RecvError::Closed) => break,
            };
            let mut got: u64 = 0;
            // The robot tasks answer a flying tick only when it carries an error.
            if s.flying && s.error.is_some() {
                let deadline = tokio::time::Instant::now() + self.result_wait;
                loop {
                    for (k, q) in queued.iter_mut().enumerate() {
                        // A result of an older tick arrived late: its value is still the
                        // robot's newest, keep it. One of a newer tick (the robots ran
                        // ahead while snapshots queued up) waits for its own snapshot.
                        while let Some(r) = q.front().copied() {
                            if r.tick > s.tick.index {
                                break;
                            }
                            q.pop_front();
                            thrust[k] = r.step.u;
                            steps[k] = Some(r.step);
                            if r.tick == s.tick.index {
                                got |= 1 << k;
                            }
                        }
                    }
                    if got == all {
                        break;
                    }
                    match tokio::time::timeout_at(deadline, results.recv()).await {
                        Ok(Some(r)) => queued[r.robot].push_back(r),
                        Ok(None) | Err(_) => break,
                    }
                }
                let missing = all & !got;
                if missing != 0 {
                    let mut m = lock(&self.metrics);
                    for (k, r) in self.robots.iter().enumerate() {
                        if missing & (1 << k) != 0 {
                            *m.late_results.entry(r.id).or_default() += 1;
                            m.window_late += 1;
                        }
                    }
                }
            } else if !s.flying {
                // Pre-flight / stopped: discard anything left over.
                while results.try_recv().is_ok() {}
                queued.iter_mut().for_each(VecDeque::clear);
            }
            let cmds: Vec<(u32, ThrustCurve, f64)> = self
                .robots
                .iter()
                .enumerate()
                .map(|(k, r)| {
                    let t = if !s.flying || s.failed & (1 << k) != 0 {
                        0.0
                    } else {
                        thrust[k]
                    };
                    (r.channel, r.curve, t)
                })
                .collect();
            let commands = link::motor::thrust_commands(&cmds);
            let mut sent = 0u64;
            let mut errors = 0u64;
            if let Some((li, target)) = s.px4 {
                match link::motor::motor_message(
                    self.output,
                    target,
                    s.flying,
                    &commands,
                    s.tick.time_us,
                ) {
                    Ok(msgs) => {
                        for m in &msgs {
                            match self.links[li].send(m).await {
                                Ok(_) => sent += 1,
                                Err(e) => {
                                    errors += 1;
                                    if let Some(k) = warn.due(Instant::now()) {
                                        tracing::warn!(
                                            "motor message not sent: {e} (+{k} suppressed)"
                                        );
                                    }
                                }
                            }
                        }
                    }
                    Err(e) => {
                        errors += 1;
                        if let Some(k) = warn.due(Instant::now()) {
                            tracing::error!("motor message not encoded: {e} (+{k} suppressed)");
                        }
                    }
                }
            }
            let done = Instant::now();
            {
                let mut m = lock(&self.metrics);
                m.motor_messages += sent;
                m.motor_send_errors += errors;
                if s.px4.is_some() {
                    m.compute.record_duration(done - s.built);
                    m.tick_to_send
                        .record_duration(done.saturating_duration_since(s.tick.deadline));
                }
            }
            if sent > 0 && !sent_any {
                sent_any = true;
                tracing::info!("motor stream to PX4 started ({:?})", self.output);
            }
            if let Some(r) = &mut record {
                if s.flying {
                    r.row(&s, &steps);
                }
                r.flush_due(done);
            }
            if s.last {
                break;
            }
            late_max = late_max.max(s.tick.lateness);
            if s.flying && s.tick.time_us >= next_telemetry {
                next_telemetry = s.tick.time_us + TELEMETRY_INTERVAL_US;
                if let Ok(m) =
                    encode::named_value(s.tick.time_us, "late_us", late_max.as_secs_f64() * 1e6)
                {
                    for l in &self.links {
                        let _ = l.send(&m).await;
                    }
                }
                late_max = Duration::ZERO;
                for (k, r) in self.robots.iter().enumerate() {
                    let phi = steps[k].map_or(0.0, |st| st.phi);
                    let u = cmds[k].2;
                    match encode::robot_telemetry(s.tick.time_us, r.id, &[("u", u), ("phi", phi)]) {
                        Ok(msgs) => {
                            for m in &msgs {
                                for l in &self.links {
                                    let _ = l.send(m).await;
                                }
                            }
                        }
                        Err(e) => tracing::warn!("robot {} telemetry: {e}", r.id),
                    }
                }
            }
        }
        if let Some(r) = &mut record {
            r.finish();
        }
    }
}
