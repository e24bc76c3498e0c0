//! What a run leaves behind: the per-tick time series and the summary (summary.json).

use std::io::Write;

use serde::Serialize;
use sim::{Crash, metrics};
use team::Team;

use crate::controllers::{ControllerKind, Internals};
use crate::file::{EventSpec, ReferencePoint, ScenarioFile, StepAxis};
use crate::timeline::{TimelineEvent, timeline};

/// One control tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub t: f64,
    /// Body reference point, world [m].
    pub position: [f64; 3],
    /// Roll, pitch, yaw [rad].
    pub euler: [f64; 3],
    pub reference: [f64; 3],
    pub reference_yaw: f64,
    /// Commanded thrust per robot [N].
    pub thrust: Vec<f64>,
    /// VG-ASSC eta and phi per robot (zero for the PID).
    pub eta: Vec<f64>,
    pub phi: Vec<f64>,
}

impl Sample {
    pub fn new(
        t: f64,
        m: &sim::Measurement,
        r: &ReferencePoint,
        thrust: &[f64],
        internals: Internals<'_>,
    ) -> Self {
        let n = thrust.len();
        Self {
            t,
            position: m.position.into(),
            euler: m.euler.into(),
            reference: r.position,
            reference_yaw: r.yaw,
            thrust: thrust.to_vec(),
            eta: (0..n).map(|j| internals.robot(j).eta).collect(),
            phi: (0..n).map(|j| internals.robot(j).phi).collect(),
        }
    }
}

/// Rise times of a step scenario [s] (10 %-90 % rule of the appendix); only the stepped axis is set.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RiseTimes {
    pub x: Option<f64>,
    pub y: Option<f64>,
    pub z: Option<f64>,
    pub psi: Option<f64>,
}

/// summary.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub team: String,
    pub controller: ControllerKind,
    pub duration_s: f64,
    pub survived: bool,
    pub crash_time_s: Option<f64>,
    pub crash_reason: Option<String>,
    /// Only for step scenarios.
    pub rise_time_s: Option<RiseTimes>,
    /// Only for step scenarios: the largest excursion past the new reference after the
    /// step, as a fraction of the step (0 when the response never passes it).
    pub overshoot: Option<f64>,
    /// Largest |p - p_ref| between the first mass/COM event and the first failure [m].
    pub max_position_error_after_fluctuation_m: Option<f64>,
    /// Largest |p - p_ref| from the first failure to the end [m].
    pub max_position_error_after_failure_m: Option<f64>,
    /// |p - p_ref| at the last sample [m].
    pub final_position_error_m: Option<f64>,
    /// |psi - psi_ref| at the last sample [rad].
    pub final_yaw_error_rad: Option<f64>,
    /// Largest commanded thrust relative to each robot's maximum over the run.
    pub peak_thrust_ratio: f64,
    /// The scripted events and the crash, in time order (the figures mark them).
    pub events: Vec<TimelineEvent>,
}

fn error_between(samples: &[Sample], from: f64, to: f64) -> Option<f64> {
    samples
        .iter()
        .filter(|s| s.t >= from && s.t < to)
        .map(|s| {
            let d: f64 = (0..3)
                .map(|k| (s.position[k] - s.reference[k]).powi(2))
                .sum();
            d.sqrt()
        })
        .reduce(f64::max)
}

