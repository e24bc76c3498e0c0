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
    assert!(error_at(&e, "failsafe.gcs_timeout").contains("0 s is outside 0.2..=300 s"));
    assert!(error_at(&e, "failsafe.quadrant_action").contains("moment axis"));
    assert!(
        error_at(&e, "failsafe.max_input_age")
            .contains("0.001 s is outside 0.005..=1 s (one control period up to 1 s)")
    );
    assert_eq!(e.errors().count(), 3, "{e}");
    // A misspelt action is a serde error naming the section and the line.
    let text = format!("{SQUARE}\n[failsafe]\ngcs_action = \"land\"\n");
    let e = errors(&text);
    let d = e.errors().next().unwrap();
    let msg = d.render(std::path::Path::new("broken.toml"));
    assert!(msg.contains("failsafe") && msg.contains("land"), "{msg}");
    assert!(d.line.is_some(), "{msg}");
}

#[test]
fn security_section_names_the_sources_that_must_sign() {
    let team = Team::from_toml(SQUARE, "square.toml").unwrap().team;
    assert!(team.config.security.require_signed.is_empty());
    let text = format!("{SQUARE}\n[security]\nrequire_signed = [\"px4\", \"mocap\"]\n");
    let team = Team::from_toml(&text, "square.toml").unwrap().team;
    assert_eq!(
        team.config.security.require_signed,
        [team::SignedSource::Px4, team::SignedSource::Mocap]
    );
    // An unknown source names the section, the value and the line.
    let text = format!("{SQUARE}\n[security]\nrequire_signed = [\"gps\"]\n");
    let e = errors(&text);
    let d = e.errors().next().unwrap();
    let msg = d.render(std::path::Path::new("broken.toml"));
    assert!(msg.contains("security") && msg.contains("gps"), "{msg}");
    assert!(d.line.is_some(), "{msg}");
}

/// A field whose value is outside its plausible range is refused at that field, and the
/// message says the value and the range. `$from` must occur in SQUARE, or `$from` is
/// "[failsafe]" / "[flight]" / "[pid]" and the section is appended.
macro_rules! out_of_range {
    ($($name:ident: $from:expr => $to:expr, $path:expr, $says:expr;)*) => {$(
        #[test]
        fn $name() {
            let text = with_field($from, $to);
            let e = errors(&text);
            let msg = error_at(&e, $path);
            assert!(msg.contains($says), "expected `{}` in: {msg}", $says);
        }
    )*};
}

fn with_field(from: &str, to: &str) -> String {
    if from.starts_with('[') && !SQUARE.contains(from) {
        format!("{SQUARE}\n{from}\n{to}\n")
    } else {
        square_with(from, to)
    }
}

