//! The offboard gating of direct motor control, as a pure state machine.
//!
//! The caller feeds every event with its time (`handle(input, now_us)`) and publishes
//! what comes back; nothing here reads a clock or touches the network.
//!
//! 1. **Stream.** Control-loop [`Input::Tick`]s publish the OffboardControlMode heartbeat
//!    (`direct_actuator`): every tick before the arm step, every
//!    [`crate::stream::FLYING_HEARTBEAT_EVERY`]th from it on. Heartbeats come only from
//!    ticks: when the loop stops,
//!    the heartbeat stops, and PX4 leaves offboard after `COM_OF_LOSS_T`. That matters
//!    because PX4 has no timeout on ActuatorMotors itself: the last sample holds.
//! 2. **Switch.** After [`Input::Engage`], once the stream has run at more than 2 Hz
//!    (no gap above `max_tick_gap_us`) for `stream_before_switch_us` *since PX4's reader
//!    of it matched* ([`Input::HeartbeatMatched`]: until DDS discovery has matched the
//!    endpoints, heartbeats reach no one, so they do not count), send
//!    VehicleCommand DO_SET_MODE (176, param1 1 = custom, param2 6 = offboard). Done when
//!    PX4 acks it ACCEPTED and vehicle_status.nav_state is 14 (offboard) with
//!    vehicle_control_mode.flag_control_allocation_enabled false.
//! 3. **Arm.** VehicleCommand COMPONENT_ARM_DISARM (400, param1 1). Done when acked
//!    ACCEPTED and PX4 reports armed. Each command is re-sent after `ack_timeout_us`
//!    without completion, at most `max_attempts` times; a final rejection stops.
//! 4. **Fly.** ActuatorMotors goes out on a tick only while nav_state is 14 and control
//!    allocation is off (outside offboard it would fight PX4's allocator). If PX4 leaves
//!    that state, disarms, or goes silent, the machine stops.
//!
//! On any fault ([`Input::Fault`], a bad motor command, a stalled loop, PX4 silent, a
//! rejected or unanswered command) the machine publishes NaN on every motor (if the gate
//! is open: NaN = motor stopped), then nothing ever again.
//!
//! What a tick publishes (heartbeat, motors, the final NaN) is the daemon's rule,
//! [`MotorStream`], with "flying" = the arm step or flying; the gate adds the handshake.

use crate::motors::{MotorError, MotorMap, NUM_CONTROLS};
use crate::stream::{MotorStream, Publish};
use crate::wire::{self, Ack, Command, ControlMode, Status};

/// VehicleCommand DO_SET_MODE.
pub const CMD_DO_SET_MODE: u32 = 176;
/// VehicleCommand COMPONENT_ARM_DISARM.
pub const CMD_ARM_DISARM: u32 = 400;
/// DO_SET_MODE param1: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.
pub const MODE_FLAG_CUSTOM: f32 = 1.0;
/// DO_SET_MODE param2: PX4 main mode OFFBOARD.
pub const PX4_MAIN_MODE_OFFBOARD: f32 = 6.0;

const RESULT_ACCEPTED: u8 = 0;
const RESULT_TEMPORARILY_REJECTED: u8 = 1;
const RESULT_IN_PROGRESS: u8 = 5;

/// Timing and ids of the gating.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateConfig {
    /// PX4's system id (MAV_SYS_ID) and component (1, the autopilot).
    pub target_system: u8,
    pub target_component: u8,
    /// The daemon's ids, put in each VehicleCommand (PX4 addresses the ack to them).
    pub source_system: u8,
    pub source_component: u16,
    /// How long the heartbeat must stream before the mode switch [µs].
    pub stream_before_switch_us: u64,
    /// The longest gap between ticks that still counts as streaming [µs]; 500 ms is 2 Hz.
    /// A longer gap restarts the stream before the switch and stops the machine after it.
    pub max_tick_gap_us: u64,
    /// Re-send a command that has not completed after this long [µs].
    pub ack_timeout_us: u64,
    /// Give up on a command after this many sends.
    pub max_attempts: u32,
    /// Stop when vehicle_status or vehicle_control_mode is older than this [µs], once the
    /// switch has begun (PX4 publishes both at a few Hz or more, and on every change).
    pub px4_timeout_us: u64,
}

