//! Robust feedback controller (RFC) of the VG-ASSC paper, sec. 4.1.5:
//! offline LMI synthesis of `U_f = -F xi` and the output mixing `G`
//! rendering the uncertain error system (eqs. error, out2, out3) strictly
//! positive real at every polytope vertex with poles in a region.
//!
//! * [`DesignProblem`], [`Vertex`]: the data (built by the team crate or tests).
//! * [`lmi`]: the LMI families as affine matrix functions (eqs. lmi2, lmi_c1..c4).
//! * [`packing`]: svec layout of clarabel's PSD triangle cone.
//! * [`design`] (feature `solver`): clarabel solve, bisection fallback, diagnosis.
//! * [`verify`]: solver-independent certificate check.
//! * [`GainFile`]: the TOML gain file; [`load_certified`]: the one loader flights use.
//! * [`switching`]: the switching gains of eq. (sw_gain) and the design's k_low rule.
//!
//! See docs/rfc.md for the derivation and the corrections to the printed equations.

pub mod certified;
mod from_team;
pub mod gains;
pub mod lmi;
pub mod packing;
pub mod problem;
pub mod switching;
pub mod verify;

#[cfg(feature = "solver")]
pub mod design;
#[cfg(feature = "solver")]
pub mod solve;

pub use certified::{CertifiedError, CertifiedGains, load_certified};
pub use gains::{GainFile, GainFileError, Scale, SolverInfo};
pub use problem::{DesignProblem, NU, NX, ProblemError, Vertex};
pub use switching::Switching;
pub use verify::{VerifyReport, VerifySettings, verify};

#[cfg(feature = "solver")]
pub use design::{DesignError, DesignOutcome, DesignSettings, design};
