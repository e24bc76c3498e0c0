//! Set-up shared by the shim's UDP tests: paths, ports, a short scenario, the team.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use link::Endpoint;
use team::Team;

pub const PX4: Endpoint = Endpoint::new(1, 1);

pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A fresh temporary directory named after `name`.
pub fn temp_dir(name: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    let dir = std::env::temp_dir().join(format!("sitl-{name}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// rectangle_step_z (hover until its 20 s step) shortened to `duration`, with the team
/// path made absolute.
pub fn short_scenario(dir: &Path, duration: f64) -> PathBuf {
    let src = workspace().join("sitl/scenarios/rectangle_step_z.toml");
    let text = std::fs::read_to_string(&src).unwrap();
    let team = workspace()
        .join("config/rectangle.toml")
        .canonicalize()
        .unwrap();
    let text = text
        .replace("duration = 40.0", &format!("duration = {duration}"))
        .replace(
            "team = \"../../config/rectangle.toml\"",
            &format!("team = {:?}", team.display().to_string()),
        );
    assert!(text.contains(&format!("duration = {duration}")));
    let path = dir.join("short.toml");
    std::fs::write(&path, text).unwrap();
    path
}

pub fn rectangle() -> Team {
    Team::load(workspace().join("config/rectangle.toml"))
        .unwrap()
        .team
}
