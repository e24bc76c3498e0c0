//! Scenario files (TOML, under `sitl/scenarios/`): which team flies, from where, which
//! references it is given when, and which events hit it. The in-process simulator and the
//! SITL shim read the same files.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use team::diagnostics::{Diagnostic, FieldPath, SourceMap, field_at};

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

impl Scenario {
    /// Every range and ordering error, each naming its field.
    fn diagnostics(&self) -> Vec<Diagnostic> {
        let mut out = Vec::new();
        let mut error =
            |path: FieldPath, message: String| out.push(Diagnostic::error(path, message));
        let root = FieldPath::root();
        if !(self.duration > 0.0 && self.duration.is_finite()) {
            error(
                root.key("duration"),
                format!("must be positive, got {}", self.duration),
            );
        }
        if self.initial.mass.is_nan() || self.initial.mass <= 0.0 {
            error(
                root.key("initial").key("mass"),
                format!("must be positive, got {}", self.initial.mass),
            );
        }
        match self.references.first() {
            Some(r) if r.time == 0.0 => {}
            Some(_) => error(
                root.key("reference").index(0).key("time"),
                "the first reference must be at time = 0".into(),
            ),
            None => error(
                root.key("reference"),
                "at least one reference (at time = 0) is needed".into(),
            ),
        }
        for (k, w) in self.references.windows(2).enumerate() {
            if w[1].time <= w[0].time {
                error(
                    root.key("reference").index(k + 1).key("time"),
                    "references must be in increasing time order".into(),
                );
            }
        }
        for (k, e) in self.events.iter().enumerate() {
            if !(e.time() >= 0.0 && e.time() <= self.duration) {
                error(
                    root.key("event").index(k).key("time"),
                    format!(
                        "must be within [0, duration = {}], got {}",
                        self.duration,
                        e.time()
                    ),
                );
            }
        }
        out
    }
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

/// A scenario file that could not be used: every error found, each with its field and line
/// (the diagnostics of team and faults files).
pub type ScenarioError = team::ConfigError;

const KIND: &str = "scenario file";

/// A scenario with its file's location, so relative paths resolve.
#[derive(Debug, Clone)]
pub struct ScenarioFile {
    pub path: PathBuf,
    pub scenario: Scenario,
}

impl ScenarioFile {
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref().to_path_buf();
        let text = team::ConfigError::read(&path, KIND)?;
        Self::from_toml(&text, path)
    }

    /// Parses and checks scenario text; `path` names it in messages and anchors its
    /// relative paths.
    pub fn from_toml(text: &str, path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref().to_path_buf();
        let map = SourceMap::new(text);
        let scenario: Scenario = toml::from_str(text).map_err(|e| {
            let offset = e.span().map(|s| s.start);
            let mut d = Diagnostic::error(
                offset.map_or_else(FieldPath::root, |o| field_at(text, o)),
                e.message().trim().to_string(),
            );
            d.line = offset.map(|o| map.line_of(o));
            team::ConfigError {
                file: path.clone(),
                kind: KIND,
                diagnostics: vec![d],
            }
        })?;
        let mut diagnostics = scenario.diagnostics();
        if diagnostics.is_empty() {
            return Ok(Self { path, scenario });
        }
        map.locate(&mut diagnostics);
        Err(team::ConfigError {
            file: path,
            kind: KIND,
            diagnostics,
        })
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

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"name = "t"
team = "team.toml"
duration = 10.0

[initial]
position = [0.0, 0.0, 1.0]
mass = 3.0

[[reference]]
time = 0.0
position = [0.0, 0.0, 1.0]

[[event]]
kind = "mass"
time = 5.0
mass = 4.0
"#;

    #[test]
    fn a_good_file_loads() {
        let f = ScenarioFile::from_toml(GOOD, "s.toml").unwrap();
        assert_eq!(f.scenario.events.len(), 1);
    }

    #[test]
    fn every_error_is_reported_with_its_field_and_line() {
        let text = GOOD
            .replace("mass = 3.0", "mass = -3.0")
            .replace("time = 5.0", "time = 50.0");
        let e = ScenarioFile::from_toml(&text, "s.toml").unwrap_err();
        let found: Vec<(String, Option<usize>)> =
            e.errors().map(|d| (d.path.to_string(), d.line)).collect();
        assert_eq!(
            found,
            vec![
                ("initial.mass".to_string(), Some(7)),
                ("event[0].time".to_string(), Some(15)),
            ],
            "{e}"
        );
        assert!(
            e.to_string().contains("s.toml:15: error: event[0].time"),
            "{e}"
        );
    }

    #[test]
    fn a_parse_error_names_its_line() {
        let text = GOOD.replace("duration = 10.0", "duration = \"long\"");
        let e = ScenarioFile::from_toml(&text, "s.toml").unwrap_err();
        let d = e.errors().next().unwrap();
        assert_eq!(
            (d.path.to_string(), d.line),
            ("duration".to_string(), Some(3)),
            "{e}"
        );
    }
}
