//! Gain-file format and solver-free verification (runs without the `solver` feature).
mod common;

use std::path::PathBuf;

use nalgebra::SMatrix;
use rfc::verify::{CheckKind, verify};
use rfc::{GainFile, GainFileError, Scale, SolverInfo};

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/toy_gains.toml")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rfc-gf-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn dummy() -> GainFile {
    GainFile {
        f: SMatrix::from_fn(|i, j| (i * 12 + j) as f64 * 0.1 - 2.0),
        g: SMatrix::identity(),
        q: SMatrix::identity() * 2.0,
        kappa: 3.5,
        scale: Scale {
            g_norm: 1.0,
            phi_range: 1.0,
            g_scale: 1.0,
        },
        switching: None,
        margin: 1e-3,
        tau: [0.4, 60.0, 0.6],
        solver: SolverInfo {
            status: "Solved".into(),
            iterations: 20,
            total_iterations: 20,
            solve_time_s: 0.5,
            method: "direct".into(),
        },
        crate_version: "0.1.0".into(),
        vertices: 2,
        fingerprint: "fp".into(),
    }
}

#[test]
fn roundtrip_is_exact() {
    let g = dummy();
    let p = tmp("rt.toml");
    g.save(&p).unwrap();
    assert_eq!(GainFile::load(&p).unwrap(), g);
}

#[test]
fn malformed_file_names_path_and_field() {
    let text = dummy()
        .to_toml_string()
        .unwrap()
        .replace("kappa = 3.5", "kappa = \"big\"");
    let p = tmp("bad.toml");
    std::fs::write(&p, text).unwrap();
    let e = GainFile::load(&p).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, GainFileError::Parse { .. }));
    assert!(msg.contains("bad.toml") && msg.contains("kappa"), "{msg}");
}

#[test]
fn missing_field_is_named() {
    let text: String = dummy()
        .to_toml_string()
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("fingerprint"))
        .map(|l| format!("{l}\n"))
        .collect();
    let e = GainFile::from_toml_str(&text, std::path::Path::new("x.toml")).unwrap_err();
    assert!(
        e.to_string().contains("fingerprint") && e.to_string().contains("x.toml"),
        "{e}"
    );
}

#[test]
fn wrong_shape_is_named() {
    let g = dummy();
    let text = g.to_toml_string().unwrap();
    // drop the last row of F
    let mut v: toml::Table = toml::from_str(&text).unwrap();
    v.get_mut("F").unwrap().as_array_mut().unwrap().pop();
    let e = GainFile::from_toml_str(
        &toml::to_string(&v).unwrap(),
        std::path::Path::new("g.toml"),
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, GainFileError::Shape { ref field, .. } if field == "F"),
        "{msg}"
    );
    assert!(msg.contains("g.toml") && msg.contains("3 rows"), "{msg}");
    // a short row of Q
    let mut v: toml::Table = toml::from_str(&text).unwrap();
    v.get_mut("Q").unwrap().as_array_mut().unwrap()[4]
        .as_array_mut()
        .unwrap()
        .pop();
    let e = GainFile::from_toml_str(
        &toml::to_string(&v).unwrap(),
        std::path::Path::new("g.toml"),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("`Q`") && e.to_string().contains("row 5"),
        "{e}"
    );
}

#[test]
fn missing_file_names_path() {
    let e = GainFile::load("/nonexistent/dir/gains.toml").unwrap_err();
    assert!(e.to_string().contains("/nonexistent/dir/gains.toml"));
}

#[test]
fn nonsense_gains_are_rejected() {
    let p = common::toy_problem([0.4, 60.0, 0.6]);
    let mut g = dummy();
    g.fingerprint = p.fingerprint.clone();
    let rep = verify(&p, &g);
    assert!(!rep.passed());
    println!("{rep}");
}

