//! Parameter validation errors shared by the controllers.

use thiserror::Error;

/// Why a controller could not be built from the given parameters.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// A quadrant index outside `0..4`.
    #[error("quadrant index {0} is outside 0..4")]
    InvalidQuadrant(usize),
    /// A parameter that must be finite is NaN or infinite.
    #[error("parameter `{0}` is not finite")]
    NotFinite(&'static str),
    /// A parameter that must be strictly positive is not.
    #[error("parameter `{name}` = {value} must be > 0")]
    NotPositive {
        /// Parameter name.
        name: &'static str,
        /// Offending value.
        value: f64,
    },
    /// Thrust limits with `min >= max`.
    #[error("thrust limits min {min} N >= max {max} N")]
    InvalidThrustLimits {
        /// Lower limit U_n in N.
        min: f64,
        /// Upper limit U_p in N.
        max: f64,
    },
    /// `u0` outside the thrust limits (the switching function would be empty on one side).
    #[error("u0 = {u0} N is outside the thrust limits [{min}, {max}] N")]
    U0OutOfRange {
        /// Offending u0 in N.
        u0: f64,
        /// Lower limit in N.
        min: f64,
        /// Upper limit in N.
        max: f64,
    },
    /// `k_low > k_high` violates `0 < k_low <= k_high` (eq. sw_gain).
    #[error("switching gains must satisfy 0 < k_low ({k_low}) <= k_high ({k_high})")]
    InvalidSwitchingGains {
        /// Low gain.
        k_low: f64,
        /// High gain.
        k_high: f64,
    },
    /// The nominal `[1^T/m; B_Phi]` matrix is not invertible.
    #[error("the nominal allocation matrix [1^T/m; B_Phi] is singular")]
    SingularAllocation,
    /// A quadrant with zero robots in the nominal allocation.
    #[error("quadrant {0} has no robots")]
    EmptyQuadrant(usize),
}

pub(crate) fn finite(name: &'static str, v: f64) -> Result<f64, ParamError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ParamError::NotFinite(name))
    }
}

pub(crate) fn positive(name: &'static str, v: f64) -> Result<f64, ParamError> {
    finite(name, v)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(ParamError::NotPositive { name, value: v })
    }
}

pub(crate) fn non_negative(name: &'static str, v: f64) -> Result<f64, ParamError> {
    finite(name, v)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(ParamError::NotPositive { name, value: v })
    }
}

pub(crate) fn all_finite<'a>(
    name: &'static str,
    mut it: impl Iterator<Item = &'a f64>,
) -> Result<(), ParamError> {
    if it.all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ParamError::NotFinite(name))
    }
}
