//! The actuator writer: gathers the tick's thrusts from every hosted robot task (with a
//! deadline), maps newtons to normalized commands through each robot type's thrust curve,
//! and sends the motor message(s) stamped with the tick's time to PX4. Also sends the
//! per-robot telemetry at 10 Hz.
//!
//! [`Gather`] is the pure part (which result belongs to which tick, each robot's thrust,
//! when telemetry is due, what it says); [`Writer::run`] the send loop around it.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use control::RobotStep;
use link::mav::MavMessage;
use link::{Link, MotorOutput, encode};
use team::thrust::ThrustCurve;
use tokio::sync::{broadcast, mpsc};

use crate::dds::DdsWriter;
use crate::motor_check::MotorCheck;
use crate::record::ControllerCsv;
use crate::report::Metrics;
use crate::robot::{Answers, RobotResult, Snapshot};
use crate::rx::{RateLimited, Shared};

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
    /// PX4 over DDS (`--px4 dds`): the motors go there instead of `output` on a link.
    pub dds: Option<DdsWriter>,
    /// PX4's ESC telemetry, for the dead-motor check ([`MotorCheck`]).
    pub shared: Arc<Shared>,
}

fn lock(m: &Mutex<Metrics>) -> std::sync::MutexGuard<'_, Metrics> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The pure part of the writer: results matched to ticks, the thrusts and the telemetry.
pub(crate) struct Gather {
    thrust: Vec<f64>,
    /// The tick's (channel, curve, thrust [N]), rebuilt in place every tick.
    cmds: Vec<(u32, ThrustCurve, f64)>,
    steps: Vec<Option<RobotStep>>,
    /// Results not yet matched to their tick's snapshot, per robot, oldest first.
    queued: Vec<VecDeque<RobotResult>>,
    /// Robots (bit = hosted index) whose result of the current tick arrived.
    got: u64,
    all: u64,
    next_telemetry: u64,
    /// Largest tick lateness since the last telemetry, sent as `late_us` for operators.
    late_max: Duration,
}

impl Gather {
    pub fn new(n: usize) -> Self {
        Self {
            thrust: vec![0.0; n],
            cmds: Vec::with_capacity(n),
            steps: vec![None; n],
            queued: vec![VecDeque::new(); n],
            got: 0,
            all: if n == 64 { u64::MAX } else { (1u64 << n) - 1 },
            next_telemetry: 0,
            late_max: Duration::ZERO,
        }
    }

    /// Start gathering the results of a new tick.
    pub fn begin(&mut self) {
        self.got = 0;
    }

    pub fn push(&mut self, r: RobotResult) {
        self.queued[r.robot].push_back(r);
    }

    /// Take the queued results up to tick `index`; true once every robot answered it.
    pub fn settle(&mut self, index: u64) -> bool {
        for (k, q) in self.queued.iter_mut().enumerate() {
            // A result of an older tick arrived late: its value is still the robot's
            // newest, keep it. One of a newer tick (the robots ran ahead while snapshots
            // queued up) waits for its own snapshot.
            while let Some(r) = q.front().copied() {
                if r.tick > index {
                    break;
                }
                q.pop_front();
                self.thrust[k] = r.step.u;
                self.steps[k] = Some(r.step);
                if r.tick == index {
                    self.got |= 1 << k;
                }
            }
        }
        self.got == self.all
    }

    /// Robots (bit = hosted index) whose result of the current tick is missing.
    pub fn missing(&self) -> u64 {
        self.all & !self.got
    }

    /// Pre-flight / stopped: forget what is queued.
    pub fn discard(&mut self) {
        self.queued.iter_mut().for_each(VecDeque::clear);
    }

    pub fn steps(&self) -> &[Option<RobotStep>] {
        &self.steps
    }

    /// (channel, curve, thrust [N]) per hosted robot: 0 N unless flying and not failed.
    pub fn commands(&mut self, robots: &[WriterRobot], s: &Snapshot) -> &[(u32, ThrustCurve, f64)] {
        self.cmds.clear();
        self.cmds.extend(robots.iter().enumerate().map(|(k, r)| {
            let t = if !s.flying || s.failed & (1 << k) != 0 {
                0.0
            } else {
                self.thrust[k]
            };
            (r.channel, r.curve, t)
        }));
        &self.cmds
    }

    /// What the last [`Gather::commands`] built.
    pub fn last_commands(&self) -> &[(u32, ThrustCurve, f64)] {
        &self.cmds
    }

