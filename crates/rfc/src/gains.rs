//! The gain file: TOML written by `design`, read by `verify` and the controller.
//!
//! ```toml
//! crate_version = "0.1.0"
//! fingerprint = "..."
//! vertices = 128
//! kappa = 12.3
//! margin = 1e-3
//! tau = [0.4, 60.0, 0.6]
//! F = [[...12 numbers...], ...4 rows...]
//! G = [[...4...], ...4 rows...]
//! Q = [[...12...], ...12 rows...]
//! [scale]
//! g_norm = 1.0
//! phi_range = 1.0
//! g_scale = 8.2
//! [switching]            # optional (files before the k_low rule have none)
//! k_low = 16.333333333333332
//! k_high = 49.0
//! rule = "k_low = k_high / 3"
//! [solver]
//! status = "Solved"
//! iterations = 31
//! total_iterations = 31
//! solve_time_s = 4.2
//! method = "direct"
//! ```

use std::path::{Path, PathBuf};

use nalgebra::SMatrix;
use serde::{Deserialize, Serialize};

use crate::problem::{NU, NX};
use crate::switching::Switching;

/// How the gain file was produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverInfo {
    /// clarabel status of the accepted solve (e.g. `Solved`).
    pub status: String,
    /// Interior-point iterations of the accepted solve.
    pub iterations: u32,
    /// Iterations summed over all solves of the design (bisection steps included).
    pub total_iterations: u32,
    /// Solver time summed over all solves, seconds.
    pub solve_time_s: f64,
    /// `direct` (one min-kappa solve) or `bisection` (feasibility solves with kappa fixed).
    pub method: String,
}

/// The free scale of G and the span of rho, fixed by the design's rule (docs/rfc.md, "The
/// scale rule"). The LMIs fix G only up to a factor: (G, P) -> (c G, c P) keeps every
/// certificate, so the design states one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scale {
    /// `||G||_2` of the flown G: an output error of unit 2-norm moves `eta` by at most
    /// `g_norm`, so `phi` by at most `K g_norm` per second (eq. (assc)).
    pub g_norm: f64,
    /// `phi_p - phi_n` of every robot's rho: its slope is `(U_p - U_n) / phi_range`
    /// (eq. (assc) read literally).
    pub phi_range: f64,
    /// `c`: the flown G is `c` times the LMI solution's `S^-1`, and `P = c Q^-1`.
    pub g_scale: f64,
}

impl Scale {
    /// The rule of `scratchteam design`: `||G||_2 = 1` and `phi_p - phi_n = 1` (phi counts
    /// each robot's thrust range; an output error of norm 1 moves phi at most at rate K).
    pub const RULE: (f64, f64) = (1.0, 1.0);

    /// The scale that brings the LMI solution's `g_lmi` to `||G||_2 = g_norm`.
    pub fn for_solution(g_norm: f64, phi_range: f64, g_lmi: &SMatrix<f64, NU, NU>) -> Self {
        Scale {
            g_norm,
            phi_range,
            g_scale: g_norm / g_lmi.singular_values().max(),
        }
    }
}

/// RFC gains and the certificate they come with.
#[derive(Debug, Clone, PartialEq)]
pub struct GainFile {
    /// State feedback `U_f = -F xi`, F = R Q^-1 (4x12).
    pub f: SMatrix<f64, NU, NX>,
    /// Output mixing as flown, `eta = G zeta` (4x4), eq. (out3): `G = g_scale S^-1`.
    pub g: SMatrix<f64, NU, NU>,
    /// The LMI solution's `Q` (12x12, normalised by `Q > I`, eq. (lmi_c4)); the flown
    /// pair's Lyapunov matrix is `P = g_scale Q^-1`.
    pub q: SMatrix<f64, NX, NX>,
    /// Gain bound: `||F Q||_2 <= kappa`.
    pub kappa: f64,
    /// The scale rule and the factor it gave.
    pub scale: Scale,
    /// The switching gains the design stated ([`Switching`]); `None` in files written before
    /// the k_low rule (the team config's pair flies then).
    pub switching: Option<Switching>,
    /// Strictness margin the design imposed.
    pub margin: f64,
    /// Pole region used in the design.
    pub tau: [f64; 3],
    pub solver: SolverInfo,
    /// Version of the rfc crate that wrote the file.
    pub crate_version: String,
    /// Number of polytope vertices of the design.
    pub vertices: usize,
    /// Fingerprint of the design-relevant configuration.
    pub fingerprint: String,
}

