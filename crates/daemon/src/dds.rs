//! The DDS backend of the daemon's PX4 side (PX4 v1.15 and later, docs/px4.md), behind the
//! same seam as MAVLink: PX4's vehicle_status, vehicle_control_mode and
//! vehicle_command_ack become the core's inputs (a PX4 heartbeat, an ACK), the core's
//! commands to PX4 go out as VehicleCommand, and the writer's motor message of each tick
//! becomes OffboardControlMode (`direct_actuator`) + ActuatorMotors.
//!
//! - [`MotorStream`] ([`px4dds::stream`]) is the pure rule of what the writer publishes
//!   per snapshot: the heartbeat only from the control loop, ActuatorMotors only while
//!   flying through PX4's open gate, NaN once after flight, then nothing;
//! - [`Px4Events`] turns PX4's samples into the core's events, believing a change for
//!   the worse (disarmed, out of offboard) only once it lasted [`DOWN_CONFIRM`];
//! - [`Px4DdsSide`] owns the participant ([`px4dds::transport::Px4Dds`]) and the
//!   receive task, which reads only the participant that answered the format check
//!   (PX4's agent) and drops and counts every other sample ([`DdsCounters`]).
//!
//! Nothing a DDS sample carries is acted on by itself: the motor gate of the writer and
//! the armed flag the core sees both go through [`Px4Events`], and no sample, however
//! malformed, ends the receive task.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use link::{Addressed, Command, CommandAck, CommandResult, Endpoint, Heartbeat};
use px4dds::offboard::{CMD_ARM_DISARM, CMD_DO_SET_MODE, MODE_FLAG_CUSTOM, PX4_MAIN_MODE_OFFBOARD};
pub(crate) use px4dds::stream::{MotorStream, Publish};
use px4dds::topics::Px4Topic;
use px4dds::transport::{CheckError, DdsConfig, Px4Dds};
use px4dds::wire::{self, Ack, ControlMode, Status};
use px4dds::{Release, format_check};
use tokio::sync::mpsc;

use team::thrust::ThrustCurve;

use crate::core::Input as CoreInput;
use crate::options::DdsOptions;
use crate::robot::Snapshot;
use crate::rx::{Event, RateLimited};

/// How often the receive task drains the readers when no sample woke it (the heartbeat
/// writer's match status is not a sample): well inside a 5 ms tick.
const POLL: Duration = Duration::from_millis(1);

/// How long PX4 has to answer the message-format check at start-up.
pub(crate) const FORMAT_TIMEOUT: Duration = Duration::from_secs(10);

/// MAVLink's SAFETY_ARMED and CUSTOM_MODE_ENABLED bits of `base_mode`.
const MAV_MODE_FLAG_SAFETY_ARMED: u8 = 128;
const MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: u8 = 1;

/// How long PX4's state must say "down" (disarmed; out of offboard or allocation on)
/// with no sample saying "up" in between before the daemon believes it. A forged sample,
/// or a burst of them, cannot outvote the real PX4: its own state samples keep saying
/// "up" (the shim every 100 ms; PX4 on every change and periodically), and each one
/// resets the wait. PX4's own disarm or mode change lasts and is believed after it. "Up"
/// is believed at once (the handshake waits for it).
pub(crate) const DOWN_CONFIRM: Duration = Duration::from_millis(500);

/// One flag of PX4's state as the daemon believes it ([`DOWN_CONFIRM`]).
#[derive(Debug, Clone, Copy, Default)]
struct Confirmed {
    believed: bool,
    last_up: Option<Instant>,
}

impl Confirmed {
    /// The flag to believe after a sample saying `up` at `now`, and whether a "down"
    /// was held back.
    fn judge(&mut self, up: bool, now: Instant) -> (bool, bool) {
        if up {
            self.believed = true;
            self.last_up = Some(now);
            return (true, false);
        }
        let recent = self
            .last_up
            .is_some_and(|t| now.saturating_duration_since(t) < DOWN_CONFIRM);
        if self.believed && recent {
            return (true, true);
        }
        self.believed = false;
        (false, false)
    }
}

