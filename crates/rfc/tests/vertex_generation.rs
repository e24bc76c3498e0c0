//! Vertex generation against the solve over all vertices at once, on a 16-vertex polytope.
#![cfg(feature = "solver")]
mod common;

use rfc::design::{DesignSettings, Method, VertexGeneration, design};
use rfc::verify;

const TAU: [f64; 3] = [0.4, 60.0, 0.6];

#[test]
fn vertex_generation_reaches_the_full_optimum_with_a_verified_certificate() {
    let p = common::polytope_problem(TAU, 1);
    assert_eq!(p.vertices.len(), 16);

    // the default generates only from 100 vertices on
    let set = DesignSettings {
        vertex_generation: Some(VertexGeneration {
            min_vertices: 1,
            ..VertexGeneration::default()
        }),
        ..DesignSettings::default()
    };
    let generated = design(&p, &set).unwrap_or_else(|e| panic!("{e}"));
    println!("{generated}");
    let all = design(
        &p,
        &DesignSettings {
            vertex_generation: None,
            ..DesignSettings::default()
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    println!("{all}");

    assert_eq!(generated.method, Method::VertexGeneration);
    assert_eq!(all.method, Method::Direct);
    assert_eq!(all.active_blocks, 4 * 16);
    // the accepted point was checked at every vertex, not only at the active ones
    assert!(verify(&p, &generated.gains).passed());
    assert_eq!(generated.verify.vertices, 16);
    // the relaxation's optimum is the full problem's
    let rel = generated.gains.kappa / all.gains.kappa - 1.0;
    assert!(
        rel.abs() < 1e-3,
        "kappa {} (generation) vs {} (all vertices)",
        generated.gains.kappa,
        all.gains.kappa
    );
    assert!(generated.active_blocks <= 4 * 16);

    // deterministic: the same rounds and the same gains again
    let again = design(&p, &set).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(again.gains.f, generated.gains.f);
    assert_eq!(again.gains.g, generated.gains.g);
    assert_eq!(again.attempts.len(), generated.attempts.len());
}