/// Errors reading or writing a gain file.
#[derive(Debug, thiserror::Error)]
pub enum GainFileError {
    #[error("cannot read gain file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write gain file {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("malformed gain file {path}: {source}")]
    Parse {
        path: PathBuf,
        source: Box<toml::de::Error>,
    },
    #[error("gain file {path}: field `{field}` has {got}, expected {expected}")]
    Shape {
        path: PathBuf,
        field: String,
        expected: String,
        got: String,
    },
    #[error("gain file {path}: field `{field}` contains a non-finite number")]
    NonFinite { path: PathBuf, field: String },
    #[error(
        "gain file {path}: field `{field}` holds {value:e}, out of range: a design's numbers are \
         at most {MAX_MAGNITUDE:e} in size"
    )]
    OutOfRange {
        path: PathBuf,
        field: String,
        value: f64,
    },
    #[error("gain file {path}: field `{field}` must be > 0, got {value}")]
    NotPositive {
        path: PathBuf,
        field: String,
        value: f64,
    },
    #[error(
        "gain file {path}: need 0 < switching.k_low <= switching.k_high (eq. sw_gain), got {k_low} > {k_high}"
    )]
    SwitchingOrder {
        path: PathBuf,
        k_low: f64,
        k_high: f64,
    },
    #[error("cannot serialise gain file: {0}")]
    Serialize(#[from] toml::ser::Error),
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    crate_version: String,
    fingerprint: String,
    vertices: usize,
    kappa: f64,
    margin: f64,
    tau: [f64; 3],
    #[serde(rename = "F")]
    f: Vec<Vec<f64>>,
    #[serde(rename = "G")]
    g: Vec<Vec<f64>>,
    #[serde(rename = "Q")]
    q: Vec<Vec<f64>>,
    scale: Scale,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    switching: Option<Switching>,
    solver: SolverInfo,
}

fn rows<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|i| (0..C).map(|j| m[(i, j)]).collect())
        .collect()
}

/// The largest magnitude of any number in a gain file. Designs give |Q| up to about 1e6
/// and kappa of about 1e2; a number far beyond that is no design, and its squares and
/// products would overflow the certificate check (1e308 in Q once made verification spin
/// for ever).
pub const MAX_MAGNITUDE: f64 = 1e12;

/// [`in_range`] and above zero.
fn positive(path: &Path, field: &str, value: f64) -> Result<f64, GainFileError> {
    in_range(path, field, value)?;
    if value <= 0.0 {
        return Err(GainFileError::NotPositive {
            path: path.to_path_buf(),
            field: field.into(),
            value,
        });
    }
    Ok(value)
}

/// `value` of `field`, unless it is not finite or beyond [`MAX_MAGNITUDE`].
fn in_range(path: &Path, field: &str, value: f64) -> Result<f64, GainFileError> {
    if !value.is_finite() {
        return Err(GainFileError::NonFinite {
            path: path.to_path_buf(),
            field: field.to_string(),
        });
    }
    if value.abs() > MAX_MAGNITUDE {
        return Err(GainFileError::OutOfRange {
            path: path.to_path_buf(),
            field: field.to_string(),
            value,
        });
    }
    Ok(value)
}

