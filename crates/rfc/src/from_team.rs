//! The design problem of a validated team: A and C of the error system, the polytope
//! vertices with the decentralized extension, the pole region, the margin and the
//! config fingerprint (all built by the `team` crate).

use team::Team;

use crate::{DesignProblem, Vertex};

impl DesignProblem {
    /// The RFC design problem of `team` (sec. 4.2).
    pub fn for_team(team: &Team) -> Self {
        let es = team::model::error_system(team);
        let design = &team.config.design;
        Self {
            a: es.a,
            c: es.c,
            vertices: team::model::vertices(team)
                .into_iter()
                .map(|v| Vertex {
                    label: v.label,
                    b: v.b,
                    d: v.d,
                })
                .collect(),
            tau: design.tau,
            margin: design.lmi_margin,
            fingerprint: team::fingerprint::design_fingerprint(team),
        }
    }
}