    /// The telemetry due at this snapshot (every [`TELEMETRY_INTERVAL_US`] of flying tick
    /// time): `late_us`, then `u` and `phi` of every robot (as last [`Gather::commands`]),
    /// for every link.
    pub fn telemetry(&mut self, robots: &[WriterRobot], s: &Snapshot) -> Vec<MavMessage> {
        self.late_max = self.late_max.max(s.tick.lateness);
        if !s.flying || s.tick.time_us < self.next_telemetry {
            return Vec::new();
        }
        self.next_telemetry = s.tick.time_us + TELEMETRY_INTERVAL_US;
        let mut out = Vec::new();
        let late_us = self.late_max.as_secs_f64() * 1e6;
        if let Ok(m) = encode::named_value(s.tick.time_us, "late_us", late_us) {
            out.push(m);
        }
        self.late_max = Duration::ZERO;
        for (k, r) in robots.iter().enumerate() {
            let phi = self.steps[k].map_or(0.0, |st| st.phi);
            let u = self.cmds.get(k).map_or(0.0, |c| c.2);
            match encode::robot_telemetry(s.tick.time_us, r.id, &[("u", u), ("phi", phi)]) {
                Ok(msgs) => out.extend(msgs),
                Err(e) => tracing::warn!("robot {} telemetry: {e}", r.id),
            }
        }
        out
    }
}

impl Writer {
    pub async fn run(
        mut self,
        mut snapshots: broadcast::Receiver<Arc<Snapshot>>,
        mut results: mpsc::Receiver<RobotResult>,
        answers: &Answers,
    ) {
        let mut gather = Gather::new(self.robots.len());
        let mut warn = RateLimited::new(Duration::from_secs(1));
        let mut sent_any = false;
        let mut record = self.record.take();
        let mut motors = MotorCheck::new(self.robots.len());
        loop {
            let s = match snapshots.recv().await {
                Ok(s) => s,
                Err(broadcast::error::RecvError::Lagged(k)) => {
                    lock(&self.metrics).skipped_ticks += k;
                    continue;
                }
                Err(broadcast::error::RecvError::Closed) => break,
            };
            gather.begin();
            // The robot tasks answer a flying tick only when it carries an error.
            if s.flying && s.error.is_some() {
                self.wait_for_results(&mut gather, &mut results, answers, s.tick.index)
                    .await;
            } else if !s.flying {
                while results.try_recv().is_ok() {}
                gather.discard();
            }
            let cmds = gather.commands(&self.robots, &s);
            let (sent, errors) = self.send_motors(&s, cmds, &mut warn).await;
            let done = Instant::now();
            {
                let mut m = lock(&self.metrics);
                m.motor_messages += sent;
                m.motor_send_errors += errors;
                if s.px4.is_some() {
                    m.compute.record_duration(done - s.built);
                    m.sent(&s.tick, done);
                }
            }
            if sent > 0 && !sent_any {
                sent_any = true;
                match &self.dds {
                    Some(_) => tracing::info!("motor stream to PX4 started (DDS heartbeat)"),
                    None => tracing::info!("motor stream to PX4 started ({:?})", self.output),
                }
            }
            if let Some(r) = &mut record
                && s.flying
            {
                r.row(&s, gather.steps());
            }
            if s.last {
                break;
            }
            let mut out = gather.telemetry(&self.robots, &s);
            if s.flying {
                out.extend(self.dead_motors(&mut motors, gather.last_commands()));
            }
            if !out.is_empty() {
                for l in &self.links {
                    let me = l.endpoint();
                    let batch: Vec<_> = out.iter().map(|m| (me, m)).collect();
                    let _ = l
                        .send_batch_to_recent_peers(&batch, crate::shell::LISTENERS_WITHIN)
                        .await;
                }
            }
        }
        if let Some(r) = &mut record {
            r.finish();
        }
    }

    /// Robots commanded thrust whose motor PX4's ESC telemetry reports at 0 rpm: a warning,
    /// a count in the flight report and a STATUSTEXT (returned) per episode.
    fn dead_motors(
        &self,
        check: &mut MotorCheck,
        cmds: &[(u32, ThrustCurve, f64)],
    ) -> Vec<MavMessage> {
        let commanded: Vec<(u32, f64)> = cmds.iter().map(|&(c, _, t)| (c, t)).collect();
        let dead = check.observe(&commanded, &self.shared.esc(), Instant::now());
        let mut out = Vec::new();
        for k in dead {
            let r = &self.robots[k];
            let text = format!(
                "robot {}: motor at 0 rpm while commanded {:.1} N",
                r.id, commanded[k].1
            );
            tracing::warn!("{text} (PX4 ESC telemetry, channel {})", r.channel);
            *lock(&self.metrics).dead_motors.entry(r.id).or_default() += 1;
            out.extend(encode::statustext(link::Severity::Critical, &text));
        }
        out
    }

