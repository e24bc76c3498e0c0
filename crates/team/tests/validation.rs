//! One broken config per validation rule; each message must name the field.

mod common;

use common::{SQUARE, square_with};
use team::{ConfigError, Severity, Team};

fn errors(text: &str) -> ConfigError {
    match Team::from_toml(text, "broken.toml") {
        Ok(_) => panic!("the config was accepted"),
        Err(e) => e,
    }
}

/// The one error whose field path is `path`; its rendering must name file and field.
fn error_at(e: &ConfigError, path: &str) -> String {
    let found: Vec<_> = e.errors().filter(|d| d.path.to_string() == path).collect();
    assert!(!found.is_empty(), "no error at `{path}`; got:\n{e}");
    let text = found[0].render(std::path::Path::new("broken.toml"));
    assert!(
        text.contains("broken.toml") && text.contains(path),
        "{text}"
    );
    text
}

const ROBOT4: &str = "[[robot]]\nid = 4\ntype = \"A\"\nquadrant = 4\nposition = [0.3, -0.3, 0.0]\ndirection = 1\nchannel = 3\n";

#[test]
fn the_square_is_valid() {
    Team::from_toml(SQUARE, "square.toml").unwrap();
}

#[test]
fn empty_quadrant() {
    let e = errors(&SQUARE.replace(ROBOT4, ""));
    let msg = error_at(&e, "robot");
    assert!(msg.contains("quadrant 4 has no robot"), "{msg}");
}

#[test]
fn mixed_directions_in_a_quadrant() {
    let extra = "[[robot]]\nid = 5\ntype = \"A\"\nquadrant = 4\nposition = [0.35, -0.3, 0.0]\ndirection = -1\nchannel = 4\n";
    let e = errors(&SQUARE.replace(ROBOT4, &format!("{ROBOT4}\n{extra}")));
    let msg = error_at(&e, "robot[4].direction");
    assert!(msg.contains("same way"), "{msg}");
}

#[test]
fn robot_far_from_the_representative_point() {
    let extra = "[[robot]]\nid = 5\ntype = \"A\"\nquadrant = 4\nposition = [0.9, -0.9, 0.0]\ndirection = 1\nchannel = 4\n";
    let e = errors(&SQUARE.replace(ROBOT4, &format!("{ROBOT4}\n{extra}")));
    let msg = error_at(&e, "robot[4].position");
    assert!(msg.contains("robot_offset_tolerance"), "{msg}");
}

#[test]
fn no_plus_minus_pair_among_directions() {
    let e = errors(&SQUARE.replace("direction = 1", "direction = -1"));
    let msg = error_at(&e, "robot");
    assert!(msg.contains("one +1 and one -1"), "{msg}");
}

#[test]
fn singular_accel_map() {
    let text = square_with(
        "k_low = 7.0",
        "k_low = 7.0\nrobot_offset_tolerance = 10.0\nrepresentative_points = [[0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.3]]",
    );
    let e = errors(&text);
    let msg = error_at(&e, "payload.com");
    assert!(msg.contains("singular"), "{msg}");
}

#[test]
fn mass_range_reversed() {
    let e = errors(&square_with(
        "mass_range = [2.0, 5.0]",
        "mass_range = [5.0, 2.0]",
    ));
    let msg = error_at(&e, "design.mass_range");
    assert!(msg.contains("m1 = 5 is larger than m2 = 2"), "{msg}");
}

#[test]
fn cannot_hover_at_m2_is_a_warning_with_the_margin() {
    let loaded = Team::from_toml(
        &square_with("max_thrust = 15.0", "max_thrust = 5.0"),
        "weak.toml",
    )
    .unwrap();
    let w: Vec<String> = loaded
        .warnings
        .iter()
        .filter(|d| d.severity == Severity::Warning && d.path.to_string() == "design.mass_range")
        .map(|d| d.message.clone())
        .collect();
    assert_eq!(w.len(), 1, "{:?}", loaded.warnings);
    assert!(
        w[0].contains("cannot hover at m2 = 5 kg") && w[0].contains("-59 %"),
        "{}",
        w[0]
    );
}