fn from_rows<const R: usize, const C: usize>(
    path: &Path,
    field: &str,
    v: &[Vec<f64>],
) -> Result<SMatrix<f64, R, C>, GainFileError> {
    let shape_err = |got: String| GainFileError::Shape {
        path: path.to_path_buf(),
        field: field.to_string(),
        expected: format!("{R} rows of {C} numbers"),
        got,
    };
    if v.len() != R {
        return Err(shape_err(format!("{} rows", v.len())));
    }
    let mut m = SMatrix::<f64, R, C>::zeros();
    for (i, row) in v.iter().enumerate() {
        if row.len() != C {
            return Err(shape_err(format!("{} numbers in row {}", row.len(), i + 1)));
        }
        for (j, &x) in row.iter().enumerate() {
            m[(i, j)] = in_range(path, &format!("{field}[{i}][{j}]"), x)?;
        }
    }
    Ok(m)
}

impl GainFile {
    /// Serialise to TOML text.
    pub fn to_toml_string(&self) -> Result<String, GainFileError> {
        let raw = Raw {
            crate_version: self.crate_version.clone(),
            fingerprint: self.fingerprint.clone(),
            vertices: self.vertices,
            kappa: self.kappa,
            margin: self.margin,
            tau: self.tau,
            f: rows(&self.f),
            g: rows(&self.g),
            q: rows(&self.q),
            scale: self.scale,
            switching: self.switching.clone(),
            solver: self.solver.clone(),
        };
        let body = toml::to_string(&raw)?;
        Ok(format!(
            "# RFC gains written by rfc {} (U_f = -F xi, eta = G zeta). Check with `scratchteam verify`.\n{body}",
            self.crate_version
        ))
    }

    /// Parse TOML text; `path` is only used in error messages.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, GainFileError> {
        let raw: Raw = toml::from_str(text).map_err(|e| GainFileError::Parse {
            path: path.to_path_buf(),
            source: Box::new(e),
        })?;
        in_range(path, "kappa", raw.kappa)?;
        in_range(path, "margin", raw.margin)?;
        for (k, &t) in raw.tau.iter().enumerate() {
            in_range(path, &format!("tau[{k}]"), t)?;
        }
        positive(path, "scale.g_norm", raw.scale.g_norm)?;
        positive(path, "scale.phi_range", raw.scale.phi_range)?;
        positive(path, "scale.g_scale", raw.scale.g_scale)?;
        if let Some(sw) = &raw.switching {
            positive(path, "switching.k_low", sw.k_low)?;
            positive(path, "switching.k_high", sw.k_high)?;
            if sw.k_low > sw.k_high {
                return Err(GainFileError::SwitchingOrder {
                    path: path.to_path_buf(),
                    k_low: sw.k_low,
                    k_high: sw.k_high,
                });
            }
        }
        Ok(GainFile {
            f: from_rows::<NU, NX>(path, "F", &raw.f)?,
            g: from_rows::<NU, NU>(path, "G", &raw.g)?,
            q: from_rows::<NX, NX>(path, "Q", &raw.q)?,
            kappa: raw.kappa,
            scale: raw.scale,
            switching: raw.switching,
            margin: raw.margin,
            tau: raw.tau,
            solver: raw.solver,
            crate_version: raw.crate_version,
            vertices: raw.vertices,
            fingerprint: raw.fingerprint,
        })
    }

    /// Read and check a gain file (at most [`team::limits::MAX_FILE_BYTES`], like every
    /// config file: `/dev/zero` is refused, not read until memory runs out).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, GainFileError> {
        let path = path.as_ref();
        let text =
            team::diagnostics::read_capped(path, team::limits::MAX_FILE_BYTES).map_err(|e| {
                GainFileError::Read {
                    path: path.to_path_buf(),
                    source: e,
                }
            })?;
        Self::from_toml_str(&text, path)
    }

    /// The LMI solution's `G = S^-1` (the flown G without the scale factor).
    pub fn design_g(&self) -> SMatrix<f64, NU, NU> {
        self.g / self.scale.g_scale
    }

    /// Write the gain file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), GainFileError> {
        let path = path.as_ref();
        let text = self.to_toml_string()?;
        std::fs::write(path, text).map_err(|e| GainFileError::Write {
            path: path.to_path_buf(),
            source: e,
        })
    }
}
