//! The DDS backend of the daemon's PX4 side (PX4 v1.15 and later, docs/px4.md), behind the
//! same seam as MAVLink: PX4's vehicle_status, vehicle_control_mode and
//! vehicle_command_ack become the core's inputs (a PX4 heartbeat, an ACK), the core's
//! commands to PX4 go out as VehicleCommand, and the writer's motor message of each tick
//! becomes OffboardControlMode (`direct_actuator`) + ActuatorMotors.
//!
//! - [`MotorStream`] ([`px4dds::stream`]) is the pure rule of what the writer publishes
//!   per snapshot: the heartbeat only from the control loop, ActuatorMotors only while
//!   flying through PX4's open gate, NaN once after flight, then nothing;
//! - [`Px4Events`] turns PX4's samples into the core's events;
//! - [`Px4DdsSide`] owns the participant ([`px4dds::transport::Px4Dds`]) and the
//!   receive task.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use link::{Addressed, Command, CommandAck, CommandResult, Endpoint, Heartbeat};
use px4dds::offboard::{CMD_ARM_DISARM, CMD_DO_SET_MODE, MODE_FLAG_CUSTOM, PX4_MAIN_MODE_OFFBOARD};
pub(crate) use px4dds::stream::{MotorStream, Publish};
use px4dds::topics::Px4Topic;
use px4dds::transport::{CheckError, DdsConfig, Px4Dds};
use px4dds::wire::{self, Ack, ControlMode, Status};
use px4dds::{Release, format_check};
use tokio::sync::mpsc;

use team::thrust::ThrustCurve;

use crate::options::DdsOptions;
use crate::robot::Snapshot;
use crate::rx::Event;

/// How often the receive task drains the readers: well inside a 5 ms tick.
const POLL: Duration = Duration::from_millis(1);

/// How long PX4 has to answer the message-format check at start-up.
pub(crate) const FORMAT_TIMEOUT: Duration = Duration::from_secs(10);

/// MAVLink's SAFETY_ARMED and CUSTOM_MODE_ENABLED bits of `base_mode`.
const MAV_MODE_FLAG_SAFETY_ARMED: u8 = 128;
const MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: u8 = 1;

/// PX4's state as vehicle_status and vehicle_control_mode last said, as the core's inputs.
#[derive(Debug, Default)]
pub(crate) struct Px4Events {
    status: Option<Status>,
    mode: Option<ControlMode>,
}

impl Px4Events {
    /// Offboard with control allocation off: ActuatorMotors may flow.
    pub fn gate_open(&self) -> bool {
        self.status
            .is_some_and(|s| s.nav_state == wire::NAV_STATE_OFFBOARD)
            && self.mode.is_some_and(|m| !m.allocation_enabled)
    }

    /// A PX4 heartbeat as the MAVLink path would have it (system `px4.system`, component
    /// 1): armed when both vehicle_status and vehicle_control_mode say so, main mode
    /// OFFBOARD when nav_state is offboard. `None` until both have been heard.
    fn heartbeat(&self, px4: Endpoint) -> Option<Heartbeat> {
        let (s, m) = (self.status?, self.mode?);
        let armed = s.arming_state == wire::ARMING_STATE_ARMED && m.armed;
        let offboard = s.nav_state == wire::NAV_STATE_OFFBOARD;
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

    /// The core's events for one input from PX4: a heartbeat on every state sample, an
    /// ACK for every vehicle_command_ack addressed to `me`.
    pub fn on_input(
        &mut self,
        input: px4dds::offboard::Input<'_>,
        px4: Endpoint,
        me: Endpoint,
        link: usize,
    ) -> Option<Event> {
        use px4dds::offboard::Input;
        match input {
            Input::Status(s) => self.status = Some(s),
            Input::ControlMode(m) => self.mode = Some(m),
            Input::Ack(a) => return ack_event(&a, px4, me),
            _ => return None,
        }
        self.heartbeat(px4)
            .map(|hb| Event::Px4Heartbeat { link, hb })
    }
}

fn ack_event(a: &Ack, px4: Endpoint, me: Endpoint) -> Option<Event> {
    let for_me = (a.target_system == 0 || a.target_system == me.system)
        && (a.target_component == 0 || a.target_component == u16::from(me.component));
    let command = u16::try_from(a.command).ok()?;
    for_me.then(|| {
        Event::Ack(Addressed {
            from: px4,
            target: me,
            body: CommandAck {
                command,
                result: CommandResult::from_raw(a.result),
            },
        })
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
}

impl Px4DdsSide {
    pub fn new(o: &DdsOptions) -> Result<Arc<Self>, crate::Error> {
        let mut config = DdsConfig::gate(o.domain, o.namespace.clone(), o.release);
        if o.loopback {
            config.only_networks = vec![std::net::Ipv4Addr::LOCALHOST.into()];
        }
        let dds = Px4Dds::new(&config).map_err(|e| crate::Error::Refused(e.to_string()))?;
        tracing::info!(
            "DDS: domain {}, PX4 {}: writing {}, {}, {}; reading {}",
            o.domain,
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
            "DDS: PX4's message formats match release {} ({})",
            self.release,
            format_check::CHECKED.map(|t| t.message()).join(", ")
        );
        Ok(())
    }

    pub fn command(&self, c: &wire::Command) -> Result<(), px4dds::transport::TransportError> {
        self.dds().publish(
            Px4Topic::VehicleCommand,
            &wire::vehicle_command(self.release, c),
        )
    }

    /// Drains PX4's samples every [`POLL`] into the core's events (as PX4 on `link`),
    /// until the core is gone. A sample that does not decode stops the task with an
    /// error: a layout mismatch must not pass silently (the PX4 heartbeat then times out
    /// and the failsafe acts).
    pub async fn receive(
        self: Arc<Self>,
        events: mpsc::Sender<Event>,
        px4: Endpoint,
        me: Endpoint,
        link: usize,
    ) {
        let mut state = Px4Events::default();
        let mut poll = tokio::time::interval(POLL);
        poll.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            poll.tick().await;
            let inputs = match self.dds().poll() {
                Ok(i) => i,
                Err(e) => {
                    tracing::error!("DDS: {e}; no more PX4 input");
                    return;
                }
            };
            for input in inputs {
                let ev = state.on_input(input, px4, me, link);
                self.gate_open.store(state.gate_open(), Ordering::Relaxed);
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
        let status = Status {
            timestamp_us: 1,
            nav_state: wire::NAV_STATE_OFFBOARD,
            arming_state: wire::ARMING_STATE_ARMED,
            failsafe: false,
        };
        assert!(
            e.on_input(Input::Status(status), px4, me, 0).is_none(),
            "no mode yet"
        );
        let mode = ControlMode {
            timestamp_us: 1,
            armed: true,
            offboard_enabled: true,
            allocation_enabled: false,
        };
        let Some(Event::Px4Heartbeat { hb, .. }) = e.on_input(Input::ControlMode(mode), px4, me, 0)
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
            e.on_input(Input::Ack(ack(191)), px4, me, 0),
            Some(Event::Ack(a)) if a.body.command == 400 && a.body.result == CommandResult::Accepted
        ));
        assert!(
            e.on_input(Input::Ack(ack(190)), px4, me, 0).is_none(),
            "someone else's"
        );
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
        assert!(
            vehicle_command(Command::LatchU0, Endpoint::new(1, 1), Endpoint::new(1, 191)).is_none()
        );
    }
}