/// PX4's state as vehicle_status and vehicle_control_mode last said, and as the daemon
/// believes it, as the core's inputs.
#[derive(Debug, Default)]
pub(crate) struct Px4Events {
    status: Option<Status>,
    mode: Option<ControlMode>,
    armed: Confirmed,
    gate: Confirmed,
    /// State samples whose "down" was held back ([`DOWN_CONFIRM`]).
    pub held: u64,
}

impl Px4Events {
    /// Offboard with control allocation off (as believed): ActuatorMotors may flow.
    pub fn gate_open(&self) -> bool {
        self.gate.believed
    }

    /// Judges the newest state (both topics heard): whether it is armed and offboard
    /// with allocation off, as believed.
    fn judge(&mut self, now: Instant) -> Option<(bool, bool)> {
        let (s, m) = (self.status?, self.mode?);
        let armed = s.arming_state == wire::ARMING_STATE_ARMED && m.armed;
        let gate = s.nav_state == wire::NAV_STATE_OFFBOARD && !m.allocation_enabled;
        let (armed, held_armed) = self.armed.judge(armed, now);
        let (gate, held_gate) = self.gate.judge(gate, now);
        self.held += u64::from(held_armed || held_gate);
        Some((armed, gate))
    }

    /// A PX4 heartbeat as the MAVLink path would have it (system `px4.system`, component
    /// 1): armed and main mode OFFBOARD as believed. `None` until both topics have been
    /// heard.
    fn heartbeat(&mut self, px4: Endpoint, now: Instant) -> Option<Heartbeat> {
        let (armed, offboard) = self.judge(now)?;
        Some(Heartbeat {
            system: px4.system,
            component: px4.component,
            autopilot: link::MAV_AUTOPILOT_PX4,
            mav_type: 2, // MAV_TYPE_QUADROTOR
            base_mode: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | if armed { MAV_MODE_FLAG_SAFETY_ARMED } else { 0 },
            custom_mode: if offboard {
                u32::from(link::PX4_MAIN_MODE_OFFBOARD) << 16
            } else {
                0
            },
            system_status: 4, // MAV_STATE_ACTIVE
            armed,
        })
    }

    /// The core's events for one input from PX4 received at `now`: a heartbeat on every
    /// state sample, an ACK for every vehicle_command_ack addressed to `me`.
    pub fn on_input(
        &mut self,
        input: px4dds::offboard::Input<'_>,
        px4: Endpoint,
        me: Endpoint,
        link: usize,
        now: Instant,
    ) -> Option<Event> {
        use px4dds::offboard::Input;
        match input {
            Input::Status(s) => self.status = Some(s),
            Input::ControlMode(m) => self.mode = Some(m),
            Input::Ack(a) => return ack_event(&a, px4, me),
            _ => return None,
        }
        self.heartbeat(px4, now)
            .map(|hb| Event::Input(CoreInput::Px4Heartbeat { link, hb }))
    }
}

/// What the DDS receive task dropped or held (the flight report's `dds_*` counters).
#[derive(Debug, Default)]
pub(crate) struct DdsCounters {
    /// Samples that did not decode or could not be read: dropped.
    pub bad_samples: AtomicU64,
    /// Samples from a participant other than PX4's agent: refused.
    pub strangers: AtomicU64,
    /// State samples whose "down" was not believed yet ([`DOWN_CONFIRM`]).
    pub downs_held: AtomicU64,
}

impl DdsCounters {
    pub fn snapshot(&self) -> crate::report::DdsRejections {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        crate::report::DdsRejections {
            bad_samples: get(&self.bad_samples),
            strangers: get(&self.strangers),
            downs_held: get(&self.downs_held),
        }
    }
}

