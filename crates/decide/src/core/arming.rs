//! Arming and stopping the motors: the offboard/arm handshake driven by `handshake.rs`,
//! the disarm and its retries, and the safe state (motors 0, PX4 disarmed).

use std::time::Instant;

use link::{Addressed, Command, CommandAck, CommandResult, Endpoint, Severity};

use super::{Core, Level, ids, lock};
use crate::failsafe::Rule;
use crate::handshake::{Disarm, DisarmStep, Handshake, Step};

impl Core {
    // ---- handshake ------------------------------------------------------------------

    pub(super) fn arm_request(&mut self, link: usize, from: Endpoint, now: Instant) {
        let id = link::MAV_CMD_COMPONENT_ARM_DISARM;
        if self.flying {
            self.ack(link, from, id, CommandResult::Accepted);
            return;
        }
        if self.handshake.is_some() {
            self.ack(link, from, id, CommandResult::InProgress);
            return;
        }
        let refuse = if self.stop_requested.is_some() {
            Some("arm refused: the daemon is stopping")
        } else if self.px4.is_none_or(|p| p.lost) {
            Some("arm refused: no PX4 heartbeat")
        } else if !self.pose_ok || self.reference.is_none() {
            Some("arm refused: no current pose (mocap)")
        } else {
            None
        };
        if let Some(text) = refuse {
            self.ack(link, from, id, CommandResult::Failed);
            self.status(Severity::Error, text.into());
            lock(&self.c.metrics).handshakes_failed += 1;
            return;
        }
        self.disarm = None;
        self.handshake = Some(Handshake::start((link, from), now));
        self.status(Severity::Info, "arming: offboard handshake with PX4".into());
        self.poll_handshake(now);
    }

    /// Act on what the handshake says; it stays in progress unless it armed or failed.
    pub(super) fn handshake_step(&mut self, hs: Handshake, step: Step, now: Instant) {
        match step {
            Step::Wait => self.handshake = Some(hs),
            Step::Send { command, attempt } => {
                let text = format!("handshake: {} (attempt {attempt})", hs.step().name());
                self.log(Level::Info, text);
                if let Some(p) = self.px4 {
                    self.send_to_px4(p, command);
                }
                self.handshake = Some(hs);
            }
            Step::Refused { result, attempt } => {
                let text = format!(
                    "handshake: PX4 answered {result:?} to {} (attempt {attempt})",
                    hs.step().name()
                );
                self.log(Level::Warn, text);
                self.handshake = Some(hs);
            }
            Step::Armed => self.complete_handshake(hs, now),
            Step::Failed(why) => self.fail_handshake(hs, &why),
        }
    }

    pub(super) fn poll_handshake(&mut self, now: Instant) {
        let Some(mut hs) = self.handshake.take() else {
            return;
        };
        let step = hs.poll(now, self.stream_since, &self.c.handshake);
        self.handshake_step(hs, step, now);
    }

    pub(super) fn on_ack(&mut self, a: Addressed<CommandAck>, now: Instant) {
        let Some(p) = self.px4 else { return };
        if a.from != p.endpoint {
            return;
        }
        if a.body.command == link::MAV_CMD_COMPONENT_ARM_DISARM && self.disarm.is_some() {
            if a.body.result == CommandResult::Accepted {
                self.disarm = None;
                self.px4_armed_by_us = false;
                self.log(Level::Info, "PX4 acknowledged the disarm".into());
            }
            return;
        }
        let Some(mut hs) = self.handshake.take() else {
            return;
        };
        let step = hs.on_ack(a.body.command, a.body.result, now, &self.c.handshake);
        self.handshake_step(hs, step, now);
    }

    pub(super) fn complete_handshake(&mut self, hs: Handshake, now: Instant) {
        self.flying = true;
        self.hold = false;
        self.stepped_since_arm = false;
        self.armed_at = Some(now);
        self.px4_armed_by_us = true;
        self.c.failsafe.arm();
        lock(&self.c.metrics).handshakes_completed += 1;
        let (link, gcs) = hs.requester;
        self.ack(
            link,
            gcs,
            link::MAV_CMD_COMPONENT_ARM_DISARM,
            CommandResult::Accepted,
        );
        let text = format!("armed in offboard: robots {}", ids(&self.c.hosted_ids));
        self.status(Severity::Info, text);
    }

    pub(super) fn fail_handshake(&mut self, hs: Handshake, why: &str) {
        lock(&self.c.metrics).handshakes_failed += 1;
        let (link, gcs) = hs.requester;
        self.ack(
            link,
            gcs,
            link::MAV_CMD_COMPONENT_ARM_DISARM,
            CommandResult::Failed,
        );
        let text = format!("arm failed at {}: {why}", hs.step().name());
        self.log(Level::Warn, text.clone());
        self.status(Severity::Error, text);
    }

    pub(super) fn disarm_request(&mut self, link: usize, from: Endpoint, now: Instant) {
        if let Some(hs) = self.handshake.take() {
            self.fail_handshake(hs, "cancelled by a disarm");
        }
        self.flying = false;
        self.ack(
            link,
            from,
            link::MAV_CMD_COMPONENT_ARM_DISARM,
            CommandResult::Accepted,
        );
        self.alert(Severity::Info, "disarmed: motors off".into());
        self.start_disarm(now);
    }

    /// The disarm to PX4 carries the force code: the daemon disarms only once it has put
    /// the motors at 0 itself (touchdown, a cut, the operator's disarm), and PX4 refuses a
    /// plain disarm while its land detector says airborne.
    pub(super) fn start_disarm(&mut self, now: Instant) {
        if let Some(p) = self.px4.filter(|p| !p.lost) {
            self.send_to_px4(p, Command::ForceDisarm);
            self.disarm = Some(Disarm::sent(now));
        }
    }

    pub(super) fn poll_disarm(&mut self, now: Instant) {
        let Some(mut d) = self.disarm else { return };
        match d.poll(now, self.px4.is_some(), &self.c.handshake) {
            DisarmStep::Wait => {}
            DisarmStep::Resend => {
                if let Some(p) = self.px4 {
                    self.send_to_px4(p, Command::ForceDisarm);
                }
                self.disarm = Some(d);
            }
            DisarmStep::GiveUp => {
                self.disarm = None;
                self.status(
                    Severity::Warning,
                    "PX4 did not acknowledge the disarm".into(),
                );
            }
        }
    }

    /// Safe state: motors 0 from the next tick, the handshake (if any) failed.
    pub(super) fn stop_flying(&mut self, why: &str, now: Instant) {
        if self.flying {
            self.log(Level::Error, format!("{why}: motors off"));
            self.alert(Severity::Critical, format!("{why}: motors off"));
        }
        self.stop_motors(why, now);
    }

    /// A failsafe cut: its events (which say "motors off") announced, then the safe state.
    pub(super) fn failsafe_cut(&mut self, rule: Rule, now: Instant) {
        self.report_failsafe();
        self.stop_motors(&format!("failsafe {}", rule.name()), now);
    }

    pub(super) fn stop_motors(&mut self, why: &str, now: Instant) {
        if let Some(hs) = self.handshake.take() {
            self.fail_handshake(hs, why);
        }
        if !self.flying {
            return;
        }
        self.flying = false;
        if self.px4_armed_by_us {
            self.start_disarm(now);
        }
    }
}