out_of_range! {
    robot_id_zero: "id = 1\n" => "id = 0\n", "robot[0].id",
        "robot id 0 is outside 1..=65535: ids start at 1 because MAV_CMD_INJECT_FAILURE instance 0 means every robot";
    robot_id_beyond_the_injection_instance: "id = 4\n" => "id = 65536\n", "robot[3].id",
        "robot id 65536 is outside 1..=65535";
    channel_beyond_the_motor_messages: "channel = 3" => "channel = 4294967295", "robot[3].channel",
        "motor channel 4294967295 is outside 0..=2047";
    payload_mass: "mass = 3.0" => "mass = 1e308", "payload.mass", "1e308 kg is outside 0.01..=10000 kg";
    payload_inertia: "inertia = [0.4, 0.4, 0.5]" => "inertia = [0.4, 0.4, 0.0]", "payload.inertia[2]",
        "0 kg m^2 is outside 1e-6..=1e5 kg m^2";
    payload_com: "com = [0.0, 0.0, 0.0]" => "com = [0.0, 1e308, 0.0]", "payload.com[1]",
        "1e308 m is outside -100..=100 m";
    max_thrust: "max_thrust = 15.0" => "max_thrust = 1e308", "robot_type[0].max_thrust",
        "1e308 N is outside 0.01..=1000 N";
    c_q: "c_q = 0.162" => "c_q = 1e308", "robot_type[0].c_q", "1e308 m is outside 0.0001..=1 m";
    motor_time_constant: "motor_time_constant = 0.01" => "motor_time_constant = 1e-9",
        "robot_type[0].motor_time_constant", "1e-9 s is outside 0.001..=1 s";
    thr_mdl_fac: "motor_time_constant = 0.01" => "motor_time_constant = 0.01\nthrust_curve = { thr_mdl_fac = 1.5 }",
        "robot_type[0].thrust_curve.thr_mdl_fac", "1.5 is outside 0..=1";
    robot_position: "position = [0.3, 0.3, 0.0]" => "position = [0.3, 0.3, 1e308]", "robot[0].position[2]",
        "1e308 m is outside -100..=100 m";
    design_mass_range: "mass_range = [2.0, 5.0]" => "mass_range = [2.0, 1e308]", "design.mass_range[1]",
        "1e308 kg is outside 0.01..=10000 kg";
    com_range_vertex: "com_range = [[0.05, 0.05]," => "com_range = [[0.05, nan],", "design.com_range[0][1]",
        "NaN m is outside -100..=100 m";
    representative_point: "k_low = 7.0" => "k_low = 7.0\nrepresentative_points = [[0.3, 0.3], [-0.3, 0.3], [-0.3, -0.3], [1e308, -0.3]]",
        "design.representative_points[3][0]", "1e308 m is outside -100..=100 m";
    robot_offset_tolerance: "k_low = 7.0" => "k_low = 7.0\nrobot_offset_tolerance = -0.1",
        "design.robot_offset_tolerance", "-0.1 m is outside 0..=100 m";
    output_coefficient: "c_y = [1.0, 2.0, 1.5, 0.5, 0.06]" => "c_y = [1.0, 2.0, 1e308, 0.5, 0.06]",
        "design.c_y[2]", "1e308 is outside -1000..=1000";
    pole_rate: "tau = [0.4, 60.0, 0.6]" => "tau = [0.4, 1e308, 0.6]", "design.tau[1]",
        "1e308 1/s is outside 0.001..=10000 1/s";
    sector_tangent: "tau = [0.4, 60.0, 0.6]" => "tau = [0.4, 60.0, 0.0]", "design.tau[2]",
        "0 is outside 0.001..=1000";
    k_high: "k_high = 49.0" => "k_high = 1e308", "design.k_high", "1e308 is outside 0.001..=10000";
    k_low: "k_low = 7.0" => "k_low = 0.0", "design.k_low", "0 is outside 0.001..=10000";
    lmi_margin: "k_low = 7.0" => "k_low = 7.0\nlmi_margin = 0.5", "design.lmi_margin",
        "0.5 is outside 1e-12..=0.1";
    pid_bandwidth: "[pid]" => "bandwidth = [0.3, 0.3, 1e308, 0.4]\nseparation = 3.0\nintegral_ratio = 4.0",
        "pid.bandwidth[2]", "1e308 rad/s is outside 0.001..=100 rad/s";
    pid_separation: "[pid]" => "bandwidth = [0.3, 0.3, 0.3, 0.4]\nseparation = 1.0\nintegral_ratio = 4.0",
        "pid.separation", "1 is outside 1.1..=100";
    pid_integral_ratio: "[pid]" => "bandwidth = [0.3, 0.3, 0.3, 0.4]\nseparation = 3.0\nintegral_ratio = 0.0",
        "pid.integral_ratio", "0 is outside 0.1..=1000";
    gravity: "[flight]" => "g = 1e308", "flight.g", "1e308 m/s^2 is outside 1..=20 m/s^2";
    control_period_too_short: "[flight]" => "control_period = 1e-9", "flight.control_period",
        "1e-9 s is outside 0.0005..=0.1 s";
    control_period_too_long: "[flight]" => "control_period = 1e308", "flight.control_period",
        "1e308 s is outside 0.0005..=0.1 s";
    u0_cutoff: "[flight]" => "u0_cutoff_hz = 150.0", "flight.u0_cutoff_hz",
        "150 Hz is outside 0.01..=100 Hz (up to Nyquist of the control period)";
    u0_design_mass: "[flight]" => "u0_design_mass = 1e308", "flight.u0_design_mass",
        "1e308 kg is outside 0.01..=10000 kg";
    max_input_age: "[failsafe]" => "max_input_age = 1e308", "failsafe.max_input_age",
        "1e308 s is outside 0.005..=1 s";
    mocap_hold: "[failsafe]" => "mocap_hold = 1e300", "failsafe.mocap_hold",
        "1e300 s is outside 0.01..=10 s";
    pose_hold: "[failsafe]" => "pose_hold = 1e308", "failsafe.pose_hold", "1e308 s is outside 0.01..=2 s";
    px4_timeout: "[failsafe]" => "px4_timeout = 1e308", "failsafe.px4_timeout",
        "1e308 s is outside 0.2..=10 s";
    gcs_timeout: "[failsafe]" => "gcs_timeout = 1e308", "failsafe.gcs_timeout",
        "1e308 s is outside 0.2..=300 s";
    max_tilt: "[failsafe]" => "max_tilt_deg = 1.0", "failsafe.max_tilt_deg", "1 deg is outside 10..=90 deg";
    descent_rate: "[failsafe]" => "descent_rate = 1e-300", "failsafe.descent_rate",
        "1e-300 m/s is outside 0.05..=3 m/s";
    ground_z: "[failsafe]" => "ground_z = -1e308", "failsafe.ground_z", "-1e308 m is outside -100..=100 m";
    land_height: "[failsafe]" => "land_height = 1e308", "failsafe.land_height",
        "1e308 m is outside 0.005..=1 m";
}