impl Default for GateConfig {
    fn default() -> Self {
        Self {
            target_system: 1,
            target_component: 1,
            source_system: 1,
            source_component: 191,
            stream_before_switch_us: 1_000_000,
            max_tick_gap_us: 500_000,
            ack_timeout_us: 500_000,
            max_attempts: 5,
            px4_timeout_us: 1_500_000,
        }
    }
}

/// What happens to the gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input<'a> {
    /// One control-loop tick with one normalized command per robot, in [0, 1].
    Tick {
        commands: &'a [f32],
    },
    /// Switch PX4 to offboard and arm (once the stream is long enough).
    Engage,
    /// Whether PX4's reader of the OffboardControlMode heartbeat is matched (the
    /// transport reports DDS publication-matched changes).
    HeartbeatMatched(bool),
    Status(Status),
    ControlMode(ControlMode),
    Ack(Ack),
    /// The daemon gave up (its failsafe, a lost input, a shutdown): stop the motors.
    Fault(&'a str),
}

/// What to publish, or what happened.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Publish OffboardControlMode with `direct_actuator` ([`wire::offboard_direct_actuator`]).
    Heartbeat,
    /// Publish this VehicleCommand ([`wire::vehicle_command`]).
    Command(Command),
    /// Publish ActuatorMotors with these controls ([`wire::actuator_motors`]).
    Motors([f32; NUM_CONTROLS]),
    /// PX4 is armed in offboard with allocation off: motors flow from this tick on.
    Engaged,
    /// The gate stopped for good; nothing more is published.
    Stopped(StopReason),
}

/// Why the gate stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StopReason {
    #[error("stopped by the daemon: {0}")]
    Fault(String),
    #[error(transparent)]
    Motors(#[from] MotorError),
    #[error("control loop stalled: {gap_us} µs between ticks")]
    LoopStalled { gap_us: u64 },
    #[error("PX4 silent: no {what} for {age_us} µs")]
    Px4Silent { what: &'static str, age_us: u64 },
    #[error("VehicleCommand {command} not completed after {attempts} attempts")]
    CommandTimeout { command: u32, attempts: u32 },
    #[error("VehicleCommand {command} rejected by PX4 with result {result}")]
    CommandRejected { command: u32, result: u8 },
    #[error(
        "PX4 left direct motor control (nav_state {nav_state}, allocation enabled {allocation_enabled}, armed {armed})"
    )]
    Px4Left {
        nav_state: u8,
        allocation_enabled: bool,
        armed: bool,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Streaming {
        engage: bool,
    },
    /// Waiting for `command` to complete.
    Commanding {
        command: u32,
        sent_at: u64,
        attempts: u32,
        acked: bool,
    },
    Flying,
    Stopped,
}

impl From<Publish> for Output {
    fn from(p: Publish) -> Self {
        match p {
            Publish::Heartbeat => Output::Heartbeat,
            Publish::Motors { control, .. } => Output::Motors(control),
        }
    }
}

/// The gate. One per vehicle.
#[derive(Debug, Clone)]
pub struct OffboardGate {
    config: GateConfig,
    stream: MotorStream,
    phase: Phase,
    last_tick: Option<u64>,
    stream_since: Option<u64>,
    status: Option<(u64, Status)>,
    /// Since when PX4's reader of the heartbeat is matched.
    matched_at: Option<u64>,
    control_mode: Option<(u64, ControlMode)>,
    /// Time the switch began (the first DO_SET_MODE), for the PX4 silence rule.
    engaged_at: Option<u64>,
}

impl OffboardGate {
    pub fn new(config: GateConfig, map: MotorMap) -> Self {
        Self {
            config,
            stream: MotorStream::new(map),
            phase: Phase::Streaming { engage: false },
            last_tick: None,
            stream_since: None,
            status: None,
            matched_at: None,
            control_mode: None,
            engaged_at: None,
        }
    }

