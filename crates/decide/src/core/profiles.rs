//! Take-off and landing as ground-station commands (docs/safety.md, "Landing and take-off").
//!
//! * MAV_CMD_NAV_LAND while flying: the failsafe's controlled descent under the rule
//!   `land` (x, y and yaw held, the height sinking at `descent_rate` to touchdown), then
//!   the motors stop and PX4 is disarmed, as for any landing. Not flying: DENIED.
//! * MAV_CMD_NAV_TAKEOFF while flying (armed on the ground): the reference climbs from
//!   where it is at `descent_rate` to `ground_z` + the commanded height
//!   ([`DEFAULT_TAKEOFF_HEIGHT_M`] for param7 = NaN) and holds there. Not flying, or
//!   during a descent: DENIED. A reference from the ground station ends the climb.
//! * DISARM while airborne (the payload above `ground_z + land_height`) is DENIED unless
//!   forced (PX4's param2 = 21196): the operator lands first, or says they mean it.

use control::Reference;
use link::{CommandResult, Endpoint, Severity};

use super::{Core, Level, lock};
use crate::failsafe::{Rule, State};

/// Height of a take-off with no height given (param7 = NaN) above `ground_z` [m].
pub const DEFAULT_TAKEOFF_HEIGHT_M: f64 = 2.0;

/// A take-off in progress: the reference's height ramps from `from.position.z` to `to_z`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Climb {
    from: Reference,
    to_z: f64,
    started_us: Option<u64>,
}

impl Climb {
    /// The reference at tick time `t_us` (the first tick fixes the start) and whether the
    /// climb is over.
    fn at(&mut self, t_us: u64, rate: f64) -> (Reference, bool) {
        let start = *self.started_us.get_or_insert(t_us);
        let t = t_us.saturating_sub(start) as f64 * 1e-6;
        let mut r = self.from;
        let dz = self.to_z - self.from.position.z;
        let climbed = (rate * t).min(dz.abs());
        r.position.z = self.from.position.z + climbed.copysign(dz);
        (r, climbed >= dz.abs())
    }
}

impl Core {
    /// The payload is off the floor: above `ground_z + land_height` (or no pose yet).
    pub(super) fn airborne(&self) -> bool {
        let c = self.c.failsafe.config();
        self.flying && self.last_z.is_none_or(|z| z > c.ground_z + c.land_height)
    }

    /// MAV_CMD_NAV_LAND, or DO_SET_MODE to AUTO/LAND (`id` is the one answered).
    pub(super) fn land_request(&mut self, link: usize, from: Endpoint, id: u16) {
        if !self.flying {
            self.ack(link, from, id, CommandResult::Denied);
            self.status(Severity::Warning, "land refused: not flying".into());
            return;
        }
        self.ack(link, from, id, CommandResult::Accepted);
        if self.c.failsafe.state() == State::Descending {
            return; // already coming down
        }
        self.climb = None;
        self.hold = false;
        let c = self.c.failsafe.config();
        let text = format!(
            "landing: descent at {:.2} m/s to z {:.2} m, then disarm",
            c.descent_rate, c.ground_z
        );
        self.log(Level::Info, text.clone());
        self.status(Severity::Notice, text);
        self.c.failsafe.trigger(Rule::Land);
    }

    /// MAV_CMD_NAV_TAKEOFF, or DO_SET_MODE to AUTO/TAKEOFF (`id` is the one answered).
    pub(super) fn takeoff_request(
        &mut self,
        link: usize,
        from: Endpoint,
        height_mm: Option<u32>,
        id: u16,
    ) {
        let refuse = if !self.flying {
            Some("take-off refused: arm first")
        } else if self.c.failsafe.state() == State::Descending {
            Some("take-off refused: descending")
        } else {
            None
        };
        let (Some(r), None) = (self.reference, refuse) else {
            self.ack(link, from, id, CommandResult::Denied);
            let text = refuse.unwrap_or("take-off refused: no reference");
            self.status(Severity::Warning, text.into());
            return;
        };
        let c = self.c.failsafe.config();
        let height = height_mm.map_or(DEFAULT_TAKEOFF_HEIGHT_M, |mm| f64::from(mm) * 1e-3);
        let to_z = c.ground_z + height;
        let text = format!(
            "take-off: climbing at {:.2} m/s from z {:.2} m to z {to_z:.2} m",
            c.descent_rate, r.position.z
        );
        self.climb = Some(Climb {
            from: r,
            to_z,
            started_us: None,
        });
        self.hold = false;
        self.ack(link, from, id, CommandResult::Accepted);
        self.log(Level::Info, text.clone());
        self.status(Severity::Notice, text);
    }

    /// MAV_CMD_DO_SET_MODE to OFFBOARD from a ground station: while flying, the team flies
    /// the ground station's references again (after HOLD); on the ground PX4 would refuse
    /// it for want of an offboard signal, and so does the daemon: arm first.
    pub(super) fn offboard_request(&mut self, link: usize, from: Endpoint) {
        let id = link::MAV_CMD_DO_SET_MODE;
        if !self.flying {
            self.ack(link, from, id, CommandResult::TemporarilyRejected);
            self.status(Severity::Warning, "offboard refused: arm first".into());
            return;
        }
        self.ack(link, from, id, CommandResult::Accepted);
        if self.hold {
            self.hold = false;
            self.status(
                Severity::Info,
                "mode Offboard: flying the references".into(),
            );
        }
    }

