//! A fingerprint of the design-relevant part of a team, so that a gain file is matched to
//! its config by meaning (the numbers that define the LMI problem), whatever the
//! formatting, comments, key order or unrelated settings (thrust limits, channels, gains).

use sha2::{Digest, Sha256};

use crate::Team;

/// Version tag of the canonical text below; bump it when the canonical form changes.
const SCHEME: &str = "scratchteam-design-v1";

/// The canonical text the fingerprint hashes: every number that enters A, C, the polytope
/// vertices, the pole region and the margin, in a fixed order, printed with Rust's
/// shortest round-trip float format.
pub fn canonical_design_text(team: &Team) -> String {
    let c = &team.config;
    let d = &c.design;
    let mut s = String::new();
    let mut line = |key: &str, values: &[f64]| {
        let v: Vec<String> = values.iter().map(|x| format!("{x:?}")).collect();
        s.push_str(key);
        s.push('=');
        s.push_str(&v.join(","));
        s.push('\n');
    };
    line(SCHEME, &[]);
    line("g", &[c.flight.g]);
    line("inertia", &c.payload.inertia);
    line("mass_range", &d.mass_range);
    for (k, v) in d.com_range.iter().enumerate() {
        line(&format!("com_range[{k}]"), v);
    }
    for (i, q) in team.quadrants.iter().enumerate() {
        line(
            &format!("quadrant[{i}]"),
            &[
                q.robots.len() as f64,
                q.representative.x,
                q.representative.y,
                q.direction,
                q.c_q,
            ],
        );
    }
    line("c_x", &d.c_x);
    line("c_y", &d.c_y);
    line("c_z", &d.c_z);
    line("c_psi", &d.c_psi);
    line("tau", &d.tau);
    line("lmi_margin", &[d.lmi_margin]);
    s
}

/// `sha256:<hex>` of [`canonical_design_text`].
pub fn design_fingerprint(team: &Team) -> String {
    let digest = Sha256::digest(canonical_design_text(team).as_bytes());
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    format!("sha256:{hex}")
}