    /// PX4 is in offboard with control allocation off (as last reported).
    pub fn gate_open(&self) -> bool {
        let offboard = self
            .status
            .is_some_and(|(_, s)| s.nav_state == wire::NAV_STATE_OFFBOARD);
        let no_allocation = self
            .control_mode
            .is_some_and(|(_, c)| !c.allocation_enabled);
        offboard && no_allocation
    }

    fn armed(&self) -> bool {
        let by_status = self
            .status
            .is_some_and(|(_, s)| s.arming_state == wire::ARMING_STATE_ARMED);
        let by_mode = self.control_mode.is_some_and(|(_, c)| c.armed);
        by_status && by_mode
    }

    /// Motors flow on ticks (the arm step or flying, with the gate open).
    pub fn flying(&self) -> bool {
        self.phase == Phase::Flying
    }

    pub fn stopped(&self) -> bool {
        self.phase == Phase::Stopped
    }

    /// One event at time `now` [µs] -> what to publish, in order.
    pub fn handle(&mut self, input: Input<'_>, now: u64) -> Vec<Output> {
        if self.phase == Phase::Stopped {
            return Vec::new();
        }
        match input {
            Input::Tick { commands } => self.tick(commands, now),
            Input::Engage => {
                if self.phase == (Phase::Streaming { engage: false }) {
                    self.phase = Phase::Streaming { engage: true };
                }
                Vec::new()
            }
            Input::Status(s) => {
                self.status = Some((now, s));
                Vec::new()
            }
            Input::HeartbeatMatched(matched) => {
                self.matched_at = if matched {
                    Some(self.matched_at.unwrap_or(now))
                } else {
                    None
                };
                Vec::new()
            }
            Input::ControlMode(c) => {
                self.control_mode = Some((now, c));
                Vec::new()
            }
            Input::Ack(ack) => self.ack(ack),
            Input::Fault(why) => self.stop(StopReason::Fault(why.to_string())),
        }
    }

    fn tick(&mut self, commands: &[f32], now: u64) -> Vec<Output> {
        let gap = self.last_tick.map(|t| now.saturating_sub(t));
        self.last_tick = Some(now);
        if let Err(e) = self.stream.map().controls(commands) {
            return self.stop(e.into());
        }
        if let Some(gap_us) = gap.filter(|&g| g > self.config.max_tick_gap_us) {
            if matches!(self.phase, Phase::Streaming { .. }) {
                self.stream_since = Some(now);
            } else {
                return self.stop(StopReason::LoopStalled { gap_us });
            }
        }
        let stream_since = *self.stream_since.get_or_insert(now);
        if let Some(reason) = self.px4_silent(now) {
            return self.stop(reason);
        }

        let mut handshake = Vec::new();
        match self.phase {
            Phase::Streaming { engage: true }
                if self.matched_at.is_some_and(|m| {
                    now - stream_since.max(m) >= self.config.stream_before_switch_us
                }) =>
            {
                self.engaged_at = Some(now);
                handshake.push(self.send(CMD_DO_SET_MODE, now, 1));
            }
            Phase::Commanding {
                command,
                sent_at,
                attempts,
                acked,
            } => {
                let done = acked
                    && match command {
                        CMD_DO_SET_MODE => self.gate_open(),
                        _ => self.gate_open() && self.armed(),
                    };
                if done && command == CMD_DO_SET_MODE {
                    handshake.push(self.send(CMD_ARM_DISARM, now, 1));
                } else if done {
                    self.phase = Phase::Flying;
                    handshake.push(Output::Engaged);
                } else if now - sent_at >= self.config.ack_timeout_us {
                    if attempts >= self.config.max_attempts {
                        return self.stop(StopReason::CommandTimeout { command, attempts });
                    }
                    handshake.push(self.send(command, now, attempts + 1));
                }
            }
            _ => {}
        }
        let left = self.phase == Phase::Flying && !(self.gate_open() && self.armed());
        // The heartbeat (when it beats) first, then the handshake's commands, then the
        // motors. Once PX4
        // has left (the gate closed, or a disarm), PX4 flies (or not) by itself: no
        // motors and no NaN that would fight it, just silence.
        let mut out: Vec<Output> = self
            .stream
            .snapshot(
                self.motors_out(),
                false,
                self.gate_open() && !left,
                commands,
                now,
            )
            .into_iter()
            .map(Output::from)
            .collect();
        let after_beat = usize::from(out.first() == Some(&Output::Heartbeat));
        out.splice(after_beat..after_beat, handshake);
        if left {
            let nav_state = self.status.map_or(0, |(_, s)| s.nav_state);
            let allocation_enabled = self.control_mode.is_none_or(|(_, c)| c.allocation_enabled);
            let armed = self.armed();
            self.phase = Phase::Stopped;
            out.push(Output::Stopped(StopReason::Px4Left {
                nav_state,
                allocation_enabled,
                armed,
            }));
        }
        out
    }