    /// MAV_CMD_DO_SET_MODE to a PX4 mode other than OFFBOARD: LAND and TAKEOFF as
    /// NAV_LAND and NAV_TAKEOFF, HOLD holds; anything else is not a mode of the team
    /// controller (UNSUPPORTED, naming it).
    pub(super) fn mode_request(&mut self, link: usize, from: Endpoint, main: u8, sub: u8) {
        let id = link::MAV_CMD_DO_SET_MODE;
        match (main, sub) {
            (link::PX4_MAIN_MODE_AUTO, link::PX4_SUB_MODE_AUTO_LAND) => {
                self.land_request(link, from, id)
            }
            (link::PX4_MAIN_MODE_AUTO, link::PX4_SUB_MODE_AUTO_TAKEOFF) => {
                self.takeoff_request(link, from, None, id)
            }
            (link::PX4_MAIN_MODE_AUTO, link::PX4_SUB_MODE_AUTO_LOITER) => {
                self.hold_request(link, from)
            }
            _ => {
                self.ack(link, from, id, CommandResult::Unsupported);
                let name = link::px4_mode_name(main, sub).unwrap_or("unknown");
                let text = format!(
                    "mode {name} ({main}/{sub}) refused: the team controller flies Offboard, \
                     Hold, Takeoff and Land"
                );
                self.status(Severity::Warning, text);
            }
        }
    }

    /// HOLD: the team holds where it is (the last pose, its yaw), the climb (if any) ends
    /// there, references are ignored until OFFBOARD. On the ground it changes nothing
    /// (the idle team is in HOLD); during a descent it is refused (the landing or the
    /// failsafe goes on).
    fn hold_request(&mut self, link: usize, from: Endpoint) {
        let id = link::MAV_CMD_DO_SET_MODE;
        if !self.flying {
            self.ack(link, from, id, CommandResult::Accepted);
            return;
        }
        let Some(here) = self
            .last_pose
            .filter(|_| self.c.failsafe.state() != State::Descending)
        else {
            self.ack(link, from, id, CommandResult::TemporarilyRejected);
            self.status(Severity::Warning, "hold refused: descending".into());
            return;
        };
        self.ack(link, from, id, CommandResult::Accepted);
        self.climb = None;
        self.hold = true;
        self.reference = Some(here);
        let p = here.position;
        let text = format!(
            "mode Hold: holding at ({:.2}, {:.2}, {:.2}) m",
            p.x, p.y, p.z
        );
        self.log(Level::Info, text.clone());
        self.status(Severity::Notice, text);
    }

    /// PX4's (main, sub) mode of what the team controller does, for the heartbeat:
    /// Land while descending (the operator's landing or a failsafe), Takeoff while
    /// climbing, Hold in HOLD and on the ground, Offboard while flying the references.
    pub(super) fn px4_mode(&self) -> (u8, u8) {
        use link::{PX4_MAIN_MODE_AUTO as AUTO, PX4_SUB_MODE_AUTO_LOITER as HOLD};
        if !self.flying {
            (AUTO, HOLD)
        } else if self.c.failsafe.state() == State::Descending {
            (AUTO, link::PX4_SUB_MODE_AUTO_LAND)
        } else if self.climb.is_some() {
            (AUTO, link::PX4_SUB_MODE_AUTO_TAKEOFF)
        } else if self.hold {
            (AUTO, HOLD)
        } else {
            (link::PX4_MAIN_MODE_OFFBOARD, 0)
        }
    }

    /// The operator's reference of this tick: the climb's while one runs.
    pub(super) fn climb_reference(&mut self, t_us: u64, operator: Reference) -> Reference {
        let Some(climb) = &mut self.climb else {
            return operator;
        };
        let (r, done) = climb.at(t_us, self.c.failsafe.config().descent_rate);
        if done {
            self.climb = None;
            self.reference = Some(r);
            let text = format!("take-off: at z {:.2} m", r.position.z);
            self.log(Level::Info, text.clone());
            self.status(Severity::Notice, text);
        }
        r
    }

    /// DISARM in the air without the force flag: refused, the team keeps flying.
    pub(super) fn refuse_airborne_disarm(&mut self, link: usize, from: Endpoint) -> bool {
        if !self.airborne() {
            return false;
        }
        lock(&self.c.metrics).disarms_refused += 1;
        self.ack(
            link,
            from,
            link::MAV_CMD_COMPONENT_ARM_DISARM,
            CommandResult::Denied,
        );
        let text = format!(
            "disarm refused: airborne at z {}; land first (MAV_CMD_NAV_LAND) or force it (param2 21196)",
            self.last_z
                .map_or("unknown".into(), |z| format!("{z:.2} m"))
        );
        self.log(Level::Warn, text.clone());
        self.status(Severity::Warning, text);
        true
    }

    /// A forced DISARM in the air: the payload falls; say so to everyone.
    pub(super) fn announce_forced_disarm(&mut self) {
        if self.airborne() {
            let text = "forced disarm in the air: motors off".to_string();
            self.log(Level::Error, text.clone());
            self.alert(Severity::Critical, text);
        }
    }
}
