//! Optional ground/platform contact model for take-off and landing (sec. 6.2).

use crate::params::ParamError;
use serde::{Deserialize, Serialize};

/// Default landing threshold on the downward vertical speed of O [m/s].
pub const DEFAULT_LANDING_SPEED: f64 = 1.0;

/// A horizontal rectangular platform (axis-aligned in the world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Platform {
    /// Height of the top surface [m].
    pub height: f64,
    pub x_min: f64,
    pub x_max: f64,
    pub y_min: f64,
    pub y_max: f64,
}

impl Platform {
    /// Whether the world point (x, y) lies on the footprint (edges included).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x_min && x <= self.x_max && y >= self.y_min && y <= self.y_max
    }
}

/// Floor at z = 0 everywhere plus platforms. Only the reference point O touches
/// surfaces (the payload's extent is not modelled).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactModel {
    /// Platforms above the floor.
    #[serde(default, rename = "platform")]
    pub platforms: Vec<Platform>,
    /// Touchdown with a downward speed of O at or below this is a landing; faster is a crash [m/s].
    #[serde(default = "default_landing_speed")]
    pub landing_speed: f64,
}

fn default_landing_speed() -> f64 {
    DEFAULT_LANDING_SPEED
}

impl Default for ContactModel {
    fn default() -> Self {
        Self::floor_only()
    }
}

impl ContactModel {
    /// Floor only, landing threshold 1 m/s.
    pub fn floor_only() -> Self {
        Self {
            platforms: Vec::new(),
            landing_speed: DEFAULT_LANDING_SPEED,
        }
    }

    /// Floor plus the given platforms, landing threshold 1 m/s.
    pub fn with_platforms(platforms: Vec<Platform>) -> Self {
        Self {
            platforms,
            landing_speed: DEFAULT_LANDING_SPEED,
        }
    }

    /// Height of the highest surface (floor = 0) whose footprint contains (x, y).
    pub fn surface_height_at(&self, x: f64, y: f64) -> f64 {
        self.platforms
            .iter()
            .filter(|p| p.contains(x, y))
            .fold(0.0, |h, p| h.max(p.height))
    }

    /// Highest surface top (at least 0): below it O may be in contact.
    pub(crate) fn max_height(&self) -> f64 {
        self.platforms.iter().fold(0.0, |h, p| h.max(p.height))
    }

    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        if !(self.landing_speed.is_finite() && self.landing_speed >= 0.0) {
            return Err(ParamError::Contact(
                "landing_speed must be finite and >= 0".into(),
            ));
        }
        for (i, p) in self.platforms.iter().enumerate() {
            let finite = [p.height, p.x_min, p.x_max, p.y_min, p.y_max]
                .iter()
                .all(|v| v.is_finite());
            if !finite || p.height <= 0.0 || p.x_min > p.x_max || p.y_min > p.y_max {
                return Err(ParamError::Contact(format!(
                    "platform {i}: needs finite extents with min <= max and height > 0"
                )));
            }
        }
        Ok(())
    }

    /// Classifies the end of a step in which O moved from altitude `z_prev` to
    /// `(x, y, z)`. Returns `None` when O is above every surface under it.
    pub(crate) fn classify(&self, x: f64, y: f64, z: f64, z_prev: f64) -> Option<Touch> {
        if z >= self.max_height() {
            return None;
        }
        let mut touch: Option<Touch> = None;
        let mut consider = |h: f64| {
            if z < h {
                let t = if z_prev >= h - TOUCH_EPS {
                    Touch::Top(h)
                } else {
                    Touch::Side(h)
                };
                touch = Some(match (touch, t) {
                    // A side impact dominates; otherwise keep the highest top.
                    (Some(Touch::Side(a)), _) => Touch::Side(a),
                    (_, Touch::Side(b)) => Touch::Side(b),
                    (Some(Touch::Top(a)), Touch::Top(b)) => Touch::Top(a.max(b)),
                    (None, t) => t,
                });
            }
        };
        consider(0.0);
        for p in &self.platforms {
            if p.contains(x, y) {
                consider(p.height);
            }
        }
        touch
    }
}

/// Tolerance on "O was at or above the surface before the step" [m].
const TOUCH_EPS: f64 = 1.0e-9;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Touch {
    /// Came down onto the top surface at this height.
    Top(f64),
    /// Entered the footprint below the top of the surface at this height.
    Side(f64),
}
