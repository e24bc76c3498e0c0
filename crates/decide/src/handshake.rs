//! The offboard/arm handshake with PX4 and the disarm that follows a flight (docs/daemon.md).
//! Pure: the core feeds it the instant and PX4's COMMAND_ACKs and does what the returned
//! [`Step`] says; nothing here sends or reads a clock.
//!
//! | step       | sent                        | next on ACCEPTED | retried                              |
//! |------------|-----------------------------|------------------|--------------------------------------|
//! | `Warmup`   | nothing (motor stream runs) | `SetMode` after `warmup` of stream | fails after `warmup + step_timeout` without a stream |
//! | `SetMode`  | MAV_CMD_DO_SET_MODE offboard | `Arm`           | no ACK in `step_timeout`, or a refusal (after `step_timeout / 4`), up to `attempts` |
//! | `Arm`      | MAV_CMD_COMPONENT_ARM_DISARM | done (flying)   | the same                             |
//!
//! IN_PROGRESS restarts the attempt's timeout without counting an attempt.

use std::time::Instant;

use link::{Command, CommandResult, Endpoint};

use crate::options::HandshakeOptions;

/// Where the handshake stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HsStep {
    /// Waiting until the motor stream has run for `warmup`.
    Warmup,
    /// MAV_CMD_DO_SET_MODE (offboard) sent.
    SetMode,
    /// MAV_CMD_COMPONENT_ARM_DISARM (arm) sent.
    Arm,
}

impl HsStep {
    pub fn name(self) -> &'static str {
        match self {
            HsStep::Warmup => "motor stream warm-up",
            HsStep::SetMode => "DO_SET_MODE offboard",
            HsStep::Arm => "ARM",
        }
    }

    /// The command of this step and the id its ACK carries.
    fn command(self) -> Option<Command> {
        match self {
            HsStep::Warmup => None,
            HsStep::SetMode => Some(Command::SetOffboard),
            HsStep::Arm => Some(Command::Arm(true)),
        }
    }
}

/// What the core must do after a handshake call.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Nothing yet.
    Wait,
    /// Send this command to PX4 (attempt `attempt` of the current step).
    Send { command: Command, attempt: u32 },
    /// PX4 refused attempt `attempt` of the current step; it is retried after a quarter
    /// of `step_timeout`.
    Refused { result: CommandResult, attempt: u32 },
    /// PX4 accepted the arm: the team flies.
    Armed,
    /// The arm request failed, for this reason.
    Failed(String),
}

/// One arm request in progress.
#[derive(Debug, Clone, Copy)]
pub struct Handshake {
    /// Who asked (link, ground station): gets the final COMMAND_ACK.
    pub requester: (usize, Endpoint),
    step: HsStep,
    attempt: u32,
    sent: Option<Instant>,
    retry_at: Option<Instant>,
    started: Instant,
}

impl Handshake {
    pub fn start(requester: (usize, Endpoint), now: Instant) -> Self {
        Self {
            requester,
            step: HsStep::Warmup,
            attempt: 0,
            sent: None,
            retry_at: None,
            started: now,
        }
    }

    pub fn step(&self) -> HsStep {
        self.step
    }

    fn send(&mut self, now: Instant) -> Step {
        self.attempt += 1;
        self.sent = Some(now);
        self.retry_at = None;
        match self.step.command() {
            Some(command) => Step::Send {
                command,
                attempt: self.attempt,
            },
            None => Step::Wait,
        }
    }

    /// Time passes: the warm-up ends (`stream_since`: when the motor stream to PX4
    /// started), or an attempt times out.
    pub fn poll(
        &mut self,
        now: Instant,
        stream_since: Option<Instant>,
        o: &HandshakeOptions,
    ) -> Step {
        match self.step {
            HsStep::Warmup => {
                if stream_since.is_some_and(|t| now.saturating_duration_since(t) >= o.warmup) {
                    self.step = HsStep::SetMode;
                    self.send(now)
                } else if now.saturating_duration_since(self.started) > o.warmup + o.step_timeout {
                    Step::Failed("motor stream to PX4 did not start".into())
                } else {
                    Step::Wait
                }
            }
            HsStep::SetMode | HsStep::Arm => {
                let due = match (self.retry_at, self.sent) {
                    (Some(at), _) => now >= at,
                    (None, Some(sent)) => now.saturating_duration_since(sent) >= o.step_timeout,
                    (None, None) => true,
                };
                if !due {
                    Step::Wait
                } else if self.attempt < o.attempts {
                    self.send(now)
                } else {
                    Step::Failed(format!(
                        "no ACK from PX4 for {} after {} attempts",
                        self.step.name(),
                        self.attempt
                    ))
                }
            }
        }
    }

    /// PX4's COMMAND_ACK for `command`. An ACK for another command than the current
    /// step's is ignored.
    pub fn on_ack(
        &mut self,
        command: u16,
        result: CommandResult,
        now: Instant,
        o: &HandshakeOptions,
    ) -> Step {
        if self.step.command().map(|c| c.id()) != Some(command) {
            return Step::Wait;
        }
        match result {
            CommandResult::Accepted => match self.step {
                HsStep::SetMode => {
                    self.step = HsStep::Arm;
                    self.attempt = 0;
                    self.send(now)
                }
                _ => Step::Armed,
            },
            CommandResult::InProgress => {
                self.sent = Some(now);
                Step::Wait
            }
            other if self.attempt < o.attempts => {
                self.sent = None;
                self.retry_at = Some(now + o.step_timeout / 4);
                Step::Refused {
                    result: other,
                    attempt: self.attempt,
                }
            }
            other => Step::Failed(format!("PX4 answered {other:?} to {}", self.step.name())),
        }
    }
}

/// What the core must do about a pending disarm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DisarmStep {
    Wait,
    /// Send the disarm again.
    Resend,
    /// PX4 never acknowledged: give up (the core warns).
    GiveUp,
}

/// A disarm sent to PX4 and not yet acknowledged.
#[derive(Debug, Clone, Copy)]
pub struct Disarm {
    attempt: u32,
    sent: Instant,
}

impl Disarm {
    /// The first disarm was sent at `now`.
    pub fn sent(now: Instant) -> Self {
        Self {
            attempt: 1,
            sent: now,
        }
    }

    /// `px4_known`: there is a PX4 to resend to.
    pub fn poll(&mut self, now: Instant, px4_known: bool, o: &HandshakeOptions) -> DisarmStep {
        if now.saturating_duration_since(self.sent) < o.step_timeout {
            DisarmStep::Wait
        } else if px4_known && self.attempt < o.attempts {
            self.attempt += 1;
            self.sent = now;
            DisarmStep::Resend
        } else {
            DisarmStep::GiveUp
        }
    }
}
