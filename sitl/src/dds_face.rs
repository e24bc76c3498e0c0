//! The shim's DDS face (`sitl --px4 dds`): what PX4 v1.15+ and its uXRCE-DDS agent show a
//! companion computer, on a DDS participant of its own (docs/sitl.md, docs/px4.md).
//!
//! - It publishes `/fmu/out/vehicle_status`, `vehicle_control_mode` (on every change of
//!   the vehicle's armed flag or mode, and every [`STATE_PERIOD`]) and
//!   `vehicle_command_ack`, with PX4's writer QoS (BEST_EFFORT, TRANSIENT_LOCAL).
//! - A VehicleCommand for PX4 (target system 1 or 0) goes to the shim as the COMMAND_LONG
//!   it stands for, so the same PX4 rules judge it (`vehicle.rs`: offboard only with a
//!   live stream, arm only in offboard); the shim's answer comes back here as
//!   vehicle_command_ack ([`DdsFace::answered`]). A command the shim has no meaning for is
//!   answered UNSUPPORTED here.
//! - ActuatorMotors goes to the shim as the HIL_ACTUATOR_CONTROLS it stands for, stamped
//!   with its `timestamp_sample` (the lockstep step it answers); slot c drives the robot on
//!   channel c, and NaN (motor stopped) becomes 0. As in PX4's client, the latest sample
//!   wins whatever its stamp (`MotorCommands::latest_wins`), and a sample that does not
//!   decode (on any topic) is dropped and counted in the log; the face goes on.
//! - A message_format_request is answered as PX4's uxrce_dds_client does: the uORB name
//!   after the last `/` looked up, with this release's format hash.
//! - The stream is live while the last OffboardControlMode with `direct_actuator` is at
//!   most `COM_OF_LOSS_T` old ([`DdsFace::heartbeat_live`]): PX4 holds the last
//!   ActuatorMotors and watches only that heartbeat, and so does the shim's failsafe.

use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use link::mav::{self, MavHeader, MavMessage};
use link::{Command, CommandResult, Endpoint, encode};
use px4dds::Release;
use px4dds::offboard::{CMD_ARM_DISARM, CMD_DO_SET_MODE, MODE_FLAG_CUSTOM, PX4_MAIN_MODE_OFFBOARD};
use px4dds::topics::Px4Topic;
use px4dds::transport::{DdsConfig, Px4Dds, TransportError};
use px4dds::wire::{self, Ack, ControlMode, Status};
use tokio::sync::mpsc;
use tracing::{debug, info, warn};

use crate::link_faults::Received;
use crate::outbound::{HB_ARMED, HB_OFFBOARD};
use crate::{PX4_COMPONENT, PX4_SYSTEM};

/// PX4's default COM_OF_LOSS_T.
pub const DEFAULT_COM_OF_LOSS_T: Duration = Duration::from_secs(1);
/// vehicle_status / vehicle_control_mode are re-published this often without a change.
pub const STATE_PERIOD: Duration = Duration::from_millis(100);
/// How often the face drains its readers and looks at the vehicle's state when no sample
/// woke it (a sample wakes it at once: `Px4Dds::wake_on_arrival`).
const POLL: Duration = Duration::from_millis(1);
/// At most one warning per this interval about dropped samples.
const BAD_WARN_EVERY: Duration = Duration::from_secs(1);

/// vehicle_status.nav_state of manual and arming_state of standby (PX4's values).
const NAV_STATE_MANUAL: u8 = 0;
const ARMING_STATE_STANDBY: u8 = 1;
const RESULT_UNSUPPORTED: u8 = 3;

/// Where the DDS face joins the domain.
#[derive(Debug, Clone, PartialEq)]
pub struct DdsFaceOptions {
    pub domain: u16,
    pub namespace: Option<String>,
    pub release: Release,
    /// Interfaces (by address) besides 127.0.0.1 (`px4dds::transport::only_networks`).
    pub interfaces: Vec<std::net::IpAddr>,
    /// PX4's COM_OF_LOSS_T: heartbeat age at which the offboard-loss failsafe acts.
    pub com_of_loss_t: Duration,
}

/// The face's state shared with the shim.
pub(crate) struct DdsFace {
    inner: Arc<Inner>,
}