pub fn summarize(
    file: &ScenarioFile,
    team: &Team,
    controller: ControllerKind,
    samples: &[Sample],
    crash: Option<Crash>,
) -> Summary {
    let s = &file.scenario;
    let fluct = s
        .events
        .iter()
        .filter(|e| matches!(e, EventSpec::Mass { .. } | EventSpec::Com { .. }))
        .map(EventSpec::time)
        .reduce(f64::min);
    let failure = s
        .events
        .iter()
        .filter(|e| matches!(e, EventSpec::Failure { .. }))
        .map(EventSpec::time)
        .reduce(f64::min);
    let end = f64::INFINITY;
    let last = samples.last();
    let step_response = s.step.map(|step| {
        let before = file.reference_at(step.time - 1e-9);
        let after = file.reference_at(step.time);
        let window: Vec<&Sample> = samples.iter().filter(|x| x.t >= step.time).collect();
        let t: Vec<f64> = window.iter().map(|x| x.t).collect();
        let (y, y0, y1): (Vec<f64>, f64, f64) = match step.axis {
            StepAxis::X => (
                window.iter().map(|x| x.position[0]).collect(),
                before.position[0],
                after.position[0],
            ),
            StepAxis::Y => (
                window.iter().map(|x| x.position[1]).collect(),
                before.position[1],
                after.position[1],
            ),
            StepAxis::Z => (
                window.iter().map(|x| x.position[2]).collect(),
                before.position[2],
                after.position[2],
            ),
            StepAxis::Psi => (
                window.iter().map(|x| x.euler[2]).collect(),
                before.yaw,
                after.yaw,
            ),
        };
        let rise = metrics::rise_time(&t, &y, y0, y1);
        let mut r = RiseTimes::default();
        match step.axis {
            StepAxis::X => r.x = rise,
            StepAxis::Y => r.y = rise,
            StepAxis::Z => r.z = rise,
            StepAxis::Psi => r.psi = rise,
        }
        let past = y
            .iter()
            .map(|v| (v - y1) * (y1 - y0).signum())
            .fold(0.0, f64::max);
        (r, past / (y1 - y0).abs())
    });
    let (rise_time_s, overshoot) = match step_response {
        Some((r, o)) => (Some(r), Some(o)),
        None => (None, None),
    };
    let peak_thrust_ratio = samples
        .iter()
        .flat_map(|x| {
            x.thrust
                .iter()
                .zip(&team.robots)
                .map(|(u, r)| u / r.kind.max_thrust)
        })
        .fold(0.0, f64::max);
    Summary {
        scenario: s.name.clone(),
        team: team.config.name.clone(),
        controller,
        duration_s: last.map_or(0.0, |x| x.t),
        survived: crash.is_none(),
        crash_time_s: crash.map(|c| c.time),
        crash_reason: crash.map(|c| format!("{:?}", c.reason)),
        rise_time_s,
        overshoot,
        max_position_error_after_fluctuation_m: fluct
            .and_then(|tc| error_between(samples, tc, failure.unwrap_or(end))),
        max_position_error_after_failure_m: failure.and_then(|tf| error_between(samples, tf, end)),
        final_position_error_m: last
            .map(|x| error_between(std::slice::from_ref(x), x.t, end).unwrap_or(0.0)),
        final_yaw_error_rad: last.map(|x| (x.euler[2] - x.reference_yaw).abs()),
        peak_thrust_ratio,
        events: timeline(file, crash),
    }
}

/// Writes timeseries.csv: time, position, attitude, reference, then thrust, phi and eta per robot.
pub fn write_timeseries(mut w: impl Write, team: &Team, samples: &[Sample]) -> std::io::Result<()> {
    write!(w, "t,x,y,z,roll,pitch,yaw,x_ref,y_ref,z_ref,yaw_ref")?;
    for field in ["thrust", "phi", "eta"] {
        for r in &team.robots {
            write!(w, ",{field}_{}", r.id)?;
        }
    }
    writeln!(w)?;
    for s in samples {
        write!(w, "{:.3}", s.t)?;
        for v in s.position.iter().chain(&s.euler).chain(&s.reference) {
            write!(w, ",{v:.6}")?;
        }
        write!(w, ",{:.6}", s.reference_yaw)?;
        for v in s.thrust.iter().chain(&s.phi).chain(&s.eta) {
            write!(w, ",{v:.6}")?;
        }
        writeln!(w)?;
    }
    Ok(())
}
