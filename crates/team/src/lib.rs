//! The team a payload is flown by: its configuration file, its validation, and the
//! paper's linear error system with the uncertainty polytope (sec. 3 - 4.2).
//!
//! Load a team with [`Team::load`]; the result carries the warnings that did not stop it.
//! Everything downstream (the RFC design, the controllers, the simulator) takes a [`Team`].

pub mod config;
pub mod diagnostics;
pub mod fingerprint;
pub mod limits;
pub mod margins;
pub mod model;
pub mod summary;
pub mod thrust;
mod validate;

use std::path::{Path, PathBuf};

use nalgebra::{Vector2, Vector3};

pub use config::{
    FailsafeAction, FailsafeConfig, SecurityConfig, SignedSource, TeamConfig, U0Split,
};
pub use diagnostics::{ConfigError, Diagnostic, FieldPath, Severity};

/// What a team file is called in error messages.
const KIND: &str = "team config";

/// A robot of the team with its type resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    pub id: u32,
    /// 0-based quadrant index (quadrant number minus one).
    pub quadrant: usize,
    /// Attachment point in the body frame [m].
    pub position: Vector3<f64>,
    /// Rotation direction d, +1 or -1.
    pub direction: f64,
    pub channel: u32,
    pub kind: config::RobotTypeConfig,
}

/// What the design model knows of one quadrant (sec. 4.1.1).
#[derive(Debug, Clone, PartialEq)]
pub struct Quadrant {
    /// Indices into [`Team::robots`].
    pub robots: Vec<usize>,
    /// Representative point (x, y) in the body frame [m].
    pub representative: Vector2<f64>,
    /// Common rotation direction d_i.
    pub direction: f64,
    /// Mean thrust-to-torque coefficient of the quadrant's robots.
    pub c_q: f64,
}

/// A validated team.
#[derive(Debug, Clone, PartialEq)]
pub struct Team {
    pub config: TeamConfig,
    pub robots: Vec<Robot>,
    pub quadrants: [Quadrant; 4],
}

/// A team that loaded, with the warnings found on the way.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub team: Team,
    pub file: PathBuf,
    pub warnings: Vec<Diagnostic>,
}

impl Team {
    /// Reads, parses and validates a team file. All errors are reported at once.
    pub fn load(path: impl AsRef<Path>) -> Result<Loaded, ConfigError> {
        let path = path.as_ref();
        let text = ConfigError::read(path, KIND)?;
        Self::from_toml(&text, path)
    }

    /// Parses and validates team-file text; `file` names it in messages.
    pub fn from_toml(text: &str, file: impl AsRef<Path>) -> Result<Loaded, ConfigError> {
        let file = file.as_ref().to_path_buf();
        match validate::load(text) {
            Ok((team, warnings)) => Ok(Loaded {
                team,
                file,
                warnings,
            }),
            Err(diagnostics) => Err(ConfigError {
                file,
                kind: KIND,
                diagnostics,
            }),
        }
    }

    /// Builds the resolved team from a structurally valid config (type names resolved,
    /// quadrants non-empty with one rotation direction each).
    fn resolve(config: TeamConfig) -> Self {
        let robots: Vec<Robot> = config
            .robots
            .iter()
            .map(|r| Robot {
                id: r.id,
                quadrant: usize::from(r.quadrant - 1),
                position: Vector3::from(r.position),
                direction: f64::from(r.direction),
                channel: r.channel,
                kind: config
                    .robot_types
                    .iter()
                    .find(|t| t.name == r.robot_type)
                    .cloned()
                    .expect("robot types are resolved by validation"),
            })
            .collect();
        let quadrants = std::array::from_fn(|i| {
            let members: Vec<usize> = (0..robots.len())
                .filter(|&k| robots[k].quadrant == i)
                .collect();
            let n = members.len() as f64;
            let mean = members
                .iter()
                .fold(Vector2::zeros(), |acc, &k| acc + robots[k].position.xy())
                / n;
            let representative = config
                .design
                .representative_points
                .map(|p| Vector2::from(p[i]))
                .unwrap_or(mean);
            Quadrant {
                representative,
                direction: robots[members[0]].direction,
                c_q: members.iter().map(|&k| robots[k].kind.c_q).sum::<f64>() / n,
                robots: members,
            }
        });
        Self {
            config,
            robots,
            quadrants,
        }
    }

    /// Number of robots n_i per quadrant.
    pub fn counts(&self) -> [usize; 4] {
        self.quadrants.each_ref().map(|q| q.robots.len())
    }

    /// The mass whose weight the initial u0 carries: `flight.u0_design_mass`, else the
    /// middle of the design mass range (sec. 5.1).
    pub fn u0_design_mass(&self) -> f64 {
        let [m1, m2] = self.config.design.mass_range;
        self.config.flight.u0_design_mass.unwrap_or(0.5 * (m1 + m2))
    }

    /// Initial hover thrust per robot: the design mass's weight split equally (sec. 5.1).
    pub fn initial_u0(&self) -> f64 {
        self.u0_design_mass() * self.config.flight.g / self.robots.len() as f64
    }

    /// The u0 design mass's weight split in proportion to the robots' thrust ranges
    /// (`flight.u0_split = "capacity"`): `u0_j = U_n,j + lambda (U_p,j - U_n,j)` with one
    /// lambda for the team.
    fn capacity_u0s(&self) -> Vec<f64> {
        let weight = self.u0_design_mass() * self.config.flight.g;
        let floor: f64 = self.robots.iter().map(|r| r.kind.min_thrust).sum();
        let range: f64 = (self.robots.iter())
            .map(|r| r.kind.max_thrust - r.kind.min_thrust)
            .sum();
        let lambda = (weight - floor) / range;
        (self.robots.iter())
            .map(|r| r.kind.min_thrust + lambda * (r.kind.max_thrust - r.kind.min_thrust))
            .collect()
    }

    /// Initial u0 of every robot (in `robots` order) under `flight.u0_split`: the equal split
    /// of [`Team::initial_u0`], the split in proportion to the thrust ranges, or the design
    /// model's hover trim
    /// ([`model::hover_shares`] at the u0 design mass and the nominal COM, each quadrant's
    /// share split equally over its robots). A singular model falls back to the equal split.
    pub fn initial_u0s(&self) -> Vec<f64> {
        let equal = self.initial_u0();
        let trim = match self.config.flight.u0_split {
            U0Split::Equal => None,
            U0Split::Capacity => return self.capacity_u0s(),
            U0Split::HoverTrim => {
                let com = Vector2::new(self.config.payload.com[0], self.config.payload.com[1]);
                model::hover_shares(self, self.u0_design_mass(), com)
            }
        };
        self.robots
            .iter()
            .map(|r| match &trim {
                Some(u) => u[r.quadrant] / self.quadrants[r.quadrant].robots.len() as f64,
                None => equal,
            })
            .collect()
    }
}