#[test]
fn worst_single_failure_below_hover_share_is_a_warning() {
    // One robot per quadrant: losing any robot leaves its quadrant nothing.
    let light = square_with("mass_range = [2.0, 5.0]", "mass_range = [2.0, 3.0]");
    let loaded = Team::from_toml(&light, "square.toml").unwrap();
    let w: Vec<&str> = loaded
        .warnings
        .iter()
        .map(|d| d.message.as_str())
        .filter(|m| m.contains("after the worst single failure"))
        .collect();
    assert_eq!(w.len(), 4, "{:?}", loaded.warnings);
    assert!(
        w[0].contains("keeps 0.0 N") && w[0].contains("-100 %"),
        "{}",
        w[0]
    );
}

#[test]
fn unknown_key_names_field_and_line() {
    let text = square_with("mass = 3.0\n", "mass = 3.0\nmas = 3.0\n");
    let e = errors(&text);
    let msg = error_at(&e, "payload.mas");
    let line = text.lines().position(|l| l.starts_with("mas =")).unwrap() + 1;
    assert!(msg.starts_with(&format!("broken.toml:{line}:")), "{msg}");
}

#[test]
fn unknown_robot_type_and_duplicate_id() {
    let text = square_with("id = 2\ntype = \"A\"", "id = 1\ntype = \"Z\"");
    let e = errors(&text);
    assert!(error_at(&e, "robot[1].type").contains("unknown robot type `Z`"));
    assert!(error_at(&e, "robot[1].id").contains("used twice"));
}

#[test]
fn robot_outside_its_quadrant() {
    let e = errors(&square_with(
        "position = [0.3, 0.3, 0.0]",
        "position = [0.3, -0.3, 0.0]",
    ));
    assert!(error_at(&e, "robot[0].position").contains("not in quadrant 1"));
}

#[test]
fn several_errors_are_reported_at_once() {
    let text = square_with("mass_range = [2.0, 5.0]", "mass_range = [5.0, 2.0]")
        .replacen("quadrant = 3", "quadrant = 7", 1)
        .replacen("tau = [0.4, 60.0, 0.6]", "tau = [0.4, 0.1, 0.6]", 1);
    let e = errors(&text);
    for path in ["design.mass_range", "robot[2].quadrant", "design.tau"] {
        error_at(&e, path);
    }
    // and serde-level errors in several places at once
    let text = square_with("mass = 3.0\n", "mass = 3.0\nmas = 1\n")
        .replacen("channel = 2\n", "channel = 2\ncolour = \"red\"\n", 1)
        .replacen("k_high = 49.0", "k_high = \"high\"", 1);
    let e = errors(&text);
    error_at(&e, "payload.mas");
    error_at(&e, "robot[2].colour");
    error_at(&e, "design");
    assert_eq!(e.errors().count(), 3, "{e}");
}

#[test]
fn syntax_error_has_a_line() {
    let e = errors(&square_with("mass = 3.0", "mass = = 3.0"));
    let d = e.errors().next().unwrap();
    assert!(d.line.is_some(), "{e}");
}

#[test]
fn zero_feedthrough_coefficient_is_refused() {
    let e = errors(&square_with(
        "c_z = [1.0, 1.0, 0.25]",
        "c_z = [1.0, 1.0, 0.0]",
    ));
    assert!(error_at(&e, "design.c_z").contains("singular"));
}

#[test]
fn failsafe_section_defaults_and_rules() {
    let team = Team::from_toml(SQUARE, "square.toml").unwrap().team;
    assert_eq!(team.config.failsafe, team::FailsafeConfig::default());
    let text = format!(
        "{SQUARE}\n[failsafe]\nmocap_hold = 0.3\nmocap_action = \"cut\"\ngcs_timeout = 0.0\nquadrant_action = \"continue\"\nmax_input_age = 0.001\n"
    );
    let e = errors(&text);
    assert!(error_at(&e, "failsafe.gcs_timeout").contains("positive"));
    assert!(error_at(&e, "failsafe.quadrant_action").contains("moment axis"));
    assert!(error_at(&e, "failsafe.max_input_age").contains("control period"));
    assert_eq!(e.errors().count(), 3, "{e}");
    // A misspelt action is a serde error naming the section and the line.
    let text = format!("{SQUARE}\n[failsafe]\ngcs_action = \"land\"\n");
    let e = errors(&text);
    let d = e.errors().next().unwrap();
    let msg = d.render(std::path::Path::new("broken.toml"));
    assert!(msg.contains("failsafe") && msg.contains("land"), "{msg}");
    assert!(d.line.is_some(), "{msg}");
}
