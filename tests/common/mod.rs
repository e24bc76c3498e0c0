//! Helpers of the end-to-end tests that start real processes on loopback.
// Each test binary includes this module and uses a part of it.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use link::{CommandResult, Endpoint, Inbound, Link};

/// The daemon's MAVLink address.
pub const DAEMON: Endpoint = Endpoint {
    system: 1,
    component: link::MAV_COMP_ID_ONBOARD_COMPUTER,
};

/// A UDP port on 127.0.0.1 that was free a moment ago.
pub fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Processes that are killed (and reaped) when the test ends, passing or failing.
pub struct Killed(pub Vec<Child>);

impl Drop for Killed {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `fly` for the L-shape team with its committed gains: PX4 on `udpin` port `px4`, the
/// ground station on `udpin` port `gcs`, `--clock <clock>`; callers add their own flags.
pub fn l_shape_fly_args(px4: u16, gcs: u16, clock: &str) -> Vec<String> {
    [
        "fly",
        "--config",
        "config/l_shape.toml",
        "--gains",
        "config/l_shape.gains.toml",
        "--mavlink",
        &format!("udpin:127.0.0.1:{px4}"),
        "--mavlink",
        &format!("udpin:127.0.0.1:{gcs}"),
        "--clock",
        clock,
    ]
    .map(String::from)
    .to_vec()
}

/// An empty directory `scratchteam-<name>-<pid>` under the temporary directory.
pub fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("scratchteam-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `scratchteam <args>` run from the repository root, its stdout in `<out>/<name>.out`
/// and its stderr in `<out>/<name>.log`.
pub fn spawn(args: &[impl AsRef<OsStr>], out: &Path, name: &str) -> Child {
    Command::new(env!("CARGO_BIN_EXE_scratchteam"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .stdout(std::fs::File::create(out.join(format!("{name}.out"))).unwrap())
        .stderr(std::fs::File::create(out.join(format!("{name}.log"))).unwrap())
        .stdin(Stdio::null())
        .spawn()
        .unwrap()
}

/// Signal `sig` to `child`.
pub fn signal(child: &Child, sig: i32) {
    // SAFETY: plain kill(2) on a child this test spawned and has not reaped.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

/// `child`'s exit status once it exits, `None` if it still runs after `within`.
pub fn exited_within(child: &mut Child, within: Duration) -> Option<ExitStatus> {
    let deadline = Instant::now() + within;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return Some(status);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Reads the shim's stream on `shim` until a HIGHRES_IMU stamped at `t` [s] or later,
/// and returns that stamp [s]; panics if the stream pauses for 10 s.
pub async fn shim_time_at_least(shim: &Link, t: f64) -> f64 {
    loop {
        let (h, m) = tokio::time::timeout(Duration::from_secs(10), shim.recv())
            .await
            .expect("the shim's stream runs")
            .unwrap();
        if let Ok(Inbound::Imu(imu)) = link::decode::decode(&h, &m) {
            let now = imu.time_us as f64 * 1e-6;
            if now >= t {
                return now;
            }
        }
    }
}

/// As a ground station on `gcs`: a heartbeat and COMMAND_LONG `cmd` to the daemon, again
/// after `ack_wait` without an ACK (as the MAVLink command protocol does) or 300 ms after
/// an ACK that `done` does not take (the daemon needs PX4's heartbeat first), until `done`
/// takes one or `within` is over; the last ACK's result.
pub async fn command_until(
    gcs: &Link,
    cmd: link::Command,
    within: Duration,
    ack_wait: Duration,
    done: impl Fn(CommandResult) -> bool,
) -> Option<CommandResult> {
    command_until_noting(gcs, cmd, within, ack_wait, done, |_| {}).await
}

/// [`command_until`], handing every other message read meanwhile to `note` (what the
/// daemon says while it is being armed: a STATUSTEXT would otherwise be read and lost).
pub async fn command_until_noting(
    gcs: &Link,
    cmd: link::Command,
    within: Duration,
    ack_wait: Duration,
    done: impl Fn(CommandResult) -> bool,
    mut note: impl FnMut(&Inbound),
) -> Option<CommandResult> {
    let msg = link::encode::command_long(DAEMON, cmd).unwrap();
    let deadline = Instant::now() + within;
    let mut last = None;
    while Instant::now() < deadline {
        gcs.send(&link::encode::heartbeat_gcs()).await.unwrap();
        gcs.send(&msg).await.unwrap();
        let wait = tokio::time::Instant::now() + ack_wait;
        let mut answer = None;
        while let Ok(Ok((h, m))) = tokio::time::timeout_at(wait, gcs.recv()).await {
            match link::decode::decode(&h, &m) {
                Ok(Inbound::CommandAck(a)) if a.body.command == cmd.id() => {
                    answer = Some(a.body.result);
                    break;
                }
                Ok(other) => note(&other),
                Err(_) => {}
            }
        }
        match answer {
            Some(r) if done(r) => return Some(r),
            Some(r) => {
                last = Some(r);
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
            None => {}
        }
    }
    last
}
