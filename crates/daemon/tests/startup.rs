//! Start-up refusals: tampered gain file, unknown robot ids, motor layouts the link
//! encoder cannot carry.

use std::path::PathBuf;
use std::time::Instant;

use daemon::{FlyOptions, prepare};
use link::MotorOutput;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn opts() -> FlyOptions {
    FlyOptions::new(
        root().join("config/l_shape.toml"),
        root().join("config/l_shape.gains.toml"),
    )
}

#[test]
fn committed_gains_verify() {
    let t = Instant::now();
    let s = prepare(&opts()).expect("committed gain file verifies");
    eprintln!("prepare took {:?}", t.elapsed());
    assert_eq!(s.hosted.len(), 10);
}

#[test]
fn tampered_gain_file_is_refused_naming_the_violation() {
    let mut gains = rfc::GainFile::load(root().join("config/l_shape.gains.toml")).unwrap();
    gains.f[(2, 2)] += 25.0;
    let dir = std::env::temp_dir().join(format!("daemon-startup-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tampered.gains.toml");
    gains.save(&path).unwrap();

    let team = team::Team::load(root().join("config/l_shape.toml"))
        .unwrap()
        .team;
    let report = rfc::verify(&rfc::DesignProblem::for_team(&team), &gains);
    let first = report
        .first_violation()
        .expect("tampering breaks the certificate")
        .to_string();

    let mut o = opts();
    o.gains = path;
    let err = prepare(&o).unwrap_err().to_string();
    assert!(err.contains("refusing to fly"), "{err}");
    assert!(err.contains("first violation"), "{err}");
    assert!(err.contains(&first), "{err}\nexpected: {first}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn fly_refuses_before_opening_a_socket() {
    let mut o = opts();
    o.gains = root().join("config/rectangle.gains.toml");
    let (_stop, stops) = tokio::sync::mpsc::unbounded_channel();
    let fly = daemon::fly(o, stops);
    let err = tokio::time::timeout(std::time::Duration::from_secs(60), fly)
        .await
        .expect("refused at start-up")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("first violation") || err.contains("fingerprint"),
        "{err}"
    );
}

#[test]
fn unknown_robot_id_is_refused() {
    let mut o = opts();
    o.robots = Some(vec![3, 11]);
    let err = prepare(&o).unwrap_err().to_string();
    assert!(err.contains("robot id 11 is not in team"), "{err}");
}

#[test]
fn any_subset_may_share_a_motor_message() {
    // Channels hosted elsewhere travel as NaN ("not mine"), so robots 1..4 and 5..10 can
    // share HIL_ACTUATOR_CONTROLS or actuator group 0 between two daemons.
    let mut o = opts();
    o.output = MotorOutput::HilActuatorControls;
    o.robots = Some(vec![1, 2, 3, 4]);
    assert_eq!(prepare(&o).unwrap().hosted.len(), 4);
    o.output = MotorOutput::ActuatorControlTarget { group: 0 };
    o.robots = Some((5..=10).collect());
    assert_eq!(prepare(&o).unwrap().hosted.len(), 6);
}
