//! The decision core on a fake clock: instants are `t0 + ms`, every input is handed in by the
//! test, and the outputs are inspected as values.

use super::*;
use link::PoseSample;
use nalgebra::{UnitQuaternion, Vector3};
use team::FailsafeConfig;

pub(super) const PX4_LINK: usize = 0;
const GCS_LINK: usize = 1;
/// Tick period of the bench [ms].
pub(super) const TICK_MS: u64 = 5;
const ARM: u16 = link::MAV_CMD_COMPONENT_ARM_DISARM;
const SET_MODE: u16 = link::MAV_CMD_DO_SET_MODE;

pub(super) fn px4() -> Endpoint {
    Endpoint::new(1, 1)
}

fn gcs() -> Endpoint {
    Endpoint::new(255, 190)
}

fn hs_options() -> HandshakeOptions {
    HandshakeOptions {
        warmup: Duration::from_millis(100),
        step_timeout: Duration::from_millis(200),
        attempts: 3,
    }
}

/// A core hosting robots 1 and 2 (both in quadrant 1) of a team of 1, 2, 3.
pub(super) struct Bench {
    pub(super) core: Core,
    metrics: Arc<Mutex<Metrics>>,
    t0: Instant,
    pub(super) now_ms: u64,
    tick: u64,
    /// Height of the simulated pose; `follow` makes it track the snapshot reference.
    pub(super) z: f64,
    pub(super) follow: bool,
    px4_alive: bool,
    px4_armed: bool,
    /// PX4's IMU stream arrives with every tick (the bench's PX4 has only heartbeats
    /// otherwise).
    imu_alive: bool,
    gcs_alive: bool,
    /// Every output so far.
    pub(super) log: Vec<Output>,
    /// A tick's `time_us` is this + the fake time (the lockstep clock's PX4 stamps).
    pub(super) tick_epoch_us: u64,
}

impl Bench {
    pub(super) fn new() -> Self {
        Self::with_clock(Clock::Monotonic)
    }

    /// A bench whose core and freshness judge by `clock`.
    pub(super) fn with_clock(clock: Clock) -> Self {
        let t0 = Instant::now();
        let metrics = Arc::new(Mutex::new(Metrics::default()));
        let core = Core::new(
            CoreConfig {
                clock,
                metrics: metrics.clone(),
                team_ids: vec![1, 2, 3],
                hosted_ids: vec![1, 2],
                quadrants: vec![(1, 0), (2, 0), (3, 1)],
                estimator: Estimator::new(30.0, TICK_MS as f64 * 1e-3, 9.81),
                freshness: Freshness {
                    clock,
                    max_age: Duration::from_millis(100),
                },
                failsafe: Failsafe::new(FailsafeConfig::default()),
                handshake: hs_options(),
                stats_interval: Duration::from_secs(3600),
                stop_descent_max: Duration::from_secs(30),
            },
            t0,
        );
        Self {
            core,
            metrics,
            t0,
            now_ms: 0,
            tick: 0,
            z: 2.0,
            follow: false,
            px4_alive: true,
            px4_armed: false,
            imu_alive: false,
            gcs_alive: true,
            log: Vec::new(),
            tick_epoch_us: 0,
        }
    }

    pub(super) fn now(&self) -> Instant {
        self.t0 + Duration::from_millis(self.now_ms)
    }

    pub(super) fn input(&mut self, input: Input<'_>) -> Vec<Output> {
        let out = self.core.handle(input, self.now());
        self.log.extend(out.iter().cloned());
        out
    }

    fn tick(&mut self) -> Vec<Output> {
        let now = self.now();
        let mut latest = Latest::default();
        let time_us = self.tick_epoch_us + self.now_ms * 1000;
        latest.put_mocap(
            PoseSample {
                time_us,
                position: Vector3::new(0.0, 0.0, self.z),
                velocity: Some(Vector3::zeros()),
                attitude: UnitQuaternion::identity(),
                body_rates: Some(Vector3::zeros()),
            },
            now,
        );
        if self.imu_alive {
            latest.imu = Some(crate::state::Stamped {
                sample: link::ImuSample {
                    time_us,
                    specific_force_body: Vector3::new(0.0, 0.0, 9.81),
                    gyro_body: Vector3::zeros(),
                },
                received: now,
            });
        }
        self.tick_on(&latest)
    }

    /// One tick on `latest` as the receive tasks left it (the Bench's own tick stores a
    /// fresh, gate-free pose and IMU sample instead).
    pub(super) fn tick_on(&mut self, latest: &Latest) -> Vec<Output> {
        let now = self.now();
        let tick = Tick {
            index: self.tick,
            deadline: now,
            lateness: Duration::ZERO,
            time_us: self.tick_epoch_us + self.now_ms * 1000,
            fresh: true,
            by_pose: false,
        };
        self.tick += 1;
        let out = self.input(Input::Tick { tick, latest });
        if self.follow {
            for o in &out {
                if let Output::Snapshot(s) = o
                    && let Some(r) = s.reference
                {
                    self.z = r.position.z.max(0.0);
                }
            }
        }
        out
    }

