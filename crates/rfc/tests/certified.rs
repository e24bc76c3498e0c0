//! The one certified loader: a committed gain file loads for its team, a stale or a tampered
//! one is refused with a typed error naming the file and the check.

use std::path::PathBuf;

use rfc::verify::CheckKind;
use rfc::{CertifiedError, GainFile, load_certified};
use team::Team;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rfc-certified-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn committed_gains_load_for_their_team_only() {
    let l_shape = Team::load(root().join("config/l_shape.toml")).unwrap().team;
    let path = root().join("config/l_shape.gains.toml");
    let ok = load_certified(&l_shape, &path).unwrap();
    assert_eq!(
        ok.vertices,
        rfc::DesignProblem::for_team(&l_shape).vertices.len()
    );

    let rectangle = Team::load(root().join("config/rectangle.toml"))
        .unwrap()
        .team;
    let e = load_certified(&rectangle, &path).unwrap_err();
    assert!(matches!(e, CertifiedError::Stale { .. }), "{e}");
    assert!(e.to_string().contains("l_shape.gains.toml"), "{e}");
}

#[test]
fn a_tampered_kappa_is_refused_by_the_gain_check() {
    let team = Team::load(root().join("config/l_shape.toml")).unwrap().team;
    let mut g = GainFile::load(root().join("config/l_shape.gains.toml")).unwrap();
    g.kappa = -1.0;
    let path = tmp("kappa.gains.toml");
    g.save(&path).unwrap();
    match load_certified(&team, &path).unwrap_err() {
        CertifiedError::Rejected {
            check, team: name, ..
        } => {
            assert_eq!(check.kind, CheckKind::GainNorm, "{check}");
            assert_eq!(name, "l_shape");
        }
        e => panic!("expected Rejected, got {e}"),
    }
    let e = load_certified(&team, &tmp("missing.gains.toml")).unwrap_err();
    assert!(matches!(e, CertifiedError::File(_)), "{e}");
}

/// The committed gain files state the k_low rule's pair; a team config that flies another
/// pair is refused naming the field, and the same file without `[switching]` (as written
/// before the rule) loads with the config's pair.
#[test]
fn a_gain_file_flies_only_the_switching_gains_it_states() {
    let mut team = Team::load(root().join("config/l_shape.toml")).unwrap().team;
    let path = root().join("config/l_shape.gains.toml");
    let g = load_certified(&team, &path).unwrap().gains;
    let sw = g.switching.clone().expect("the committed file states them");
    assert_eq!(sw, rfc::Switching::by_rule(49.0));
    team.config.design.k_low = 7.0;
    match load_certified(&team, &path).unwrap_err() {
        e @ CertifiedError::Switching { field, .. } => {
            assert_eq!(field, "design.k_low");
            assert!(e.to_string().contains("l_shape.gains.toml"), "{e}");
        }
        e => panic!("expected Switching, got {e}"),
    }
    let mut old = g;
    old.switching = None;
    let old_path = tmp("old.gains.toml");
    old.save(&old_path).unwrap();
    assert!(
        !std::fs::read_to_string(&old_path)
            .unwrap()
            .contains("[switching]")
    );
    load_certified(&team, &old_path).unwrap();
}