#[test]
fn more_robots_than_the_daemon_carries_are_refused() {
    let extra: String = (5..=65)
        .map(|id| {
            format!(
                "[[robot]]\nid = {id}\ntype = \"A\"\nquadrant = 1\nposition = [0.3, 0.3, 0.0]\ndirection = -1\nchannel = {}\n\n",
                id - 1
            )
        })
        .collect();
    let e = errors(&square_with("[design]", &format!("{extra}[design]")));
    let msg = error_at(&e, "robot");
    assert!(
        msg.contains("the team has 65 robots, at most 64 are supported"),
        "{msg}"
    );
    // 64 robots (the same file without the last one) load.
    let last = extra.rfind("[[robot]]").unwrap();
    Team::from_toml(
        &square_with("[design]", &format!("{}[design]", &extra[..last])),
        "square64.toml",
    )
    .unwrap();
}

#[test]
fn the_edges_of_the_ranges_are_accepted() {
    let text = square_with("[design]", "[design]\nlmi_margin = 0.1")
        .replacen("id = 4\n", "id = 65535\n", 1)
        .replacen("channel = 3", "channel = 2047", 1)
        + "\n[flight]\ncontrol_period = 0.0005\n[failsafe]\nmocap_hold = 10.0\npose_hold = 0.01\nmax_input_age = 1.0\ngcs_timeout = 300.0\npx4_timeout = 0.2\nmax_tilt_deg = 90.0\n";
    let loaded = Team::from_toml(&text, "edges.toml").unwrap();
    assert_eq!(loaded.team.robots[3].id, 65535);
    assert_eq!(loaded.team.robots[3].channel, 2047);
}

#[test]
fn a_device_or_a_file_larger_than_the_cap_is_refused_naming_the_file() {
    let e = Team::load("/dev/zero").unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("/dev/zero: error: (top level): cannot read the file: it is a device, not a regular file"),
        "{text}"
    );
    // A file just over the cap is refused naming the cap; the square, padded to the cap
    // with a comment, loads.
    let dir = std::env::temp_dir().join(format!("team-cap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cap = team::limits::MAX_FILE_BYTES as usize;
    let padding = cap - SQUARE.len() - 2;
    let at_cap = format!("{SQUARE}#{}\n", "x".repeat(padding));
    assert_eq!(at_cap.len(), cap);
    let path = dir.join("at_cap.toml");
    std::fs::write(&path, &at_cap).unwrap();
    Team::load(&path).unwrap();
    std::fs::write(&path, at_cap + "\n").unwrap();
    let e = Team::load(&path).unwrap_err();
    assert!(e.to_string().contains("longer than 1048576 bytes"), "{e}");
    std::fs::remove_dir_all(dir).ok();
}