    pub(super) fn px4_heartbeat(&mut self) -> Vec<Output> {
        let armed = self.px4_armed;
        self.px4_report(armed)
    }

    /// A PX4 heartbeat saying `armed`, genuine or forged (the core cannot tell).
    fn px4_report(&mut self, armed: bool) -> Vec<Output> {
        let hb = Heartbeat {
            system: 1,
            component: 1,
            autopilot: link::MAV_AUTOPILOT_PX4,
            mav_type: 2,
            base_mode: 0,
            custom_mode: 0,
            system_status: 4,
            armed,
        };
        self.input(Input::Px4Heartbeat { link: PX4_LINK, hb })
    }

    fn ack(&mut self, command: u16, result: CommandResult) -> Vec<Output> {
        self.input(Input::Ack(Addressed {
            from: px4(),
            target: Endpoint::new(1, 191),
            body: CommandAck { command, result },
        }))
    }

    fn command(&mut self, body: Command) -> Vec<Output> {
        self.input(Input::Command {
            link: GCS_LINK,
            cmd: Addressed {
                from: gcs(),
                target: Endpoint::new(1, 191),
                body,
            },
        })
    }

    /// Advance the fake clock by `ms`: a tick every 5 ms, housekeeping every 20 ms,
    /// heartbeats of PX4 and the ground station every 500 ms while they are alive.
    pub(super) fn run(&mut self, ms: u64) -> Vec<Output> {
        let mut out = Vec::new();
        let end = self.now_ms + ms;
        while self.now_ms < end && !self.core.finished() {
            self.now_ms += TICK_MS;
            if self.now_ms.is_multiple_of(500) {
                if self.px4_alive {
                    out.extend(self.px4_heartbeat());
                }
                if self.gcs_alive {
                    out.extend(self.input(Input::GcsHeartbeat { system: 255 }));
                }
            }
            out.extend(self.tick());
            if self.now_ms.is_multiple_of(20) {
                out.extend(self.input(Input::Housekeeping));
            }
        }
        out
    }

    /// Heartbeats and a pose, then ARM from the ground station; through the warm-up
    /// until DO_SET_MODE goes out.
    fn start_arming(&mut self) {
        self.px4_heartbeat();
        self.input(Input::GcsHeartbeat { system: 255 });
        self.run(20);
        let out = self.command(Command::Arm(true));
        assert!(acks(&out).is_empty(), "{out:?}");
        let out = self.run(120);
        assert_eq!(px4_commands(&out), [Command::SetOffboard], "{out:?}");
    }

    /// Armed and flying.
    pub(super) fn fly(&mut self) {
        self.start_arming();
        let out = self.ack(SET_MODE, CommandResult::Accepted);
        assert_eq!(px4_commands(&out), [Command::Arm(true)]);
        let out = self.ack(ARM, CommandResult::Accepted);
        assert_eq!(acks(&out), [(ARM, CommandResult::Accepted)]);
        assert!(self.core.flying());
        self.px4_armed = true;
    }

    fn metrics(&self) -> std::sync::MutexGuard<'_, Metrics> {
        lock(&self.metrics)
    }

    pub(super) fn events(&self) -> Vec<(Rule, crate::failsafe::Action)> {
        self.core
            .failsafe_events()
            .iter()
            .map(|e| (e.rule, e.action))
            .collect()
    }
}

fn px4_commands(out: &[Output]) -> Vec<Command> {
    out.iter()
        .filter_map(|o| match o {
            Output::Px4Command { link, to, command } => {
                assert_eq!((*link, *to), (PX4_LINK, px4()));
                Some(*command)
            }
            _ => None,
        })
        .collect()
}

fn acks(out: &[Output]) -> Vec<(u16, CommandResult)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Ack {
                link,
                to,
                command,
                result,
            } => {
                assert_eq!((*link, *to), (GCS_LINK, gcs()));
                Some((*command, *result))
            }
            _ => None,
        })
        .collect()
}

fn alerts(out: &[Output]) -> Vec<String> {
    out.iter()
        .filter_map(|o| match o {
            Output::Alert { text, .. } => Some(text.clone()),
            _ => None,
        })
        .collect()
}

fn snapshots(out: &[Output]) -> Vec<Snapshot> {
    out.iter()
        .filter_map(|o| match o {
            Output::Snapshot(s) => Some(**s),
            _ => None,
        })
        .collect()
}