fn ack_event(a: &Ack, px4: Endpoint, me: Endpoint) -> Option<Event> {
    // PX4's target_component is a u16: one beyond a MAVLink id is nobody's.
    let for_me = u8::try_from(a.target_component).is_ok_and(|c| me.is_target(a.target_system, c));
    let command = u16::try_from(a.command).ok()?;
    for_me.then(|| {
        Event::Input(CoreInput::Ack(Addressed {
            from: px4,
            target: me,
            body: CommandAck {
                command,
                result: CommandResult::from_raw(a.result),
            },
        }))
    })
}

/// The core's command as a VehicleCommand (`None`: not a command PX4 takes over DDS here).
pub(crate) fn vehicle_command(
    command: Command,
    to: Endpoint,
    me: Endpoint,
) -> Option<wire::Command> {
    let (id, param1, param2) = match command {
        Command::SetOffboard => (CMD_DO_SET_MODE, MODE_FLAG_CUSTOM, PX4_MAIN_MODE_OFFBOARD),
        Command::Arm(arm) => (CMD_ARM_DISARM, if arm { 1.0 } else { 0.0 }, 0.0),
        Command::ForceDisarm => (CMD_ARM_DISARM, 0.0, link::FORCE_DISARM_MAGIC),
        _ => return None,
    };
    Some(wire::Command {
        command: id,
        param1,
        param2,
        target_system: to.system,
        target_component: to.component,
        source_system: me.system,
        source_component: u16::from(me.component),
        from_external: true,
    })
}

/// The participant, shared by the receive task, the shell (commands) and the writer.
pub(crate) struct Px4DdsSide {
    dds: Mutex<Px4Dds>,
    release: Release,
    gate_open: AtomicBool,
    pub counters: DdsCounters,
}

impl Px4DdsSide {
    pub fn new(o: &DdsOptions) -> Result<Arc<Self>, crate::Error> {
        let mut config = DdsConfig::gate(o.domain, o.namespace.clone(), o.release);
        config.only_networks = px4dds::transport::only_networks(&o.interfaces);
        let dds = Px4Dds::new(&config).map_err(|e| crate::Error::Refused(e.to_string()))?;
        tracing::info!(
            "DDS: domain {} on {}, PX4 {}: writing {}, {}, {}; reading {}",
            o.domain,
            px4dds::transport::describe_networks(&config.only_networks),
            o.release,
            dds.topic_name(Px4Topic::OffboardControlMode),
            dds.topic_name(Px4Topic::ActuatorMotors),
            dds.topic_name(Px4Topic::VehicleCommand),
            dds.topic_name(Px4Topic::VehicleStatus)
        );
        Ok(Arc::new(Self {
            dds: Mutex::new(dds),
            release: o.release,
            gate_open: AtomicBool::new(false),
            counters: DdsCounters::default(),
        }))
    }

    fn dds(&self) -> std::sync::MutexGuard<'_, Px4Dds> {
        self.dds.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn gate_open(&self) -> bool {
        self.gate_open.load(Ordering::Relaxed)
    }

    /// Publishes what [`MotorStream::snapshot`] asked for.
    pub fn publish(&self, what: &[Publish]) -> Result<(), px4dds::transport::TransportError> {
        let dds = self.dds();
        for p in what {
            match p {
                Publish::Heartbeat => dds.publish(
                    Px4Topic::OffboardControlMode,
                    &wire::offboard_direct_actuator(self.release),
                )?,
                Publish::Motors { control, sample_us } => dds.publish(
                    Px4Topic::ActuatorMotors,
                    &wire::actuator_motors_sampled(self.release, control, *sample_us),
                )?,
            }
        }
        Ok(())
    }

