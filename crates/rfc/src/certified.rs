//! The one way a flight gets its gains: read the gain file, check that it was designed for
//! this team (fingerprint) and re-check its certificate ([`crate::verify`]). The daemon,
//! `sim` and `sweep` all load through [`load_certified`]; no solver is involved.

use std::path::{Path, PathBuf};

use team::Team;

use crate::gains::{GainFile, GainFileError};
use crate::problem::DesignProblem;
use crate::verify::{Check, verify};

/// Why a gain file may not fly this team.
#[derive(Debug, thiserror::Error)]
pub enum CertifiedError {
    #[error(transparent)]
    File(#[from] GainFileError),
    #[error(
        "gain file {path} was designed for another team config (fingerprint {file}, the config's is {team}): re-run design"
    )]
    Stale {
        path: PathBuf,
        file: String,
        team: String,
    },
    #[error(
        "gain file {path} was designed with {field} = {file} ({rule}), the team config says {config}: set {field} = {file} in the config or re-run design"
    )]
    Switching {
        path: PathBuf,
        field: &'static str,
        file: f64,
        config: f64,
        rule: String,
    },
    #[error("gain file {path} is not certified for team `{team}`: first violation: {check}")]
    Rejected {
        path: PathBuf,
        team: String,
        check: Box<Check>,
    },
}

/// A gain file whose certificate holds for the team it was loaded for.
#[derive(Debug, Clone, PartialEq)]
pub struct CertifiedGains {
    pub gains: GainFile,
    /// Polytope vertices the certificate was checked at.
    pub vertices: usize,
}

/// Load `path` and accept it only if its fingerprint is `team`'s, its switching gains (when
/// it states them) are the ones `team`'s config flies, and every certificate check of
/// [`verify`] passes.
pub fn load_certified(team: &Team, path: &Path) -> Result<CertifiedGains, CertifiedError> {
    let gains = GainFile::load(path)?;
    let problem = DesignProblem::for_team(team);
    if gains.fingerprint != problem.fingerprint {
        return Err(CertifiedError::Stale {
            path: path.to_path_buf(),
            file: gains.fingerprint,
            team: problem.fingerprint,
        });
    }
    if let Some(sw) = &gains.switching
        && let Some((field, config, file)) = sw.mismatch(&team.config.design)
    {
        return Err(CertifiedError::Switching {
            path: path.to_path_buf(),
            field,
            file,
            config,
            rule: sw.rule.clone(),
        });
    }
    let report = verify(&problem, &gains);
    if let Some(check) = report.first_violation() {
        return Err(CertifiedError::Rejected {
            path: path.to_path_buf(),
            team: team.config.name.clone(),
            check: Box::new(check.clone()),
        });
    }
    Ok(CertifiedGains {
        gains,
        vertices: problem.vertices.len(),
    })
}
