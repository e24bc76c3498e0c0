//! Scenario files (TOML, under `sitl/scenarios/`): which team flies, from where, which
//! references it is given when, and which events hit it. The in-process simulator and the
//! SITL shim read the same files.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    /// Team config, relative to the scenario file.
    pub team: PathBuf,
    /// Gain file, relative to the scenario file; default: the team file with `.gains.toml`.
    #[serde(default)]
    pub gains: Option<PathBuf>,
    /// Flight length [s].
    pub duration: f64,
    pub initial: Initial,
    /// When the robots latch their hover thrust u0 (sec. 5.1: 18 s); none: never.
    #[serde(default)]
    pub u0_latch_time: Option<f64>,
    /// Piecewise-constant references, in time order; the first must be at t = 0.
    #[serde(rename = "reference")]
    pub references: Vec<ReferencePoint>,
    /// Disturbances: mass and COM changes, robot failures.
    #[serde(rename = "event", default)]
    pub events: Vec<EventSpec>,
    /// Ground and platforms the payload can rest on; none: altitude < 0 is a crash (sec. 5.1).
    #[serde(default)]
    pub contact: Option<ContactSpec>,
    /// When this is a step-response scenario: the axis whose rise time is measured.
    #[serde(default)]
    pub step: Option<StepSpec>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    /// Position of the body reference point, world frame (x forward, y left, z up) [m].
    pub position: [f64; 3],
    #[serde(default)]
    pub yaw: f64,
    /// Actual mass at the start [kg] (the design knows only the range).
    pub mass: f64,
    /// Actual COM (x, y) in the body frame at the start [m].
    #[serde(default)]
    pub com: [f64; 2],
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferencePoint {
    pub time: f64,
    pub position: [f64; 3],
    #[serde(default)]
    pub yaw: f64,
}

/// One disturbance at a given time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EventSpec {
    /// The total mass becomes `mass` [kg].
    Mass { time: f64, mass: f64 },
    /// The COM moves to (x, y) in the body frame [m].
    Com { time: f64, com: [f64; 2] },
    /// Robot `robot` (its id) stops producing thrust.
    Failure { time: f64, robot: u32 },
    /// Robot `robot` works again.
    Restore { time: f64, robot: u32 },
}

impl EventSpec {
    pub fn time(&self) -> f64 {
        match self {
            Self::Mass { time, .. }
            | Self::Com { time, .. }
            | Self::Failure { time, .. }
            | Self::Restore { time, .. } => *time,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// Raised platforms on the floor (the floor itself, z = 0, is always there).
    #[serde(default, rename = "platform")]
    pub platforms: Vec<PlatformSpec>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformSpec {
    /// Top surface height [m].
    pub height: f64,
    /// x extent [min, max] [m].
    pub x: [f64; 2],
    /// y extent [min, max] [m].
    pub y: [f64; 2],
}

/// Which axis a step scenario measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepAxis {
    X,
    Y,
    Z,
    Psi,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepSpec {
    pub axis: StepAxis,
    /// Time of the step [s].
    pub time: f64,
}

/// A scenario file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{file}: cannot read: {source}")]
    Read {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{file}:{line}: {message}", line = line.map(|l| l.to_string()).unwrap_or_else(|| "?".into()))]
    Parse {
        file: PathBuf,
        line: Option<usize>,
        message: String,
    },
    #[error("{file}: {field}: {message}")]
    Invalid {
        file: PathBuf,
        field: String,
        message: String,
    },
}

/// A scenario with its file's location, so relative paths resolve.
#[derive(Debug, Clone)]
pub struct ScenarioFile {
    pub path: PathBuf,
    pub scenario: Scenario,
}

impl ScenarioFile {
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref().to_path_buf();
        let text = std::fs::read_to_string(&path).map_err(|source| ScenarioError::Read {
            file: path.clone(),
            source,
        })?;
        let scenario: Scenario = toml::from_str(&text).map_err(|e| ScenarioError::Parse {
            file: path.clone(),
            line: e
                .span()
                .map(|s| text[..s.start].bytes().filter(|&b| b == b'\n').count() + 1),
            message: e.message().to_string(),
        })?;
        let file = Self { path, scenario };
        file.check()?;
        Ok(file)
    }

    fn check(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let invalid = |field: &str, message: String| ScenarioError::Invalid {
            file: self.path.clone(),
            field: field.to_string(),
            message,
        };
        if !(s.duration > 0.0 && s.duration.is_finite()) {
            return Err(invalid(
                "duration",
                format!("must be positive, got {}", s.duration),
            ));
        }
        if s.initial.mass.is_nan() || s.initial.mass <= 0.0 {
            return Err(invalid(
                "initial.mass",
                format!("must be positive, got {}", s.initial.mass),
            ));
        }
        match s.references.first() {
            Some(r) if r.time == 0.0 => {}
            _ => {
                return Err(invalid(
                    "reference",
                    "the first reference must be at time = 0".into(),
                ));
            }
        }
        for (k, w) in s.references.windows(2).enumerate() {
            if w[1].time <= w[0].time {
                return Err(invalid(
                    &format!("reference[{}].time", k + 1),
                    "references must be in increasing time order".into(),
                ));
            }
        }
        for (k, e) in s.events.iter().enumerate() {
            if !(e.time() >= 0.0 && e.time() <= s.duration) {
                return Err(invalid(
                    &format!("event[{k}].time"),
                    format!(
                        "must be within [0, duration = {}], got {}",
                        s.duration,
                        e.time()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The team config's path.
    pub fn team_path(&self) -> PathBuf {
        self.resolve(&self.scenario.team)
    }

    /// The gain file's path (explicit, or next to the team config).
    pub fn gains_path(&self) -> PathBuf {
        match &self.scenario.gains {
            Some(g) => self.resolve(g),
            None => self.team_path().with_extension("gains.toml"),
        }
    }

    fn resolve(&self, p: &Path) -> PathBuf {
        self.path.parent().unwrap_or(Path::new(".")).join(p)
    }

    /// The reference in force at time `t`.
    pub fn reference_at(&self, t: f64) -> ReferencePoint {
        let refs = &self.scenario.references;
        *refs.iter().rev().find(|r| r.time <= t).unwrap_or(&refs[0])
    }
}

/// The plant's contact model for a scenario's `[contact]` table.
pub fn contact_model(spec: &ContactSpec) -> sim::ContactModel {
    sim::ContactModel::with_platforms(
        spec.platforms
            .iter()
            .map(|p| sim::Platform {
                height: p.height,
                x_min: p.x[0],
                x_max: p.x[1],
                y_min: p.y[0],
                y_max: p.y[1],
            })
            .collect(),
    )
}