    /// Motors flow (the stream's "flying"): the arm step, or flying.
    fn motors_out(&self) -> bool {
        match self.phase {
            Phase::Flying => true,
            Phase::Commanding { command, .. } => command == CMD_ARM_DISARM,
            _ => false,
        }
    }

    fn px4_silent(&self, now: u64) -> Option<StopReason> {
        let since = self.engaged_at?;
        let timeout = self.config.px4_timeout_us;
        // Before a first sample, PX4 gets the timeout from the start of the switch.
        let check = |what, last: Option<u64>| {
            let age_us = now.saturating_sub(last.unwrap_or(since));
            (age_us > timeout).then_some(StopReason::Px4Silent { what, age_us })
        };
        check("vehicle_status", self.status.map(|(t, _)| t))
            .or_else(|| check("vehicle_control_mode", self.control_mode.map(|(t, _)| t)))
    }

    fn send(&mut self, command: u32, now: u64, attempts: u32) -> Output {
        self.phase = Phase::Commanding {
            command,
            sent_at: now,
            attempts,
            acked: false,
        };
        let (param1, param2) = match command {
            CMD_DO_SET_MODE => (MODE_FLAG_CUSTOM, PX4_MAIN_MODE_OFFBOARD),
            _ => (1.0, 0.0),
        };
        Output::Command(Command {
            command,
            param1,
            param2,
            target_system: self.config.target_system,
            target_component: self.config.target_component,
            source_system: self.config.source_system,
            source_component: self.config.source_component,
            from_external: true,
        })
    }

    fn ack(&mut self, ack: Ack) -> Vec<Output> {
        let Phase::Commanding { command, acked, .. } = &mut self.phase else {
            return Vec::new();
        };
        let ours = ack.command == *command
            && ack.target_system == self.config.source_system
            && ack.target_component == self.config.source_component;
        if !ours {
            return Vec::new();
        }
        match ack.result {
            RESULT_ACCEPTED => {
                *acked = true;
                Vec::new()
            }
            // Wait: re-sent on the timeout.
            RESULT_TEMPORARILY_REJECTED | RESULT_IN_PROGRESS => Vec::new(),
            result => {
                let command = *command;
                self.stop(StopReason::CommandRejected { command, result })
            }
        }
    }