#[test]
fn arm_waits_for_the_warmup_then_sets_offboard_and_arms() {
    let mut b = Bench::new();
    b.start_arming();
    // DO_SET_MODE went out once the motor stream had run 100 ms, not before.
    let sent_at = b.now_ms;
    assert!((100..=160).contains(&sent_at), "{sent_at}");
    b.ack(SET_MODE, CommandResult::Accepted);
    let out = b.ack(ARM, CommandResult::Accepted);
    assert_eq!(acks(&out), [(ARM, CommandResult::Accepted)]);
    let s = snapshots(&b.run(5));
    assert!(s[0].flying && s[0].error.is_some());
    assert_eq!(b.metrics().handshakes_completed, 1);
}

#[test]
fn an_idle_core_gives_px4_no_offboard_signal() {
    let mut b = Bench::new();
    b.px4_heartbeat();
    let idle = snapshots(&b.run(200));
    assert!(!idle.is_empty() && idle.iter().all(|s| s.px4.is_none()));
    b.command(Command::Arm(true));
    let arming = snapshots(&b.run(20));
    assert!(arming.iter().all(|s| s.px4 == Some((PX4_LINK, px4()))));
    let mut b = Bench::new();
    b.fly();
    b.run(50);
    b.command(Command::ForceDisarm);
    let after = snapshots(&b.run(10));
    assert!(
        after.iter().all(|s| !s.flying && s.px4.is_some()),
        "zeros until PX4 takes the disarm"
    );
    b.ack(ARM, CommandResult::Accepted);
    let idle = snapshots(&b.run(50));
    assert!(idle.iter().all(|s| s.px4.is_none()), "{idle:?}");
}

#[test]
fn an_unanswered_step_is_retried_then_the_arm_fails() {
    let mut b = Bench::new();
    b.start_arming();
    // No ACK: a retry every step_timeout (200 ms), 3 attempts, then FAILED.
    let out = b.run(200);
    assert_eq!(px4_commands(&out), [Command::SetOffboard]);
    let out = b.run(200);
    assert_eq!(px4_commands(&out), [Command::SetOffboard]);
    assert!(acks(&out).is_empty());
    let out = b.run(200);
    assert!(px4_commands(&out).is_empty());
    assert_eq!(acks(&out), [(ARM, CommandResult::Failed)]);
    assert!(!b.core.flying());
    assert_eq!(b.metrics().handshakes_failed, 1);
}

#[test]
fn a_second_arm_during_the_handshake_is_in_progress() {
    let mut b = Bench::new();
    b.start_arming();
    let out = b.command(Command::Arm(true));
    assert_eq!(acks(&out), [(ARM, CommandResult::InProgress)]);
}

#[test]
fn px4_in_progress_restarts_the_attempt_timeout() {
    let mut b = Bench::new();
    b.start_arming();
    b.ack(SET_MODE, CommandResult::Accepted);
    b.run(150);
    // IN_PROGRESS 150 ms into the ARM attempt: no retry until 200 ms after it.
    assert!(px4_commands(&b.ack(ARM, CommandResult::InProgress)).is_empty());
    assert!(px4_commands(&b.run(190)).is_empty());
    assert_eq!(px4_commands(&b.run(20)), [Command::Arm(true)]);
    let out = b.ack(ARM, CommandResult::Accepted);
    assert_eq!(acks(&out), [(ARM, CommandResult::Accepted)]);
}

#[test]
fn a_refusal_is_retried_after_a_quarter_of_the_step_timeout() {
    let mut b = Bench::new();
    b.start_arming();
    assert!(px4_commands(&b.ack(SET_MODE, CommandResult::TemporarilyRejected)).is_empty());
    assert!(px4_commands(&b.run(40)).is_empty());
    assert_eq!(px4_commands(&b.run(20)), [Command::SetOffboard]);
    // The last attempt refused: the arm fails at once.
    b.ack(SET_MODE, CommandResult::Denied);
    b.run(60);
    let out = b.ack(SET_MODE, CommandResult::Denied);
    assert_eq!(acks(&out), [(ARM, CommandResult::Failed)]);
}

#[test]
fn px4_lost_mid_handshake_fails_the_arm() {
    let mut b = Bench::new();
    // Attempts long enough (3 x 1 s) for the heartbeat loss to come first.
    b.core.c.handshake.step_timeout = Duration::from_secs(1);
    b.start_arming();
    b.ack(SET_MODE, CommandResult::Accepted);
    b.px4_alive = false;
    let out = b.run(2000);
    // PX4's last heartbeat was at 0 ms; px4_timeout 1.5 s.
    assert!(
        acks(&out).contains(&(ARM, CommandResult::Failed)),
        "{out:?}"
    );
    assert_eq!(b.metrics().px4_heartbeat_losses, 1);
    assert_eq!(
        b.events(),
        [(Rule::Px4Heartbeat, crate::failsafe::Action::Cut)]
    );
    // Refused while PX4 is silent.
    let out = b.command(Command::Arm(true));
    assert_eq!(acks(&out), [(ARM, CommandResult::Failed)]);
}

