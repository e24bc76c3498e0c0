//! End-to-end synthesis on the small toy problem (two mass vertices).
#![cfg(feature = "solver")]
mod common;

use rfc::GainFile;
use rfc::design::{DesignError, DesignSettings, design};
use rfc::verify::{CheckKind, verify};

const TAU: [f64; 3] = [0.4, 60.0, 0.6];

#[test]
fn toy_design_is_certified_and_roundtrips() {
    let p = common::toy_problem(TAU);
    let out = design(&p, &DesignSettings::default()).unwrap_or_else(|e| panic!("{e}"));
    println!("{out}");
    assert!(out.verify.passed());
    assert!(out.gains.kappa > 0.0 && out.gains.kappa.is_finite());

    // file roundtrip, and the loaded file verifies on its own
    let dir = std::env::temp_dir().join(format!("rfc-toy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("gains.toml");
    out.gains.save(&path).unwrap();
    let loaded = GainFile::load(&path).unwrap();
    assert_eq!(loaded, out.gains);
    let rep = verify(&p, &loaded);
    assert!(rep.passed(), "{rep}");
    // refresh the fixture used by the solver-free tests when asked to
    if std::env::var("RFC_WRITE_FIXTURE").is_ok() {
        let fixture =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/toy_gains.toml");
        out.gains.save(fixture).unwrap();
    }

    // the design wrote its scale rule, and the flown G follows it
    assert_eq!(out.gains.scale.g_norm, 1.0);
    assert!((out.gains.g.singular_values().max() - 1.0).abs() < 1e-9);

    // a perturbed F is rejected: first by the file's kappa, and at a vertex
    let mut bad = loaded.clone();
    bad.f[(2, 5)] += 50.0 * loaded.f.norm();
    let rep = verify(&p, &bad);
    let v = rep.first_violation().expect("perturbed F must be rejected");
    assert_eq!(v.kind, CheckKind::GainNorm, "{rep}");
    assert!(rep.violations().any(|c| c.vertex.is_some()), "{rep}");
    println!("perturbed: {v}");

    // stale fingerprint
    let mut p2 = p.clone();
    p2.fingerprint = "something-else".into();
    let rep = verify(&p2, &loaded);
    assert_eq!(rep.first_violation().unwrap().kind, CheckKind::Fingerprint);
}

#[test]
fn infeasible_region_names_the_blocking_family() {
    // tau1 = 40: every pole must be faster than -40 but slower than -60 and in a
    // narrow sector; with ||R|| free this alone should be infeasible for SPR
    let mut p = common::toy_problem([40.0, 45.0, 0.6]);
    p.vertices.truncate(1);
    let err = design(&p, &DesignSettings::default()).expect_err("must be infeasible");
    let text = err.to_string();
    println!("{text}");
    match &err {
        DesignError::Infeasible { diagnosis, .. }
        | DesignError::NoCertificate {
            diagnosis: Some(diagnosis),
            ..
        } => {
            assert!(diagnosis.relaxations[0].feasible == Some(true), "{text}");
            assert!(!diagnosis.conclusion.is_empty());
        }
        other => panic!("unexpected error: {other}"),
    }
}