    /// The stream's last snapshot (NaN if motors flowed and the gate is open), then
    /// the stop.
    fn stop(&mut self, reason: StopReason) -> Vec<Output> {
        self.phase = Phase::Stopped;
        let mut out: Vec<Output> = self
            .stream
            .snapshot(false, true, self.gate_open(), &[], 0)
            .into_iter()
            .map(Output::from)
            .collect();
        out.push(Output::Stopped(reason));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1000;

    /// A gate on a fake clock, driven in milliseconds.
    struct Bench {
        gate: OffboardGate,
    }

    impl Bench {
        /// A gate whose heartbeat PX4 hears from time 0.
        fn new() -> Self {
            let mut gate =
                OffboardGate::new(GateConfig::default(), MotorMap::new(&[2, 1]).unwrap());
            assert!(gate.handle(Input::HeartbeatMatched(true), 0).is_empty());
            Self { gate }
        }
        fn at(&mut self, ms: u64, input: Input<'_>) -> Vec<Output> {
            self.gate.handle(input, ms * MS)
        }
        fn tick(&mut self, ms: u64) -> Vec<Output> {
            self.at(
                ms,
                Input::Tick {
                    commands: &[0.25, 0.75],
                },
            )
        }
        /// Ticks every 5 ms (200 Hz) over [0, to], all outputs concatenated.
        fn stream(&mut self, to: u64) -> Vec<Output> {
            let mut out = self.tick(0);
            out.extend(self.ticks(0, to));
            out
        }
        /// Ticks every 5 ms (200 Hz) over (from, to], all outputs concatenated.
        fn ticks(&mut self, from: u64, to: u64) -> Vec<Output> {
            (from / 5 + 1..=to / 5)
                .flat_map(|k| self.tick(k * 5))
                .collect()
        }
        fn px4(&mut self, ms: u64, nav_state: u8, allocation_enabled: bool, armed: bool) {
            let arming_state = if armed { wire::ARMING_STATE_ARMED } else { 1 };
            let s = Status {
                timestamp_us: 0,
                nav_state,
                arming_state,
                failsafe: false,
            };
            let c = ControlMode {
                timestamp_us: 0,
                armed,
                offboard_enabled: nav_state == 14,
                allocation_enabled,
            };
            assert!(self.at(ms, Input::Status(s)).is_empty());
            assert!(self.at(ms, Input::ControlMode(c)).is_empty());
        }
        fn ack(&mut self, ms: u64, command: u32, result: u8) -> Vec<Output> {
            self.at(
                ms,
                Input::Ack(Ack {
                    timestamp_us: 0,
                    command,
                    result,
                    target_system: 1,
                    target_component: 191,
                }),
            )
        }
        /// Engage at 0, stream to the switch, PX4 takes offboard and arms: flying at 1030 ms.
        fn fly(&mut self) {
            self.px4(0, 2, true, false); // POSCTL, allocation on, disarmed
            self.at(0, Input::Engage);
            self.stream(1000);
            self.ack(1002, CMD_DO_SET_MODE, 0);
            self.px4(1003, 14, false, false);
            self.ticks(1000, 1005); // sends the arm command
            self.ack(1012, CMD_ARM_DISARM, 0);
            self.px4(1013, 14, false, true);
            let out = self.ticks(1005, 1015);
            assert!(out.contains(&Output::Engaged), "{out:?}");
            assert!(self.gate.flying());
        }
    }

    fn commands(out: &[Output]) -> Vec<(u32, f32, f32)> {
        out.iter()
            .filter_map(|o| match o {
                Output::Command(c) => Some((c.command, c.param1, c.param2)),
                _ => None,
            })
            .collect()
    }

    fn count(out: &[Output], f: impl Fn(&Output) -> bool) -> usize {
        out.iter().filter(|o| f(o)).count()
    }

    #[test]
    fn every_tick_heartbeats_and_nothing_else_beats() {
        let mut b = Bench::new();
        assert_eq!(b.tick(0), vec![Output::Heartbeat]);
        assert!(b.at(1, Input::Engage).is_empty());
        b.px4(2, 2, true, false);
        assert_eq!(b.tick(5), vec![Output::Heartbeat]);
        // No tick for 300 ms: no output at all in between, whatever else arrives.
        b.px4(100, 2, true, false);
        assert!(b.ack(200, CMD_DO_SET_MODE, 0).is_empty());
    }

    #[test]
    fn switches_only_after_a_second_of_stream_at_more_than_2_hz() {
        let mut b = Bench::new();
        b.px4(0, 2, true, false);
        b.at(0, Input::Engage);
        let out = b.stream(995);
        assert!(commands(&out).is_empty(), "too early: {out:?}");
        assert_eq!(count(&out, |o| *o == Output::Heartbeat), 200);
        let out = b.tick(1000);
        assert_eq!(commands(&out), vec![(CMD_DO_SET_MODE, 1.0, 6.0)]);
        let Output::Command(c) = &out[1] else {
            panic!("{out:?}")
        };
        assert!(c.from_external);
        assert_eq!(
            (
                c.target_system,
                c.target_component,
                c.source_system,
                c.source_component
            ),
            (1, 1, 1, 191)
        );
    }

    #[test]
    fn the_stream_counts_only_while_px4s_reader_is_matched() {
        let mut b = Bench::new();
        b.at(0, Input::HeartbeatMatched(false));
        b.px4(0, 2, true, false);
        b.at(0, Input::Engage);
        let out = b.stream(1500);
        assert!(commands(&out).is_empty(), "nobody listens: {out:?}");
        b.at(1502, Input::HeartbeatMatched(true));
        b.px4(1502, 2, true, false);
        assert!(commands(&b.ticks(1500, 2500)).is_empty());
        b.px4(2500, 2, true, false);
        b.at(2501, Input::HeartbeatMatched(true)); // a second match does not restart it
        assert_eq!(commands(&b.tick(2505)), vec![(CMD_DO_SET_MODE, 1.0, 6.0)]);
    }

    #[test]
    fn a_gap_above_500_ms_restarts_the_stream_before_the_switch() {
        let mut b = Bench::new();
        b.px4(0, 2, true, false);
        b.at(0, Input::Engage);
        b.stream(400);
        b.tick(901); // 501 ms gap: the stream starts again at 901
        b.px4(901, 2, true, false);
        let out: Vec<_> = (0..=198).flat_map(|k| b.tick(901 + 5 * k)).collect();
        assert!(commands(&out).is_empty(), "{out:?}");
        assert_eq!(commands(&b.tick(1901)), vec![(CMD_DO_SET_MODE, 1.0, 6.0)]);
    }

    #[test]
    fn full_handshake_then_motors_in_the_mapped_slots() {
        let mut b = Bench::new();
        b.fly();
        let out = b.tick(1020);
        let Some(&Output::Motors(m)) = out.last() else {
            panic!("{out:?}")
        };
        assert!(out[..out.len() - 1].iter().all(|o| *o == Output::Heartbeat));
        assert_eq!(
            (m[0], m[1]),
            (0.75, 0.25),
            "robot 0 on Motor 2, robot 1 on Motor 1"
        );
        assert!(m[2..].iter().all(|x| x.is_nan()));
    }

    #[test]
    fn no_motors_before_offboard_and_allocation_off() {
        let mut b = Bench::new();
        b.px4(0, 2, true, false);
        b.at(0, Input::Engage);
        let out = b.stream(1000);
        b.ack(1002, CMD_DO_SET_MODE, 0);
        // Offboard, but allocation still on: neither the arm command nor motors.
        b.px4(1003, 14, true, false);
        let out2 = b.ticks(1000, 1100);
        assert!(
            out.iter()
                .chain(&out2)
                .all(|o| !matches!(o, Output::Motors(_)))
        );
        assert!(commands(&out2).is_empty(), "{out2:?}");
        b.px4(1101, 14, false, false);
        let out = b.tick(1105);
        assert_eq!(commands(&out), vec![(CMD_ARM_DISARM, 1.0, 0.0)]);
        assert!(
            matches!(out.last(), Some(Output::Motors(_))),
            "motors once the gate is open: {out:?}"
        );
    }

    #[test]
    fn an_unanswered_command_is_resent_then_given_up() {
        let mut b = Bench::new();
        b.px4(0, 2, true, false);
        b.at(0, Input::Engage);
        b.stream(1000); // attempt 1 at 1000
        let mut sends = vec![1000];
        let mut stopped = None;
        for k in 201..=800 {
            let t = k * 5;
            if k % 50 == 0 {
                b.px4(t, 2, true, false); // PX4 alive, but never switches
            }
            for o in b.tick(t) {
                match o {
                    Output::Command(c) if c.command == CMD_DO_SET_MODE => sends.push(t),
                    Output::Stopped(r) => stopped = Some((t, r)),
                    _ => {}
                }
            }
        }
        assert_eq!(sends, vec![1000, 1500, 2000, 2500, 3000]);
        assert_eq!(
            stopped,
            Some((
                3500,
                StopReason::CommandTimeout {
                    command: CMD_DO_SET_MODE,
                    attempts: 5
                }
            ))
        );
        assert!(b.tick(3505).is_empty(), "no heartbeat after the stop");
    }

    #[test]
    fn a_denied_command_stops_and_foreign_acks_are_ignored() {
        let mut b = Bench::new();
        b.px4(0, 2, true, false);
        b.at(0, Input::Engage);
        b.stream(1000);
        // An ack for another component's command, and a temporary rejection: no effect.
        let other = Ack {
            timestamp_us: 0,
            command: CMD_DO_SET_MODE,
            result: 2,
            target_system: 255,
            target_component: 190,
        };
        assert!(b.at(1001, Input::Ack(other)).is_empty());
        assert!(b.ack(1002, CMD_DO_SET_MODE, 1).is_empty());
        assert!(!b.gate.stopped());
        let out = b.ack(1003, CMD_DO_SET_MODE, 2);
        assert_eq!(
            out,
            vec![Output::Stopped(StopReason::CommandRejected {
                command: CMD_DO_SET_MODE,
                result: 2
            })]
        );
    }

    #[test]
    fn a_fault_sends_nan_once_then_silence() {
        let mut b = Bench::new();
        b.fly();
        let out = b.at(1021, Input::Fault("mocap lost"));
        assert_eq!(out.len(), 2, "{out:?}");
        let Output::Motors(m) = out[0] else {
            panic!("{out:?}")
        };
        assert!(m.iter().all(|x| x.is_nan()));
        assert_eq!(
            out[1],
            Output::Stopped(StopReason::Fault("mocap lost".into()))
        );
        assert!(b.tick(1025).is_empty());
        assert!(b.at(1026, Input::Engage).is_empty());
    }

    #[test]
    fn a_bad_command_is_a_fault() {
        let mut b = Bench::new();
        b.fly();
        let out = b.at(
            1020,
            Input::Tick {
                commands: &[0.5, f32::INFINITY],
            },
        );
        assert!(
            matches!(out[0], Output::Motors(m) if m.iter().all(|x| x.is_nan())),
            "{out:?}"
        );
        assert!(matches!(
            out[1],
            Output::Stopped(StopReason::Motors(MotorError::NotFinite { robot: 1, .. }))
        ));
    }

    #[test]
    fn a_stalled_loop_stops_at_its_next_tick() {
        let mut b = Bench::new();
        b.fly();
        b.px4(1400, 14, false, true);
        let out = b.tick(1516); // 501 ms after the tick at 1015
        assert!(
            matches!(out[0], Output::Motors(m) if m.iter().all(|x| x.is_nan())),
            "{out:?}"
        );
        assert_eq!(
            out[1],
            Output::Stopped(StopReason::LoopStalled { gap_us: 501_000 })
        );
    }

    #[test]
    fn px4_leaving_offboard_stops_without_fighting_it() {
        let mut b = Bench::new();
        b.fly();
        b.px4(1021, 4, true, true); // PX4's failsafe took over: AUTO_LOITER, allocation on
        let out = b.tick(1025);
        let stopped = Output::Stopped(StopReason::Px4Left {
            nav_state: 4,
            allocation_enabled: true,
            armed: true,
        });
        assert_eq!(out.last(), Some(&stopped), "{out:?}");
        assert!(
            out[..out.len() - 1].iter().all(|o| *o == Output::Heartbeat),
            "no motors and no NaN that would fight PX4: {out:?}"
        );
        assert!(b.tick(1030).is_empty());
    }

    #[test]
    fn a_disarm_by_px4_stops() {
        let mut b = Bench::new();
        b.fly();
        b.px4(1021, 14, false, false);
        let out = b.tick(1025);
        assert!(
            matches!(
                out.last(),
                Some(Output::Stopped(StopReason::Px4Left { armed: false, .. }))
            ),
            "{out:?}"
        );
    }

    #[test]
    fn px4_going_silent_stops() {
        let mut b = Bench::new();
        b.fly(); // last PX4 samples at 1013
        let out = b.ticks(1015, 2510);
        assert!(
            !out.iter().any(|o| matches!(o, Output::Stopped(_))),
            "1.5 s is still fine"
        );
        let out = b.tick(2515);
        assert!(
            matches!(out[0], Output::Motors(m) if m.iter().all(|x| x.is_nan())),
            "{out:?}"
        );
        assert_eq!(
            out[1],
            Output::Stopped(StopReason::Px4Silent {
                what: "vehicle_status",
                age_us: 1_502_000
            })
        );
    }
}