struct Inner {
    dds: Mutex<Px4Dds>,
    release: Release,
    com_of_loss_t: Duration,
    last_heartbeat: Mutex<Option<Instant>>,
    /// Commands sent on to the shim and not answered yet: (sender, command).
    pending: Mutex<Vec<(Endpoint, u16)>>,
    started: Instant,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A VehicleCommand as the COMMAND_LONG the shim judges (`None`: no meaning here).
pub(crate) fn command_of(c: &wire::Command) -> Option<Command> {
    match c.command {
        CMD_DO_SET_MODE if c.param1 == MODE_FLAG_CUSTOM && c.param2 == PX4_MAIN_MODE_OFFBOARD => {
            Some(Command::SetOffboard)
        }
        CMD_ARM_DISARM if c.param1 == 1.0 => Some(Command::Arm(true)),
        CMD_ARM_DISARM if c.param1 == 0.0 && c.param2 == link::FORCE_DISARM_MAGIC => {
            Some(Command::ForceDisarm)
        }
        CMD_ARM_DISARM if c.param1 == 0.0 => Some(Command::Arm(false)),
        _ => None,
    }
}

/// ActuatorMotors as HIL_ACTUATOR_CONTROLS: slot c on channel c, NaN (stopped) as 0,
/// channels 12..15 not this sender's (NaN).
pub(crate) fn hil_of(control: &[f32; 12], sample_us: u64, armed: bool) -> MavMessage {
    let mut controls = [f32::NAN; 16];
    for (out, &c) in controls.iter_mut().zip(control) {
        *out = if c.is_nan() { 0.0 } else { c };
    }
    let mut mode = mav::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        mode |= mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HIL_ACTUATOR_CONTROLS(mav::HIL_ACTUATOR_CONTROLS_DATA {
        time_usec: sample_us,
        flags: mav::HilActuatorControlsFlags::empty(),
        controls,
        mode,
    })
}

/// vehicle_status and vehicle_control_mode of the heartbeat state bits: offboard is
/// nav_state 14 with control allocation off (the daemon flies the motors), else manual
/// with allocation on.
pub(crate) fn state_of(bits: u8, timestamp_us: u64) -> (Status, ControlMode) {
    let armed = bits & HB_ARMED != 0;
    let offboard = bits & HB_OFFBOARD != 0;
    (
        Status {
            timestamp_us,
            nav_state: if offboard {
                wire::NAV_STATE_OFFBOARD
            } else {
                NAV_STATE_MANUAL
            },
            arming_state: if armed {
                wire::ARMING_STATE_ARMED
            } else {
                ARMING_STATE_STANDBY
            },
            failsafe: false,
        },
        ControlMode {
            timestamp_us,
            armed,
            offboard_enabled: offboard,
            allocation_enabled: !offboard,
        },
    )
}

/// PX4's answer to a message_format_request for `topic_name`.
pub(crate) fn format_response(
    release: Release,
    protocol_version: u16,
    topic_name: String,
) -> wire::FormatResponse {
    let uorb = topic_name.rsplit('/').next().unwrap_or_default();
    let hash = Px4Topic::ALL
        .into_iter()
        .find(|t| t.uorb_name() == uorb)
        .map(|t| t.info(release).hash);
    wire::FormatResponse {
        protocol_version,
        topic_name,
        success: hash.is_some(),
        message_hash: hash.unwrap_or(0),
    }
}

fn header(from: Endpoint) -> MavHeader {
    MavHeader {
        system_id: from.system,
        component_id: from.component,
        sequence: 0,
    }
}

impl DdsFace {
    /// Joins the domain and starts the task that feeds the shim's queue as messages of
    /// face `face`; `state` holds the vehicle's heartbeat bits.
    pub(crate) fn start(
        o: &DdsFaceOptions,
        face: usize,
        tx: mpsc::UnboundedSender<Received>,
        state: Arc<AtomicU8>,
    ) -> Result<(Self, tokio::task::JoinHandle<()>), TransportError> {
        let mut config = DdsConfig::px4_side(o.domain, o.namespace.clone(), o.release);
        config.only_networks = px4dds::transport::only_networks(&o.interfaces);
        let dds = Px4Dds::new(&config)?;
        info!(
            domain = o.domain,
            networks = %px4dds::transport::describe_networks(&config.only_networks),
            release = %o.release,
            status = %dds.topic_name(Px4Topic::VehicleStatus),
            motors = %dds.topic_name(Px4Topic::ActuatorMotors),
            com_of_loss_t = o.com_of_loss_t.as_secs_f64(),
            "DDS face up (PX4 1/1)"
        );
        let inner = Arc::new(Inner {
            dds: Mutex::new(dds),
            release: o.release,
            com_of_loss_t: o.com_of_loss_t,
            last_heartbeat: Mutex::new(None),
            pending: Mutex::new(Vec::new()),
            started: Instant::now(),
        });
        let task = tokio::spawn(run(inner.clone(), face, tx, state));
        Ok((Self { inner }, task))
    }

    /// Whether the OffboardControlMode heartbeat is at most COM_OF_LOSS_T old.
    pub(crate) fn heartbeat_live(&self) -> bool {
        lock(&self.inner.last_heartbeat).is_some_and(|t| t.elapsed() <= self.inner.com_of_loss_t)
    }

