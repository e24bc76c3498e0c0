//! The core's answers to the ground station: references, COMMAND_LONG (arm and disarm go
//! on to `arming.rs`), failure injection and the team-wide quadrant check.

use link::{Addressed, Command, CommandResult, Endpoint, ReferenceCmd, Severity};

use super::{Core, Level, LogCause, Output, ids, lock, suppressed};
use crate::failsafe::{Rule, State};
use crate::snapshot::RobotCmd;
use control::Reference;
use std::time::Instant;

impl Core {
    // ---- references and commands ----------------------------------------------------

    pub(super) fn on_reference(&mut self, r: Addressed<ReferenceCmd>, now: Instant) {
        if self.flying && self.c.failsafe.state() == State::Descending {
            let text = format!(
                "reference from {}/{} ignored: failsafe descent",
                r.from.system, r.from.component
            );
            self.log(Level::Warn, text);
            return;
        }
        let yaw = r
            .body
            .yaw
            .or(self.reference.map(|x| x.yaw))
            .or(self.last_yaw)
            .unwrap_or(0.0);
        let p = r.body.position;
        if let Some(more) = self.command_logs.due(LogCause::Reference, now) {
            let text = format!(
                "reference from {}/{}: ({:.3}, {:.3}, {:.3}) m, yaw {yaw:.3} rad{}",
                r.from.system,
                r.from.component,
                p.x,
                p.y,
                p.z,
                suppressed(more)
            );
            self.log(Level::Info, text);
        }
        if self.hold {
            if let Some(more) = self.command_logs.due(LogCause::HeldReference, now) {
                let text = format!(
                    "reference from {}/{} ignored: HOLD (switch to OFFBOARD to fly references){}",
                    r.from.system,
                    r.from.component,
                    suppressed(more)
                );
                self.log(Level::Warn, text);
            }
            return;
        }
        if self.climb.take().is_some() {
            self.log(Level::Info, "take-off ended by a reference".into());
        }
        self.reference = Some(Reference { position: p, yaw });
    }

    pub(super) fn on_command(&mut self, link: usize, cmd: Addressed<Command>, now: Instant) {
        lock(&self.c.metrics).commands += 1;
        let from = cmd.from;
        let id = cmd.body.id();
        if let Some(more) = self.command_logs.due(LogCause::Command(id), now) {
            let text = format!(
                "command {:?} from {}/{} on link {link}{}",
                cmd.body,
                from.system,
                from.component,
                suppressed(more)
            );
            self.log(Level::Info, text);
        }
        match cmd.body {
            Command::Arm(true) => self.arm_request(link, from, now),
            Command::Arm(false) => {
                if !self.refuse_airborne_disarm(link, from) {
                    self.disarm_request(link, from, now);
                }
            }
            Command::ForceDisarm => {
                self.announce_forced_disarm();
                self.disarm_request(link, from, now);
            }
            Command::Land => self.land_request(link, from, id),
            Command::Takeoff { height_mm } => self.takeoff_request(link, from, height_mm, id),
            Command::SetOffboard => self.offboard_request(link, from),
            Command::SetMode { main, sub } => self.mode_request(link, from, main, sub),
            Command::LatchU0 => {
                for robot in 0..self.c.hosted_ids.len() {
                    self.out.push(Output::Robot {
                        robot,
                        cmd: RobotCmd::LatchU0,
                    });
                }
                self.ack(link, from, id, CommandResult::Accepted);
                let text = format!("u0 latched: robots {}", ids(&self.c.hosted_ids));
                self.status(Severity::Info, text);
            }
            Command::InjectFailure { instance, off } => {
                self.inject_failure(link, from, instance, off);
            }
            Command::SetMessageInterval { .. } | Command::Other(_) => {
                self.ack(link, from, id, CommandResult::Unsupported);
            }
        }
    }

    pub(super) fn inject_failure(&mut self, link: usize, from: Endpoint, instance: u32, off: bool) {
        let targets: Vec<usize> = if instance == 0 {
            (0..self.c.hosted_ids.len()).collect()
        } else if let Some(k) = self.c.hosted_ids.iter().position(|&id| id == instance) {
            vec![k]
        } else if self.c.team_ids.contains(&instance) {
            let text = format!("failure injection for robot {instance}: hosted by another daemon");
            self.log(Level::Info, text);
            self.note_team_failures(&[instance], off);
            return; // its daemon answers
        } else {
            let text = format!("failure injection for robot {instance}: not in the team");
            self.log(Level::Warn, text);
            self.ack(
                link,
                from,
                link::MAV_CMD_INJECT_FAILURE,
                CommandResult::Denied,
            );
            return;
        };
        for &k in &targets {
            if off {
                self.failed |= 1 << k;
            } else {
                self.failed &= !(1 << k);
            }
            self.out.push(Output::Robot {
                robot: k,
                cmd: RobotCmd::SetFailed(off),
            });
        }
        self.ack(
            link,
            from,
            link::MAV_CMD_INJECT_FAILURE,
            CommandResult::Accepted,
        );
        let which: Vec<u32> = targets.iter().map(|&k| self.c.hosted_ids[k]).collect();
        let text = if off {
            format!("failure injected: robot {} motor off", ids(&which))
        } else {
            format!("failure cleared: robot {} motor ok", ids(&which))
        };
        self.status(Severity::Warning, text);
        self.note_team_failures(&which, off);
    }

    /// Keep the team-wide failure set; a quadrant with every robot failed triggers the
    /// quadrant-loss rule.
    pub(super) fn note_team_failures(&mut self, ids: &[u32], off: bool) {
        for &id in ids {
            if off {
                self.team_failed.insert(id);
            } else {
                self.team_failed.remove(&id);
            }
        }
        if let (true, Some(q)) = (off, self.lost_quadrant()) {
            let text = format!("every robot of quadrant {q} has failed");
            self.log(Level::Error, text.clone());
            self.alert(Severity::Critical, text);
            if self.flying {
                self.c.failsafe.trigger(Rule::QuadrantFailed);
            }
        }
    }
}