    /// The start-up check that PX4 runs the layouts of `--px4-release`
    /// ([`px4dds::transport::check_formats`]): a mismatch or no answer within `timeout`
    /// refuses to fly, naming the message.
    pub async fn check_formats(&self, timeout: Duration) -> Result<(), crate::Error> {
        px4dds::transport::check_formats(|| self.dds(), timeout, tokio::time::sleep, |_, _| {})
            .await
            .map_err(|e| {
                crate::Error::Refused(match e {
                    CheckError::Unanswered { .. } => format!(
                        "DDS: {e} (is the agent running, are --dds-domain and --dds-namespace \
                         PX4's, is it v1.15 or later?)"
                    ),
                    e => format!("DDS: {e}"),
                })
            })?;
        tracing::info!(
            "DDS: PX4's message formats match release {} ({}); PX4's samples are read only \
             from participant {}, the one that answered (others are refused and counted)",
            self.release,
            format_check::CHECKED.map(|t| t.message()).join(", "),
            self.dds()
                .agent()
                .map_or_else(|| "?".to_string(), |a| a.to_string())
        );
        Ok(())
    }

    pub fn command(&self, c: &wire::Command) -> Result<(), px4dds::transport::TransportError> {
        self.dds().publish(
            Px4Topic::VehicleCommand,
            &wire::vehicle_command(self.release, c),
        )
    }

    /// Drains PX4's samples into the core's events (as PX4 on `link`) as they arrive
    /// ([`Px4Dds::wake_on_arrival`]) and at least every [`POLL`] (the heartbeat's match
    /// status), until the core is gone. A sample that does not decode, or comes from another
    /// participant than PX4's agent, is dropped and counted, with a warning at most once
    /// a second per cause: nothing that arrives ends the task.
    pub async fn receive(
        self: Arc<Self>,
        events: mpsc::Sender<Event>,
        px4: Endpoint,
        me: Endpoint,
        link: usize,
    ) {
        let mut state = Px4Events::default();
        let (mut bad_warn, mut stranger_warn) = (
            RateLimited::new(Duration::from_secs(1)),
            RateLimited::new(Duration::from_secs(1)),
        );
        let arrived = Arc::new(tokio::sync::Notify::new());
        let wake = Arc::clone(&arrived);
        self.dds()
            .wake_on_arrival(px4dds::transport::waker_calling(move || wake.notify_one()));
        let mut poll = tokio::time::interval(POLL);
        poll.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tokio::select! {
                _ = poll.tick() => {}
                _ = arrived.notified() => {}
            }
            let polled = self.dds().poll();
            let now = Instant::now();
            let c = &self.counters;
            for e in &polled.bad {
                c.bad_samples.fetch_add(1, Ordering::Relaxed);
                if let Some(n) = bad_warn.due(now) {
                    tracing::warn!("DDS: dropped a sample: {e} (+{n} suppressed)");
                }
            }
            for (topic, from) in &polled.strangers {
                c.strangers.fetch_add(1, Ordering::Relaxed);
                if let Some(n) = stranger_warn.due(now) {
                    tracing::warn!(
                        "DDS: refused {topic} from participant {from}: not PX4's agent \
                         (+{n} suppressed)"
                    );
                }
            }
            for input in polled.inputs {
                let ev = state.on_input(input, px4, me, link, now);
                self.gate_open.store(state.gate_open(), Ordering::Relaxed);
                c.downs_held.store(state.held, Ordering::Relaxed);
                if let Some(ev) = ev
                    && events.send(ev).await.is_err()
                {
                    return;
                }
            }
        }
    }
}

/// The writer's DDS output: the [`MotorStream`] rule on the participant.
pub(crate) struct DdsWriter {
    pub side: Arc<Px4DdsSide>,
    pub stream: MotorStream,
}