    /// The shim answered `command` from `to`: if the command came over DDS, the answer
    /// goes out as vehicle_command_ack (and true is returned).
    pub(crate) fn answered(&self, to: Endpoint, command: u16, result: CommandResult) -> bool {
        let mut pending = lock(&self.inner.pending);
        let Some(k) = pending.iter().position(|&p| p == (to, command)) else {
            return false;
        };
        pending.remove(k);
        drop(pending);
        self.inner.ack(to, u32::from(command), result_code(result));
        true
    }
}

fn result_code(r: CommandResult) -> u8 {
    match r {
        CommandResult::Accepted => 0,
        CommandResult::TemporarilyRejected => 1,
        CommandResult::Denied => 2,
        CommandResult::Unsupported => 3,
        CommandResult::Failed => 4,
        CommandResult::InProgress => 5,
        CommandResult::Cancelled => 6,
        CommandResult::Other(v) => v,
    }
}

impl Inner {
    fn now_us(&self) -> u64 {
        self.started.elapsed().as_micros() as u64
    }

    fn publish(&self, topic: Px4Topic, sample: &[u8]) {
        if let Err(e) = lock(&self.dds).publish(topic, sample) {
            warn!("DDS face: {e}");
        }
    }

    fn ack(&self, to: Endpoint, command: u32, result: u8) {
        let ack = Ack {
            timestamp_us: self.now_us(),
            command,
            result,
            target_system: to.system,
            target_component: u16::from(to.component),
        };
        self.publish(
            Px4Topic::VehicleCommandAck,
            &wire::vehicle_command_ack(self.release, &ack),
        );
    }

    fn publish_state(&self, bits: u8) {
        let (status, mode) = state_of(bits, self.now_us());
        self.publish(
            Px4Topic::VehicleStatus,
            &wire::vehicle_status(self.release, &status),
        );
        self.publish(
            Px4Topic::VehicleControlMode,
            &wire::vehicle_control_mode(self.release, &mode),
        );
    }