    /// Wait up to `result_wait` for every robot's result of tick `index`, woken by the
    /// last robot's answer (`answers`); count the late.
    async fn wait_for_results(
        &self,
        gather: &mut Gather,
        results: &mut mpsc::Receiver<RobotResult>,
        answers: &Answers,
        index: u64,
    ) {
        let mut deadline = None;
        loop {
            let open = loop {
                match results.try_recv() {
                    Ok(r) => gather.push(r),
                    Err(mpsc::error::TryRecvError::Empty) => break true,
                    Err(mpsc::error::TryRecvError::Disconnected) => break false,
                }
            };
            if gather.settle(index) || !open {
                break;
            }
            // The timer is armed only when a result is missing at the first look.
            let d = *deadline.get_or_insert_with(|| tokio::time::Instant::now() + self.result_wait);
            if tokio::time::timeout_at(d, answers.wait()).await.is_err() {
                // The deadline: take what came in meanwhile, send without the rest.
                while let Ok(r) = results.try_recv() {
                    gather.push(r);
                }
                gather.settle(index);
                break;
            }
        }
        let missing = gather.missing();
        if missing != 0 {
            let mut m = lock(&self.metrics);
            for (k, r) in self.robots.iter().enumerate() {
                if missing & (1 << k) != 0 {
                    *m.late_results.entry(r.id).or_default() += 1;
                    m.window_late += 1;
                }
            }
        }
    }