#[test]
fn ground_station_silence_in_flight_starts_the_descent() {
    let mut b = Bench::new();
    b.fly();
    b.follow = true;
    b.gcs_alive = false;
    // Last ground-station heartbeat at 0 ms; gcs_timeout 5 s; gcs_action descend.
    b.run(4800);
    assert!(b.events().is_empty(), "{:?}", b.events());
    let out = b.run(400);
    assert_eq!(b.metrics().gcs_losses, 1);
    assert_eq!(
        b.events(),
        [(Rule::GcsLink, crate::failsafe::Action::Descend)]
    );
    assert!(
        alerts(&out)
            .iter()
            .any(|t| t.contains("controlled descent"))
    );
    // The reference sinks at 0.4 m/s.
    let z0 = b.z;
    b.run(1000);
    assert!((z0 - b.z - 0.4).abs() < 0.01, "{z0} -> {}", b.z);
}

#[test]
fn every_robot_of_a_quadrant_failed_cuts_and_disarms() {
    let mut b = Bench::new();
    b.fly();
    let inject = |instance| Command::InjectFailure {
        instance,
        off: true,
    };
    let out = b.command(inject(1));
    assert_eq!(
        acks(&out),
        [(link::MAV_CMD_INJECT_FAILURE, CommandResult::Accepted)]
    );
    assert!(out.iter().any(|o| matches!(
        o,
        Output::Robot {
            robot: 0,
            cmd: RobotCmd::SetFailed(true)
        }
    )));
    b.run(10);
    assert!(b.core.flying());
    let out = b.command(inject(2));
    assert_eq!(alerts(&out), ["every robot of quadrant 1 has failed"]);
    let out = b.run(5);
    assert!(!b.core.flying());
    assert_eq!(px4_commands(&out), [Command::ForceDisarm]);
    assert_eq!(
        b.events(),
        [(Rule::QuadrantFailed, crate::failsafe::Action::Cut)]
    );
    assert!(snapshots(&out).iter().all(|s| !s.flying));
}

#[test]
fn an_unacknowledged_disarm_is_retried_then_given_up() {
    let mut b = Bench::new();
    b.fly();
    let out = b.command(Command::ForceDisarm);
    assert_eq!(acks(&out), [(ARM, CommandResult::Accepted)]);
    assert_eq!(px4_commands(&out), [Command::ForceDisarm]);
    assert_eq!(
        alerts(&out),
        [
            "forced disarm in the air: motors off",
            "disarmed: motors off"
        ]
    );
    assert_eq!(px4_commands(&b.run(200)), [Command::ForceDisarm]);
    assert_eq!(px4_commands(&b.run(200)), [Command::ForceDisarm]);
    let out = b.run(200);
    assert!(px4_commands(&out).is_empty());
    assert!(out.iter().any(|o| matches!(o, Output::Status { text, .. }
        if text == "PX4 did not acknowledge the disarm")));
    assert!(px4_commands(&b.run(1000)).is_empty());
}

#[test]
fn an_acknowledged_disarm_is_not_retried() {
    let mut b = Bench::new();
    b.fly();
    b.command(Command::ForceDisarm);
    b.ack(ARM, CommandResult::Accepted);
    assert!(px4_commands(&b.run(1000)).is_empty());
}

#[test]
fn a_stop_request_in_flight_lands_then_stops() {
    let mut b = Bench::new();
    b.fly();
    b.follow = true;
    b.run(100);
    let out = b.input(Input::Stop(StopRequest::Land));
    assert!(!b.core.finished());
    assert!(alerts(&out)[0].starts_with("stop requested: controlled descent"));
    // 2 m at 0.4 m/s: down in about 5 s, landed 0.3 s later; the motors run meanwhile.
    b.stop_at_touchdown();
}

impl Bench {
    fn stop_at_touchdown(&mut self) {
        let start = self.now_ms;
        let out = self.run(8000);
        assert!(self.core.finished());
        let s = snapshots(&out);
        let flying = s.iter().filter(|s| s.flying).count() as u64;
        let took = flying * TICK_MS;
        assert!((5000..=5800).contains(&took), "flew {took} ms of descent");
        assert!(s.last().unwrap().last && !s.last().unwrap().flying);
        let z: Vec<f64> = s
            .iter()
            .filter(|s| s.flying)
            .filter_map(|s| s.reference.map(|r| r.position.z))
            .collect();
        assert!(
            z.windows(2).all(|w| w[1] <= w[0] + 1e-12),
            "the reference only sinks"
        );
        assert_eq!(
            self.events(),
            [
                (Rule::StopSignal, crate::failsafe::Action::Descend),
                (Rule::StopSignal, crate::failsafe::Action::Landed)
            ]
        );
        assert!(self.now_ms - start < 6000);
        let out = self.core.finish();
        assert_eq!(px4_commands(&out), [Command::ForceDisarm]);
    }
}