    /// Everything that arrived, as messages for the shim (or answered here), and the
    /// errors of the samples dropped: as PX4's client does, a sample that does not
    /// decode is dropped and the rest taken.
    fn drain(&self, state: u8) -> (Vec<(MavHeader, MavMessage)>, Vec<String>) {
        let release = self.release;
        let mut bad = Vec::new();
        let [motors, heartbeats, commands, formats] = {
            let mut dds = lock(&self.dds);
            [
                Px4Topic::ActuatorMotors,
                Px4Topic::OffboardControlMode,
                Px4Topic::VehicleCommand,
                Px4Topic::MessageFormatRequest,
            ]
            .map(|t| match dds.take(t) {
                Ok(taken) => {
                    bad.extend(taken.unreadable.iter().map(|e| e.to_string()));
                    taken.samples
                }
                Err(e) => {
                    bad.push(e.to_string());
                    Vec::new()
                }
            })
        };
        for s in &formats {
            let Some((protocol_version, topic_name)) = kept(
                wire::decode_message_format_request(release, &s.bytes),
                &mut bad,
            ) else {
                continue;
            };
            let response = format_response(release, protocol_version, topic_name);
            self.publish(
                Px4Topic::MessageFormatResponse,
                &wire::message_format_response(release, &response),
            );
        }
        for s in &heartbeats {
            match kept(
                wire::decode_offboard_direct_actuator(release, &s.bytes),
                &mut bad,
            ) {
                Some(true) => *lock(&self.last_heartbeat) = Some(Instant::now()),
                Some(false) => debug!("DDS face: OffboardControlMode without direct_actuator"),
                None => {}
            }
        }
        let mut out = Vec::new();
        let companion = Endpoint::new(PX4_SYSTEM, link::MAV_COMP_ID_ONBOARD_COMPUTER);
        for s in &motors {
            if let Some((sample_us, control)) =
                kept(wire::decode_actuator_motors(release, &s.bytes), &mut bad)
            {
                out.push((
                    header(companion),
                    hil_of(&control, sample_us, state & HB_ARMED != 0),
                ));
            }
        }
        for s in &commands {
            let Some(c) = kept(wire::decode_vehicle_command(release, &s.bytes), &mut bad) else {
                continue;
            };
            if c.target_system != 0 && c.target_system != PX4_SYSTEM {
                continue; // another vehicle's
            }
            let from = Endpoint::new(c.source_system, c.source_component.min(255) as u8);
            let px4 = Endpoint::new(PX4_SYSTEM, PX4_COMPONENT);
            match command_of(&c).map(|cmd| (cmd, encode::command_long(px4, cmd))) {
                Some((cmd, Ok(msg))) => {
                    lock(&self.pending).push((from, cmd.id()));
                    out.push((header(from), msg));
                }
                _ => self.ack(from, c.command, RESULT_UNSUPPORTED),
            }
        }
        (out, bad)
    }
}

/// The value, or `None` with its error added to `bad`.
fn kept<T>(r: Result<T, wire::WireError>, bad: &mut Vec<String>) -> Option<T> {
    r.map_err(|e| bad.push(e.to_string())).ok()
}

async fn run(
    inner: Arc<Inner>,
    face: usize,
    tx: mpsc::UnboundedSender<Received>,
    state: Arc<AtomicU8>,
) {
    let arrived = Arc::new(tokio::sync::Notify::new());
    {
        let wake = Arc::clone(&arrived);
        lock(&inner.dds)
            .wake_on_arrival(px4dds::transport::waker_calling(move || wake.notify_one()));
    }
    let mut poll = tokio::time::interval(POLL);
    poll.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut published: Option<(u8, Instant)> = None;
    let (mut dropped, mut warned): (u64, Option<Instant>) = (0, None);
    loop {
        tokio::select! {
            _ = poll.tick() => {}
            _ = arrived.notified() => {}
        }
        let bits = state.load(Ordering::Relaxed);
        if published.is_none_or(|(b, at)| b != bits || at.elapsed() >= STATE_PERIOD) {
            inner.publish_state(bits);
            published = Some((bits, Instant::now()));
        }
        let (msgs, bad) = inner.drain(bits);
        for e in bad {
            dropped += 1;
            if warned.is_none_or(|t| t.elapsed() >= BAD_WARN_EVERY) {
                warn!("DDS face: dropped a sample that does not decode: {e} ({dropped} so far)");
                warned = Some(Instant::now());
            }
        }
        for (header, message) in msgs {
            let r = Received {
                face,
                header,
                message,
            };
            if tx.send(r).is_err() {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(command: u32, param1: f32, param2: f32) -> wire::Command {
        wire::Command {
            command,
            param1,
            param2,
            target_system: 1,
            target_component: 1,
            source_system: 1,
            source_component: 191,
            from_external: true,
        }
    }

    #[test]
    fn vehicle_commands_as_px4_reads_them() {
        assert_eq!(command_of(&cmd(176, 1.0, 6.0)), Some(Command::SetOffboard));
        assert_eq!(command_of(&cmd(176, 1.0, 4.0)), None, "another mode");
        assert_eq!(command_of(&cmd(400, 1.0, 0.0)), Some(Command::Arm(true)));
        assert_eq!(command_of(&cmd(400, 0.0, 0.0)), Some(Command::Arm(false)));
        assert_eq!(
            command_of(&cmd(400, 0.0, 21196.0)),
            Some(Command::ForceDisarm)
        );
        assert_eq!(command_of(&cmd(31010, 0.0, 0.0)), None);
    }

    #[test]
    fn motors_become_hil_controls_with_nan_as_off() {
        let mut control = [f32::NAN; 12];
        control[0] = 0.5;
        control[11] = 0.25;
        let MavMessage::HIL_ACTUATOR_CONTROLS(d) = hil_of(&control, 5_000, true) else {
            panic!()
        };
        assert_eq!(d.time_usec, 5_000);
        assert_eq!(
            (d.controls[0], d.controls[11], d.controls[3]),
            (0.5, 0.25, 0.0)
        );
        assert!(
            d.controls[12].is_nan(),
            "beyond ActuatorMotors: not this sender's"
        );
        assert!(
            d.mode
                .contains(mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
        );
    }

    #[test]
    fn format_requests_are_answered_with_the_release_hash() {
        let r = format_response(Release::V1_18, 1, "/fmu/out/vehicle_status".into());
        assert!(r.success);
        assert_eq!(
            r.message_hash,
            Px4Topic::VehicleStatus.info(Release::V1_18).hash
        );
        assert_ne!(
            r.message_hash,
            Px4Topic::VehicleStatus.info(Release::V1_15).hash
        );
        assert!(!format_response(Release::V1_18, 1, "/fmu/out/no_such".into()).success);
    }

    #[test]
    fn offboard_state_turns_allocation_off() {
        let (s, m) = state_of(HB_ARMED | HB_OFFBOARD, 1);
        assert_eq!((s.nav_state, s.arming_state), (14, 2));
        assert!(m.armed && m.offboard_enabled && !m.allocation_enabled);
        let (s, m) = state_of(0, 1);
        assert_eq!((s.nav_state, s.arming_state), (0, 1));
        assert!(!m.armed && m.allocation_enabled);
    }
}