    /// The motor message(s) of this snapshot to PX4: (sent, errors).
    async fn send_motors(
        &mut self,
        s: &Snapshot,
        cmds: &[(u32, ThrustCurve, f64)],
        warn: &mut RateLimited,
    ) -> (u64, u64) {
        // No target: the daemon is idle and gives PX4 no offboard signal (docs/daemon.md).
        let Some((li, target)) = s.px4 else {
            return (0, 0);
        };
        if let Some(d) = &mut self.dds {
            return d.send(s, cmds);
        }
        let commands = link::motor::thrust_commands(cmds);
        let (mut sent, mut errors) = (0, 0);
        match link::motor::motor_message(self.output, target, s.flying, &commands, s.tick.time_us) {
            Ok(msgs) => {
                // The messages of one tick (two SET_ACTUATOR_CONTROL_TARGET groups for more
                // than eight channels) in one datagram: one send, one wake-up of PX4.
                let link = &self.links[li];
                let me = link.endpoint();
                let batch: Vec<_> = msgs.iter().map(|m| (me, m)).collect();
                match link.send_batch(&batch).await {
                    Ok(_) => sent += msgs.len() as u64,
                    Err(e) => {
                        errors += 1;
                        if let Some(k) = warn.due(Instant::now()) {
                            tracing::warn!("motor message not sent: {e} (+{k} suppressed)");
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
        (sent, errors)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::Tick;

    fn result(robot: usize, tick: u64, u: f64) -> RobotResult {
        RobotResult {
            tick,
            robot,
            step: RobotStep {
                eta: 0.0,
                phi: 0.5,
                k: 0.0,
                u_f: 0.0,
                u_s: u,
                u,
                clipped: false,
                failed: false,
                latched: false,
            },
        }
    }

    fn robots() -> Vec<WriterRobot> {
        (0..2)
            .map(|k| WriterRobot {
                id: k + 1,
                channel: k,
                curve: ThrustCurve {
                    max_thrust: 10.0,
                    factor: 0.0,
                },
            })
            .collect()
    }

    fn snapshot(index: u64, flying: bool, failed: u64) -> Snapshot {
        let now = Instant::now();
        Snapshot {
            tick: Tick {
                index,
                deadline: now,
                lateness: Duration::from_micros(index),
                time_us: index * 5_000,
                fresh: true,
                by_pose: false,
            },
            flying,
            error: None,
            reference: None,
            failed,
            px4: None,
            built: now,
            last: false,
        }
    }

    #[test]
    fn results_are_matched_to_their_tick() {
        let mut g = Gather::new(2);
        g.begin();
        g.push(result(0, 7, 1.0));
        // A result of the next tick waits for its own snapshot.
        g.push(result(1, 8, 2.0));
        assert!(!g.settle(7));
        assert_eq!(g.missing(), 0b10);
        g.begin();
        g.push(result(0, 8, 3.0));
        assert!(g.settle(8));
        let t: Vec<f64> = g
            .commands(&robots(), &snapshot(8, true, 0))
            .iter()
            .map(|c| c.2)
            .collect();
        assert_eq!(t, [3.0, 2.0]);
    }

    #[test]
    fn a_late_result_is_still_the_newest_value() {
        let mut g = Gather::new(2);
        g.begin();
        g.push(result(0, 3, 1.0));
        g.push(result(1, 4, 2.0));
        assert!(!g.settle(4), "robot 0 answered tick 3 only");
        let s = snapshot(4, true, 0);
        assert_eq!(g.commands(&robots(), &s)[0].2, 1.0);
    }

    #[test]
    fn failed_or_not_flying_robots_get_zero() {
        let mut g = Gather::new(2);
        g.begin();
        g.push(result(0, 1, 1.0));
        g.push(result(1, 1, 2.0));
        assert!(g.settle(1));
        let mut t =
            |s: &Snapshot| -> Vec<f64> { g.commands(&robots(), s).iter().map(|c| c.2).collect() };
        assert_eq!(t(&snapshot(1, true, 0b01)), [0.0, 2.0]);
        assert_eq!(t(&snapshot(1, false, 0)), [0.0, 0.0]);
    }

    fn writer(result_wait: Duration) -> Writer {
        Writer {
            output: MotorOutput::HilActuatorControls,
            links: Vec::new(),
            robots: robots(),
            result_wait,
            metrics: Arc::new(Mutex::new(Metrics::default())),
            record: None,
            dds: None,
            shared: Arc::new(Shared::new(crate::options::Clock::Monotonic)),
        }
    }

    #[tokio::test(flavor = "current_thread")]
    async fn the_last_answer_ends_the_wait_long_before_the_deadline() {
        let w = writer(Duration::from_secs(5));
        let answers = Answers::new(2);
        let (tx, mut rx) = mpsc::channel(8);
        let mut g = Gather::new(2);
        g.begin();
        let answer = async {
            for k in 0..2 {
                tokio::task::yield_now().await;
                tx.send(result(k, 3, 1.0 + k as f64)).await.unwrap();
                answers.answered(3);
            }
        };
        let started = Instant::now();
        tokio::join!(w.wait_for_results(&mut g, &mut rx, &answers, 3), answer);
        assert!(
            started.elapsed() < Duration::from_secs(1),
            "woken by the answers"
        );
        assert_eq!(g.missing(), 0);
        assert_eq!(g.commands(&robots(), &snapshot(3, true, 0))[1].2, 2.0);
        assert!(lock(&w.metrics).late_results.is_empty());
    }

    #[tokio::test(flavor = "current_thread")]
    async fn a_robot_that_does_not_answer_is_counted_late_at_the_deadline() {
        let w = writer(Duration::from_millis(30));
        let answers = Answers::new(2);
        let (tx, mut rx) = mpsc::channel(8);
        let mut g = Gather::new(2);
        g.begin();
        tx.send(result(0, 9, 4.0)).await.unwrap();
        answers.answered(9);
        let started = Instant::now();
        w.wait_for_results(&mut g, &mut rx, &answers, 9).await;
        assert!(
            started.elapsed() >= Duration::from_millis(30),
            "waited the deadline"
        );
        assert_eq!(g.missing(), 0b10);
        assert_eq!(g.commands(&robots(), &snapshot(9, true, 0))[0].2, 4.0);
        let m = lock(&w.metrics);
        assert_eq!(m.late_results.get(&2), Some(&1), "robot id 2 late once");
        assert_eq!(m.late_results.get(&1), None);
    }

    #[test]
    fn telemetry_every_100_ms_of_flight_with_the_worst_lateness() {
        let mut g = Gather::new(2);
        let r = robots();
        let mut due = Vec::new();
        for k in 0..50u64 {
            let s = snapshot(k, true, 0);
            g.commands(&r, &s);
            if !g.telemetry(&r, &s).is_empty() {
                due.push(k);
            }
        }
        // Tick time 5 ms: at 0, 100, 200 ms.
        assert_eq!(due, [0, 20, 40]);
        let s = snapshot(60, false, 0);
        assert!(g.telemetry(&r, &s).is_empty(), "none on the ground");
    }
}