impl DdsWriter {
    /// The samples of one snapshot: (published, errors).
    pub fn send(&mut self, s: &Snapshot, cmds: &[(u32, ThrustCurve, f64)]) -> (u64, u64) {
        let commands: Vec<f32> = link::motor::thrust_commands(cmds)
            .into_iter()
            .map(|(_, c)| c as f32)
            .collect();
        let what = self.stream.snapshot(
            s.flying,
            s.last,
            self.side.gate_open(),
            &commands,
            s.tick.time_us,
        );
        if let Some(e) = self.stream.take_fault() {
            tracing::error!("DDS: {e}: motors stopped (NaN)");
        }
        match self.side.publish(&what) {
            Ok(()) => (what.len() as u64, 0),
            Err(e) => {
                tracing::warn!("DDS: {e}");
                (0, 1)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use px4dds::offboard::Input;

    #[test]
    fn px4_state_becomes_heartbeats_and_acks_for_me() {
        let px4 = Endpoint::new(1, 1);
        let me = Endpoint::new(1, 191);
        let mut e = Px4Events::default();
        let t = Instant::now();
        let status = Status {
            timestamp_us: 1,
            nav_state: wire::NAV_STATE_OFFBOARD,
            arming_state: wire::ARMING_STATE_ARMED,
            failsafe: false,
        };
        assert!(
            e.on_input(Input::Status(status), px4, me, 0, t).is_none(),
            "no mode yet"
        );
        let mode = ControlMode {
            timestamp_us: 1,
            armed: true,
            offboard_enabled: true,
            allocation_enabled: false,
        };
        let Some(Event::Input(CoreInput::Px4Heartbeat { hb, .. })) =
            e.on_input(Input::ControlMode(mode), px4, me, 0, t)
        else {
            panic!("a heartbeat")
        };
        assert!(hb.armed && hb.is_offboard());
        assert!(e.gate_open());
        let ack = |target_component| Ack {
            timestamp_us: 2,
            command: 400,
            result: 0,
            target_system: 1,
            target_component,
        };
        assert!(matches!(
            e.on_input(Input::Ack(ack(191)), px4, me, 0, t),
            Some(Event::Input(CoreInput::Ack(a))) if a.body.command == 400 && a.body.result == CommandResult::Accepted
        ));
        assert!(
            e.on_input(Input::Ack(ack(190)), px4, me, 0, t).is_none(),
            "someone else's"
        );
    }

    /// A burst of forged "disarmed, not offboard" samples between PX4's own (every
    /// 100 ms, as the shim sends them) is never believed; PX4's own disarm is, once it
    /// has lasted DOWN_CONFIRM.
    #[test]
    fn a_burst_of_down_samples_cannot_outvote_px4() {
        let (px4, me) = (Endpoint::new(1, 1), Endpoint::new(1, 191));
        let state = |up: bool| {
            (
                Status {
                    timestamp_us: 0,
                    nav_state: if up { wire::NAV_STATE_OFFBOARD } else { 4 },
                    arming_state: if up { wire::ARMING_STATE_ARMED } else { 1 },
                    failsafe: false,
                },
                ControlMode {
                    timestamp_us: 0,
                    armed: up,
                    offboard_enabled: up,
                    allocation_enabled: !up,
                },
            )
        };
        let t0 = Instant::now();
        let mut e = Px4Events::default();
        let feed = |e: &mut Px4Events, up: bool, ms: u64| {
            let (s, m) = state(up);
            let at = t0 + Duration::from_millis(ms);
            e.on_input(Input::Status(s), px4, me, 0, at);
            match e.on_input(Input::ControlMode(m), px4, me, 0, at) {
                Some(Event::Input(CoreInput::Px4Heartbeat { hb, .. })) => hb,
                other => panic!("{other:?}"),
            }
        };
        // 3 s: PX4 says "up" every 100 ms, the forger "down" every 2 ms (500 Hz).
        for ms in (0..3000).step_by(2) {
            let hb = feed(&mut e, ms % 100 == 0, ms);
            assert!(hb.armed && hb.is_offboard() && e.gate_open(), "at {ms} ms");
        }
        assert!(e.held > 1000, "{}", e.held);
        // PX4 itself disarms at 3 s: believed 0.5 s after its last "up" (2.9 s).
        for ms in (3000..3400).step_by(10) {
            assert!(feed(&mut e, false, ms).armed, "at {ms} ms");
        }
        let hb = feed(&mut e, false, 3410);
        assert!(!hb.armed && !hb.is_offboard() && !e.gate_open());
        // "Up" is believed at once.
        assert!(feed(&mut e, true, 3700).armed && e.gate_open());
    }

    /// The DDS face of the generative adversary (docs/security.md, "uXRCE-DDS"): a
    /// participant that passed the pin (a crafted GUID) interleaves seeded bursts of
    /// vehicle_status and vehicle_control_mode samples with any field values, at up to
    /// 20 per 2 ms, with PX4's own "up" state every 100 ms. Never a "down" believed, never
    /// the gate closed. `DDS_ADVERSARY_CASES` sets the cases (default 64).
    #[test]
    fn dds_adversary_forged_state_samples_never_outvote_px4() {
        let (px4, me) = (Endpoint::new(1, 1), Endpoint::new(1, 191));
        let cases = std::env::var("DDS_ADVERSARY_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(64u64);
        // splitmix64, so that a failing seed replays exactly.
        let mut state = 0u64;
        let mut next = move || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        };
        for seed in 0..cases {
            let t0 = Instant::now();
            let mut e = Px4Events::default();
            let density = next() % 100;
            let up = |ms: u64| {
                (
                    Status {
                        timestamp_us: ms * 1000,
                        nav_state: wire::NAV_STATE_OFFBOARD,
                        arming_state: wire::ARMING_STATE_ARMED,
                        failsafe: false,
                    },
                    ControlMode {
                        timestamp_us: ms * 1000,
                        armed: true,
                        offboard_enabled: true,
                        allocation_enabled: false,
                    },
                )
            };
            for ms in (0..3000u64).step_by(2) {
                let at = t0 + Duration::from_millis(ms);
                let mut events = Vec::new();
                if ms % 100 == 0 {
                    let (s, m) = up(ms);
                    events.push(e.on_input(Input::Status(s), px4, me, 0, at));
                    events.push(e.on_input(Input::ControlMode(m), px4, me, 0, at));
                }
                let burst = if next() % 100 < density {
                    next() % 21
                } else {
                    0
                };
                for _ in 0..burst {
                    let r = next();
                    let input = if r & 1 == 0 {
                        Input::Status(Status {
                            timestamp_us: next() >> (r % 64),
                            nav_state: (r >> 8) as u8,
                            arming_state: (r >> 16) as u8 % 8,
                            failsafe: r & 2 != 0,
                        })
                    } else {
                        Input::ControlMode(ControlMode {
                            timestamp_us: next() >> (r % 64),
                            armed: r & 2 != 0,
                            offboard_enabled: r & 4 != 0,
                            allocation_enabled: r & 8 != 0,
                        })
                    };
                    events.push(e.on_input(input, px4, me, 0, at));
                }
                for ev in events.into_iter().flatten() {
                    let Event::Input(CoreInput::Px4Heartbeat { hb, .. }) = ev else {
                        panic!("seed {seed}: {ev:?}")
                    };
                    assert!(
                        hb.armed && hb.is_offboard() && e.gate_open(),
                        "seed {seed}: PX4 outvoted at {ms} ms: {hb:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn commands_map_to_vehicle_commands() {
        let c = vehicle_command(
            Command::SetOffboard,
            Endpoint::new(1, 1),
            Endpoint::new(1, 191),
        )
        .unwrap();
        assert_eq!((c.command, c.param1, c.param2), (176, 1.0, 6.0));
        assert!(c.from_external && c.source_component == 191);
        let c = vehicle_command(
            Command::Arm(false),
            Endpoint::new(1, 1),
            Endpoint::new(1, 191),
        )
        .unwrap();
        assert_eq!((c.command, c.param1), (400, 0.0));
        let c = vehicle_command(
            Command::ForceDisarm,
            Endpoint::new(1, 1),
            Endpoint::new(1, 191),
        )
        .unwrap();
        assert_eq!((c.command, c.param1, c.param2), (400, 0.0, 21196.0));
        assert!(
            vehicle_command(Command::LatchU0, Endpoint::new(1, 1), Endpoint::new(1, 191)).is_none()
        );
    }
}