#[test]
fn fixture_certificate_verifies_and_perturbations_are_rejected() {
    let p = common::toy_problem([0.4, 60.0, 0.6]);
    let g = GainFile::load(fixture()).unwrap();
    let rep = verify(&p, &g);
    println!("{rep}");
    assert!(rep.passed(), "{rep}");

    let mut bad = g.clone();
    bad.f[(2, 5)] += 50.0 * g.f.norm();
    let rep = verify(&p, &bad);
    let v = rep.first_violation().expect("perturbed F must be rejected");
    assert_eq!(v.kind, CheckKind::GainNorm, "{rep}");
    assert!(
        rep.violations()
            .any(|c| c.kind == CheckKind::KypClosedLoop && c.vertex.as_deref() == Some("m=2")),
        "{rep}"
    );
    assert!(rep.to_string().contains("REJECTED"));

    let mut p2 = p.clone();
    p2.fingerprint = "stale".into();
    let rep = verify(&p2, &g);
    let v = rep.first_violation().unwrap();
    assert_eq!(v.kind, CheckKind::Fingerprint);
    assert!(v.detail.contains("stale"));
}

/// eq. (lmi_c4): `||F Q||_2 <= kappa (1 + 1e-6)` is checked against the file's kappa; a
/// negative or too small kappa is refused, the true norm passes.
#[test]
fn the_files_kappa_is_checked() {
    let p = common::toy_problem([0.4, 60.0, 0.6]);
    let g = GainFile::load(fixture()).unwrap();
    let fq = (g.f * g.q).singular_values().max();
    for (kappa, ok) in [
        (-1.0, false),
        (0.0, false),
        (0.999 * fq, false),
        (fq * (1.0 + 1e-7), true),
        (g.kappa, true),
    ] {
        let mut k = g.clone();
        k.kappa = kappa;
        let rep = verify(&p, &k);
        let c = rep.worst(CheckKind::GainNorm).unwrap();
        assert_eq!(c.pass, ok, "kappa = {kappa}: {c}");
        if !ok {
            assert_eq!(rep.first_violation().unwrap().kind, CheckKind::GainNorm);
        }
    }
}

/// G -> c G with P -> c P is the same exact certificate: a file scaled by the rule verifies,
/// the Q > I normalisation is checked on the LMI's own Q; a G scaled without recording it is
/// refused by the scale check.
#[test]
fn a_scaled_g_keeps_the_certificate_and_must_match_its_rule() {
    let p = common::toy_problem([0.4, 60.0, 0.6]);
    let g = GainFile::load(fixture()).unwrap();
    for c in [0.05, 8.0, 300.0] {
        let mut scaled = g.clone();
        scaled.g = g.g * c;
        scaled.scale.g_scale = c;
        scaled.scale.g_norm = g.scale.g_norm * c;
        let rep = verify(&p, &scaled);
        assert!(rep.passed(), "c = {c}: {rep}");
        let kyp = rep.worst(CheckKind::KypClosedLoop).unwrap();
        let kyp0 = verify(&p, &g)
            .worst(CheckKind::KypClosedLoop)
            .cloned()
            .unwrap();
        // Jacobi-scaled margins are invariant under (G, P) -> (c G, c P).
        assert!((kyp.margin - kyp0.margin).abs() < 1e-6 * kyp0.margin.abs().max(1e-3));

        let mut unrecorded = scaled.clone();
        unrecorded.scale.g_norm = g.scale.g_norm;
        let rep = verify(&p, &unrecorded);
        assert_eq!(
            rep.first_violation().unwrap().kind,
            CheckKind::Scale,
            "{rep}"
        );
    }
}

#[test]
fn a_non_positive_scale_is_named() {
    let text = std::fs::read_to_string(fixture())
        .unwrap()
        .replace("phi_range = 1.0", "phi_range = -2.0");
    let e = GainFile::from_toml_str(&text, std::path::Path::new("s.toml")).unwrap_err();
    assert!(matches!(e, GainFileError::NotPositive { .. }), "{e}");
    assert!(e.to_string().contains("scale.phi_range"), "{e}");
}