#[test]
fn a_second_stop_request_cuts_at_once() {
    let mut b = Bench::new();
    b.fly();
    b.follow = true;
    b.input(Input::Stop(StopRequest::Land));
    b.run(1000);
    assert!(b.core.flying() && b.z < 1.7);
    let out = b.input(Input::Stop(StopRequest::Land));
    assert!(b.core.finished());
    let s = snapshots(&out);
    assert_eq!(s.len(), 1);
    assert!(s[0].last && !s[0].flying);
}

#[test]
fn a_descent_not_down_by_the_maximum_is_cut() {
    let mut b = Bench::new();
    b.core.c.stop_descent_max = Duration::from_secs(2);
    b.fly();
    // The pose stays at 2 m (a team that does not sink): cut 2 s after the request.
    b.input(Input::Stop(StopRequest::Land));
    b.run(1990);
    assert!(b.core.flying());
    b.run(40);
    assert!(b.core.finished());
    assert_eq!(
        b.events(),
        [
            (Rule::StopSignal, crate::failsafe::Action::Descend),
            (Rule::StopSignal, crate::failsafe::Action::Cut)
        ]
    );
}

#[test]
fn a_stop_request_on_the_ground_stops_at_once() {
    let mut b = Bench::new();
    b.px4_heartbeat();
    b.run(50);
    let out = b.input(Input::Stop(StopRequest::Land));
    assert!(b.core.finished());
    assert!(snapshots(&out)[0].last);
    assert!(b.events().is_empty());
    // Nothing more is decided.
    assert!(b.input(Input::Housekeeping).is_empty());
}

#[test]
fn a_stop_request_mid_handshake_fails_the_arm_and_stops() {
    let mut b = Bench::new();
    b.start_arming();
    let out = b.input(Input::Stop(StopRequest::Land));
    assert_eq!(acks(&out), [(ARM, CommandResult::Failed)]);
    assert!(b.core.finished());
}

