//! The flight's timeline for summary.json and the figures' event markers: the scripted
//! moments of a scenario (u0 latch, each new target, mass and COM changes, robot failures
//! and repairs) and the crash, in time order.

use serde::{Deserialize, Serialize};
use sim::Crash;

use crate::file::{EventSpec, ScenarioFile};

/// One moment of the flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimelineEvent {
    /// Flight time [s].
    pub t_s: f64,
    /// What happened, short ("u0 latch", "target (3, 0, 2) m", "robot 7 fails").
    pub what: String,
}

fn event(t_s: f64, what: String) -> TimelineEvent {
    TimelineEvent { t_s, what }
}

/// The scripted events of `file` up to its duration, then the crash if there was one.
pub fn timeline(file: &ScenarioFile, crash: Option<Crash>) -> Vec<TimelineEvent> {
    let s = &file.scenario;
    let mut out = Vec::new();
    if let Some(t) = s.u0_latch_time {
        out.push(event(t, "u0 latch".into()));
    }
    // The first reference is where the flight starts, not a new target.
    for r in s.references.iter().skip(1) {
        let [x, y, z] = r.position;
        out.push(event(r.time, format!("target ({x}, {y}, {z}) m")));
    }
    for e in &s.events {
        let what = match e {
            EventSpec::Mass { mass, .. } => format!("mass {mass} kg"),
            EventSpec::Com { com: [x, y], .. } => format!("COM ({x}, {y}) m"),
            EventSpec::Failure { robot, .. } => format!("robot {robot} fails"),
            EventSpec::Restore { robot, .. } => format!("robot {robot} restored"),
        };
        out.push(event(e.time(), what));
    }
    out.retain(|e| e.t_s <= s.duration);
    out.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    if let Some(c) = crash {
        out.push(event(c.time, format!("crash ({:?})", c.reason)));
    }
    out
}