fn info_lines(out: &[Output], prefix: &str) -> Vec<String> {
    out.iter()
        .filter_map(|o| match o {
            Output::Log {
                level: Level::Info,
                text,
            } if text.starts_with(prefix) => Some(text.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_flood_of_valid_commands_is_answered_but_logged_once_a_second() {
    let mut b = Bench::new();
    b.px4_heartbeat();
    b.run(20);
    // 60 000 valid commands and 60 000 references in 3 s, one of each every 50 us.
    let (mut acked, mut out) = (0, Vec::new());
    for k in 0..60_000u64 {
        let now = b.t0 + Duration::from_millis(20) + Duration::from_micros(50 * k);
        let o = b.core.handle(
            Input::Command {
                link: GCS_LINK,
                cmd: Addressed {
                    from: gcs(),
                    target: Endpoint::new(1, 191),
                    body: Command::Other(31011),
                },
            },
            now,
        );
        acked += acks(&o).len();
        out.extend(o);
        out.extend(b.core.handle(
            Input::Reference(Addressed {
                from: gcs(),
                target: Endpoint::new(1, 191),
                body: ReferenceCmd {
                    position: nalgebra::Vector3::new(0.0, 0.0, 1.0),
                    yaw: None,
                },
            }),
            now,
        ));
    }
    assert_eq!(acked, 60_000, "every command is answered");
    assert_eq!(b.metrics().commands, 60_000, "and counted");
    let commands = info_lines(&out, "command ");
    let references = info_lines(&out, "reference from");
    // At 0, 1, 2 s (and the last 50 us short of 3 s is not due): three lines per cause.
    assert_eq!(commands.len(), 3, "{commands:?}");
    assert_eq!(references.len(), 3, "{references:?}");
    assert!(
        commands[1].ends_with("(+19999 suppressed)"),
        "{}",
        commands[1]
    );
    assert!(
        references[2].ends_with("(+19999 suppressed)"),
        "{}",
        references[2]
    );
    // Another cause has its own limit: the first LatchU0 is logged at once.
    let out = b.command(Command::LatchU0);
    assert_eq!(info_lines(&out, "command LatchU0").len(), 1, "{out:?}");
}

#[test]
fn a_failing_record_is_announced_and_counted_and_the_flight_goes_on() {
    let mut b = Bench::new();
    b.fly();
    let out = b.input(Input::RecorderFault(crate::recorder_fault::RecorderFault {
        what: "tlog",
        path: "/dev/full".into(),
        first_error: Some("write: No space left on device (os error 28)".into()),
        errors: 3,
        dropped: 0,
    }));
    let status: Vec<_> = out
        .iter()
        .filter_map(|o| match o {
            Output::Status {
                severity: Severity::Error,
                text,
            } => Some(text.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(
        status,
        [
            "tlog /dev/full: 3 write errors (write: No space left on device (os error 28)), 0 records dropped: the record is incomplete"
        ]
    );
    assert!(out.iter().any(
        |o| matches!(o, Output::Log { level: Level::Error, text } if text.ends_with("the flight goes on"))
    ));
    assert_eq!(b.metrics().recorder_faults, 1);
    assert!(b.core.flying());
    assert!(snapshots(&b.run(20)).iter().all(|s| s.flying));
}

fn statuses(out: &[Output]) -> Vec<String> {
    out.iter()
        .filter_map(|o| match o {
            Output::Status { text, .. } => Some(text.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_disarm_in_the_air_is_refused_unless_forced() {
    let mut b = Bench::new();
    b.fly();
    b.run(50);
    let out = b.command(Command::Arm(false));
    assert_eq!(acks(&out), [(ARM, CommandResult::Denied)]);
    assert!(px4_commands(&out).is_empty(), "PX4 stays armed");
    assert_eq!(
        statuses(&out),
        [
            "disarm refused: airborne at z 2.00 m; land first (MAV_CMD_NAV_LAND) or force it (param2 21196)"
        ]
    );
    assert!(b.core.flying());
    assert!(snapshots(&b.run(20)).iter().all(|s| s.flying));
    assert_eq!(b.metrics().disarms_refused, 1);
    let out = b.command(Command::ForceDisarm);
    assert_eq!(acks(&out), [(ARM, CommandResult::Accepted)]);
    assert_eq!(px4_commands(&out), [Command::ForceDisarm]);
    assert!(!b.core.flying());
}

#[test]
fn a_disarm_on_the_floor_is_accepted() {
    let mut b = Bench::new();
    b.z = 0.02; // within land_height (0.05 m) of the floor
    b.fly();
    b.run(50);
    let out = b.command(Command::Arm(false));
    assert_eq!(acks(&out), [(ARM, CommandResult::Accepted)]);
    assert_eq!(alerts(&out), ["disarmed: motors off"], "not a forced one");
    assert!(!b.core.flying());
}

#[test]
fn land_descends_at_the_rate_to_touchdown_then_disarms() {
    let mut b = Bench::new();
    let out = b.command(Command::Land);
    assert_eq!(
        acks(&out),
        [(link::MAV_CMD_NAV_LAND, CommandResult::Denied)]
    );
    b.fly();
    b.follow = true;
    b.run(100);
    let out = b.command(Command::Land);
    assert_eq!(
        acks(&out),
        [(link::MAV_CMD_NAV_LAND, CommandResult::Accepted)]
    );
    assert_eq!(
        statuses(&out),
        ["landing: descent at 0.40 m/s to z 0.00 m, then disarm"]
    );
    let out = b.run(1000);
    assert!(
        alerts(&out).is_empty(),
        "a landing is not an alarm: {out:?}"
    );
    let critical_heartbeat = out.iter().any(|o| match o {
        Output::Heartbeat {
            onboard, vehicle, ..
        } => [onboard, vehicle].into_iter().any(|m| {
            matches!(**m, link::mav::MavMessage::HEARTBEAT(ref h)
            if h.system_status == link::mav::MavState::MAV_STATE_CRITICAL)
        }),
        _ => false,
    });
    assert!(!critical_heartbeat, "nor a critical state");
    let z: Vec<f64> = snapshots(&out)
        .iter()
        .filter_map(|s| s.reference.map(|r| r.position.z))
        .collect();
    // 0.4 m/s: 0.4 m lower after a second (one tick of slack).
    let sunk = z[0] - z.last().unwrap();
    assert!((sunk - 0.4).abs() < 0.005, "sank {sunk} m in 1 s");
    let out = b.run(5000);
    assert!(!b.core.flying(), "landed");
    assert!(!b.core.finished(), "the daemon runs on after a landing");
    // Then disarmed (retried, as the bench's PX4 does not acknowledge).
    let sent = px4_commands(&out);
    assert!(
        !sent.is_empty() && sent.iter().all(|c| *c == Command::ForceDisarm),
        "{sent:?}"
    );
    assert_eq!(
        b.events(),
        [
            (Rule::Land, crate::failsafe::Action::Descend),
            (Rule::Land, crate::failsafe::Action::Landed)
        ]
    );
    assert!(
        statuses(&out)
            .iter()
            .any(|t| t.starts_with("landing: landed at z"))
    );
}

#[test]
fn take_off_climbs_at_the_rate_and_holds_the_height() {
    let mut b = Bench::new();
    let takeoff = |mm| Command::Takeoff {
        height_mm: Some(mm),
    };
    let tk = link::MAV_CMD_NAV_TAKEOFF;
    let out = b.command(takeoff(1500));
    assert_eq!(acks(&out), [(tk, CommandResult::Denied)], "not armed");
    assert_eq!(statuses(&out), ["take-off refused: arm first"]);
    b.z = 0.0; // on the floor: the first pose is the reference
    b.fly();
    b.follow = true;
    b.run(100);
    let out = b.command(takeoff(1500));
    assert_eq!(acks(&out), [(tk, CommandResult::Accepted)]);
    let z = |out: &[Output]| -> Vec<f64> {
        snapshots(out)
            .iter()
            .filter_map(|s| s.reference.map(|r| r.position.z))
            .collect()
    };
    let first = z(&b.run(1000));
    assert!(
        (first.last().unwrap() - 0.4).abs() < 0.005,
        "{:?}",
        first.last()
    );
    assert!(first.windows(2).all(|w| w[1] >= w[0]), "only climbs");
    let out = b.run(3000);
    assert!(statuses(&out).contains(&"take-off: at z 1.50 m".to_string()));
    let held = z(&b.run(500));
    assert!(held.iter().all(|&h| (h - 1.5).abs() < 1e-9), "holds 1.5 m");
    // During a landing a take-off is refused.
    b.command(Command::Land);
    b.run(20);
    let out = b.command(takeoff(1000));
    assert_eq!(acks(&out), [(tk, CommandResult::Denied)]);
}

#[test]
fn a_burst_of_disarmed_heartbeats_between_px4s_own_does_not_stop_the_flight() {
    let mut b = Bench::new();
    b.fly();
    // 20 Hz of "disarmed" for 5 s (as PX4's identity: the core cannot tell), while PX4's
    // own heartbeats go on saying "armed".
    for _ in 0..100 {
        b.px4_report(false);
        b.run(50);
    }
    assert!(b.core.flying(), "{:?}", b.events());
    assert!(b.metrics().disarms_held >= 90);
    // PX4's own disarm: believed once it has said so for DISARM_CONFIRM.
    b.px4_armed = false;
    b.run(2000);
    assert!(b.core.flying());
    b.run(1500);
    assert!(!b.core.flying());
}

#[test]
fn px4_is_alive_while_any_of_its_streams_is() {
    let mut b = Bench::new();
    b.imu_alive = true;
    b.fly();
    b.follow = true;
    // The heartbeats are lost (a flood), its IMU stream goes on: no heartbeat rule.
    b.px4_alive = false;
    b.run(5000);
    assert_eq!(b.metrics().px4_heartbeat_losses, 0);
    assert!(b.core.flying());
    // Every stream silent: the rule fires after px4_timeout (1.5 s).
    b.imu_alive = false;
    b.run(1400);
    assert!(b.core.flying());
    b.run(200);
    assert_eq!(b.metrics().px4_heartbeat_losses, 1);
    assert!(!b.core.flying());
}

#[test]
fn peer_moves_are_alerted_at_most_once_per_interval_per_link() {
    let mut b = Bench::new();
    let to: std::net::SocketAddr = "127.0.0.1:9".parse().unwrap();
    let mut sent = 0;
    for k in 0..40u64 {
        let out = b.input(Input::PeerMoved {
            link: GCS_LINK,
            to,
            moves: k + 1,
        });
        sent += alerts(&out).len();
        b.run(500);
    }
    // 20 s of moves twice a second: one alert per 10 s.
    assert_eq!(sent, 2);
    let out = b.input(Input::PeerMoved {
        link: PX4_LINK,
        to,
        moves: 1,
    });
    assert_eq!(alerts(&out).len(), 1, "another link, another cause");
}

/// The PX4 modes (main, sub) and armed flags of the vehicle heartbeats in `out`; each one
/// goes to every link but PX4's, where the onboard-controller heartbeat goes (to every
/// link while PX4 is unheard).
fn vehicle_modes(out: &[Output]) -> Vec<((u8, u8), bool)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Heartbeat {
                px4_link,
                onboard,
                vehicle,
            } => {
                assert!(px4_link.is_none_or(|l| l == PX4_LINK), "{px4_link:?}");
                let link::mav::MavMessage::HEARTBEAT(ref o) = **onboard else {
                    panic!("{onboard:?}")
                };
                assert_eq!(o.mavtype, link::mav::MavType::MAV_TYPE_ONBOARD_CONTROLLER);
                let link::mav::MavMessage::HEARTBEAT(ref v) = **vehicle else {
                    panic!("{vehicle:?}")
                };
                assert_eq!(v.autopilot, link::mav::MavAutopilot::MAV_AUTOPILOT_PX4);
                let mode = ((v.custom_mode >> 16) as u8, (v.custom_mode >> 24) as u8);
                let armed = v
                    .base_mode
                    .contains(link::mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                Some((mode, armed))
            }
            _ => None,
        })
        .collect()
}

const OFFBOARD: (u8, u8) = (link::PX4_MAIN_MODE_OFFBOARD, 0);
const HOLD: (u8, u8) = (link::PX4_MAIN_MODE_AUTO, link::PX4_SUB_MODE_AUTO_LOITER);
const LAND: (u8, u8) = (link::PX4_MAIN_MODE_AUTO, link::PX4_SUB_MODE_AUTO_LAND);
const TAKEOFF: (u8, u8) = (link::PX4_MAIN_MODE_AUTO, link::PX4_SUB_MODE_AUTO_TAKEOFF);

fn set_mode((main, sub): (u8, u8)) -> Command {
    Command::SetMode { main, sub }
}

#[test]
fn px4_modes_hold_offboard_and_land_as_a_ground_station_sends_them() {
    let mut b = Bench::new();
    let idle = vehicle_modes(&b.run(1100));
    assert!(
        !idle.is_empty() && idle.iter().all(|m| *m == (HOLD, false)),
        "idle: HOLD"
    );
    let out = b.command(Command::SetOffboard);
    assert_eq!(acks(&out), [(SET_MODE, CommandResult::TemporarilyRejected)]);
    let out = b.command(set_mode(TAKEOFF));
    assert_eq!(acks(&out), [(SET_MODE, CommandResult::Denied)], "arm first");
    b.fly();
    b.follow = true;
    assert_eq!(vehicle_modes(&b.run(1000)), [(OFFBOARD, true)]);

    // HOLD: the team holds where it is; references are ignored until OFFBOARD.
    let out = b.command(set_mode(HOLD));
    assert_eq!(acks(&out), [(SET_MODE, CommandResult::Accepted)]);
    assert_eq!(
        statuses(&out),
        ["mode Hold: holding at (0.00, 0.00, 2.00) m"]
    );
    let away = |z| {
        Input::Reference(Addressed {
            from: gcs(),
            target: Endpoint::new(1, 191),
            body: ReferenceCmd {
                position: Vector3::new(0.0, 0.0, z),
                yaw: None,
            },
        })
    };
    b.input(away(3.0));
    let out = b.run(1000);
    assert_eq!(vehicle_modes(&out), [(HOLD, true)]);
    assert!(
        snapshots(&out)
            .iter()
            .all(|s| s.reference.is_some_and(|r| r.position.z == 2.0)),
        "held at 2 m"
    );
    let out = b.command(Command::SetOffboard);
    assert_eq!(acks(&out), [(SET_MODE, CommandResult::Accepted)]);
    b.input(away(2.5));
    let out = b.run(1000);
    assert_eq!(vehicle_modes(&out), [(OFFBOARD, true)]);
    assert!(
        snapshots(&out)
            .last()
            .unwrap()
            .reference
            .unwrap()
            .position
            .z
            == 2.5
    );

    // A mode the team controller does not fly.
    let rtl = (link::PX4_MAIN_MODE_AUTO, link::PX4_SUB_MODE_AUTO_RTL);
    let out = b.command(set_mode(rtl));
    assert_eq!(acks(&out), [(SET_MODE, CommandResult::Unsupported)]);
    assert!(statuses(&out)[0].starts_with("mode Return (4/5) refused"));

    // LAND: the landing of NAV_LAND, shown as Land, then HOLD on the ground, disarmed.
    let out = b.command(set_mode(LAND));
    assert_eq!(acks(&out), [(SET_MODE, CommandResult::Accepted)]);
    assert_eq!(vehicle_modes(&b.run(1000)), [(LAND, true)]);
    let out = b.command(set_mode(HOLD));
    assert_eq!(
        acks(&out),
        [(SET_MODE, CommandResult::TemporarilyRejected)],
        "the landing goes on"
    );
    let out = b.run(8000);
    assert!(!b.core.flying(), "landed");
    assert_eq!(vehicle_modes(&out).last(), Some(&(HOLD, false)));
}

#[test]
fn takeoff_by_mode_climbs_and_shows_takeoff() {
    let mut b = Bench::new();
    b.z = 0.0;
    b.fly();
    b.follow = true;
    let out = b.command(set_mode(TAKEOFF));
    assert_eq!(acks(&out), [(SET_MODE, CommandResult::Accepted)]);
    assert_eq!(vehicle_modes(&b.run(1000)), [(TAKEOFF, true)]);
    // The default 2 m at 0.4 m/s: 5 s, then Offboard at the height.
    let out = b.run(6000);
    assert_eq!(vehicle_modes(&out).last(), Some(&(OFFBOARD, true)));
    assert!((b.z - 2.0).abs() < 1e-9, "{}", b.z);
}
