//! A scripted ground station: follows the SITL shim's sim time on its ground-station
//! stream and sends the scenario's operator actions to the daemon(s) at their times —
//! arm, the u0 latch (MAV_CMD_USER_1), the references (SET_POSITION_TARGET_LOCAL_NED) and
//! the failure injections (MAV_CMD_INJECT_FAILURE) — checking every COMMAND_ACK.
//! `scratchteam demo` and the end-to-end tests fly with it.

use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, bail};
use link::{Command, CommandResult, Endpoint, Inbound, Link, ReferenceCmd};
use nalgebra::Vector3;
use scenario::ScenarioFile;
use scenario::file::EventSpec;
use tokio::sync::mpsc;

/// The ground station's identity (system 255, component 190: MISSIONPLANNER).
pub const GCS: Endpoint = Endpoint {
    system: 255,
    component: 190,
};

/// The signing configuration of a `--signing-key FILE` option (errors name the file).
pub fn signing(key: Option<&std::path::Path>) -> anyhow::Result<Option<link::SigningConfig>> {
    key.map(|path| {
        crate::signing_key::warn_if_exposed(path);
        link::SigningConfig::from_key_file(path, 0)
            .with_context(|| format!("--signing-key {}", path.display()))
    })
    .transpose()
}

/// A ground-station link (system 255, component 190), signed when `signing` is given.
pub async fn connect(address: &str, signing: Option<link::SigningConfig>) -> anyhow::Result<Link> {
    link::LinkSet::new(signing, None)
        .open(address, GCS)
        .await
        .with_context(|| format!("connecting to {address}"))
}

/// What the ground station did, for the demo's report and the tests.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct GcsLog {
    /// (sim time [s], action, result) per action.
    pub actions: Vec<(f64, String, String)>,
}

/// One operator action at a sim time.
#[derive(Debug, Clone)]
enum Action {
    LatchU0,
    Reference(ReferenceCmd),
    Failure { robot: u32, off: bool },
}

fn schedule(file: &ScenarioFile) -> Vec<(f64, Action)> {
    let s = &file.scenario;
    let mut out: Vec<(f64, Action)> = Vec::new();
    if let Some(t) = s.u0_latch_time {
        out.push((t, Action::LatchU0));
    }
    for r in s.references.iter().skip(1) {
        out.push((
            r.time,
            Action::Reference(ReferenceCmd {
                position: Vector3::from(r.position),
                yaw: Some(r.yaw),
            }),
        ));
    }
    for e in &s.events {
        match e {
            EventSpec::Failure { time, robot } => out.push((
                *time,
                Action::Failure {
                    robot: *robot,
                    off: true,
                },
            )),
            EventSpec::Restore { time, robot } => out.push((
                *time,
                Action::Failure {
                    robot: *robot,
                    off: false,
                },
            )),
            _ => {}
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// A daemon as the ground station sees it: its link, and the COMMAND_ACKs a background
/// task drains from it (the daemon's telemetry would otherwise fill the socket's buffer
/// between commands and an ACK arriving then would be dropped).
struct Daemon {
    link: Arc<Link>,
    acks: mpsc::UnboundedReceiver<link::CommandAck>,
}

/// Flies the scenario's operator script: `shim` receives the shim's ground-station
/// stream (for sim time), `daemons` reach each daemon (target system 1, component 191).
/// With `land_at`, the script ends with MAV_CMD_NAV_LAND to every daemon at that sim
/// time (the team lands and is disarmed before the scenario ends).
pub async fn fly(
    file: &ScenarioFile,
    shim: Link,
    daemons: Vec<Link>,
    land_at: Option<f64>,
) -> anyhow::Result<GcsLog> {
    // Follow the shim's clock continuously, so that the time an action waits for is the
    // newest step's, not that of a backlog of queued messages.
    let (clock, mut sim) = tokio::sync::watch::channel(-1.0_f64);
    let mut tasks = vec![tokio::spawn(async move {
        while let Ok(t) = sim_time(&shim).await {
            if clock.send(t).is_err() {
                break;
            }
        }
    })];
    let mut handles = Vec::new();
    for d in daemons {
        let link = Arc::new(d);
        // A ground station's 1 Hz HEARTBEAT, as QGroundControl sends it: the daemon's
        // link-loss failsafe watches it (docs/safety.md).
        let hb = link.clone();
        tasks.push(tokio::spawn(async move {
            let mut every = tokio::time::interval(Duration::from_secs(1));
            loop {
                every.tick().await;
                if let Err(e) = hb.send(&link::encode::heartbeat_gcs()).await {
                    tracing::warn!("ground-station heartbeat: {e}");
                }
            }
        }));
        let (tx, acks) = mpsc::unbounded_channel();
        let rx = link.clone();
        tasks.push(tokio::spawn(async move {
            while let Ok((header, m)) = rx.recv().await {
                if let Ok(Inbound::CommandAck(ack)) = link::decode::decode(&header, &m)
                    && tx.send(ack.body).is_err()
                {
                    break;
                }
            }
        }));
        handles.push(Daemon { link, acks });
    }
    // A line every few seconds of wall time: a real-time flight is otherwise silent
    // between its actions.
    let mut watch = sim.clone();
    let duration = file.scenario.duration;
    tasks.push(tokio::spawn(async move {
        let mut every = tokio::time::interval(PROGRESS_EVERY);
        every.tick().await;
        loop {
            every.tick().await;
            let t = *watch.borrow_and_update();
            if t >= 0.0 {
                eprintln!("demo: flight time {t:.1} s of {duration:.1} s");
            }
        }
    }));
    let result = match script(file, &mut sim, &mut handles).await {
        Ok(log) => match land_at {
            Some(t) => land(log, t, &mut sim, &mut handles).await,
            None => Ok(log),
        },
        Err(e) => Err(e),
    };
    // The operator stays on the link (heartbeats, ACKs) until the flight is over: a ground
    // station that went quiet after its last action would start the daemon's link-loss
    // descent (docs/safety.md), which is not what the scenario flies.
    let result = match result {
        Ok(log) => {
            // An error here is the shim's stream ending or stopping: the flight is over.
            let _ = wait_until(&mut sim, duration).await;
            Ok(log)
        }
        Err(e) => Err(e),
    };
    for t in tasks {
        t.abort();
    }
    result
}

/// PX4's heartbeat period (1 Hz) and a margin: by then every daemon has heard PX4.
const PX4_HEARTBEAT_WAIT: Duration = Duration::from_millis(1_100);

/// How often the ground station reports the flight time on stderr.
const PROGRESS_EVERY: Duration = Duration::from_secs(5);

async fn script(
    file: &ScenarioFile,
    sim: &mut tokio::sync::watch::Receiver<f64>,
    daemons: &mut [Daemon],
) -> anyhow::Result<GcsLog> {
    let mut log = GcsLog::default();
    let mut shown = 0;
    let target = Endpoint {
        system: 1,
        component: link::MAV_COMP_ID_ONBOARD_COMPUTER,
    };
    // Arm every daemon: each runs the offboard handshake with the PX4 face of the shim,
    // which it can only do once it has heard PX4's (1 Hz) heartbeat. Wait one heartbeat
    // period first, so that every daemon has heard PX4 before any arms: a daemon that
    // refuses the first ARM ("no PX4 heartbeat") while another accepts it starts its
    // warm-up a round later, and in lockstep PX4, armed by the first handshake, flies
    // the late daemon's robots on its warm-up stream (a two-daemon rectangle tipped over
    // 0.47 s into the flight that way).
    wait_until(sim, 0.0).await?;
    tokio::time::sleep(PX4_HEARTBEAT_WAIT).await;
    arm_all(daemons, target).await?;
    for k in 0..daemons.len() {
        log.actions
            .push((0.0, format!("arm daemon {k}"), "ACCEPTED".into()));
    }
    for (time, action) in schedule(file) {
        show_new(&log, &mut shown);
        let now = wait_until(sim, time).await?;
        match action {
            Action::LatchU0 => {
                for d in daemons.iter_mut() {
                    let r = command(d, target, Command::LatchU0, true).await?;
                    log.actions.push((now, "latch u0".into(), result_name(r)));
                }
            }
            Action::Reference(r) => {
                let msg = link::encode::set_position_target(target, (now * 1e6) as u64, &r);
                for d in daemons.iter() {
                    d.link.send(&msg).await.context("sending the reference")?;
                }
                log.actions.push((
                    now,
                    format!("reference {:?}", r.position.as_slice()),
                    "sent".into(),
                ));
            }
            Action::Failure { robot, off } => {
                // Only the daemon hosting the robot answers.
                let mut answered = None;
                for d in daemons.iter_mut() {
                    let cmd = Command::InjectFailure {
                        instance: robot,
                        off,
                    };
                    if let Some(r) = command(d, target, cmd, false).await? {
                        answered = Some(r);
                    }
                }
                let what = format!("robot {robot} {}", if off { "off" } else { "ok" });
                match answered {
                    Some(CommandResult::Accepted) => {
                        log.actions.push((now, what, "ACCEPTED".into()))
                    }
                    other => bail!("failure injection {what} at {now:.2} s: {other:?}"),
                }
            }
        }
    }
    show_new(&log, &mut shown);
    Ok(log)
}

/// MAV_CMD_NAV_LAND to every daemon at sim time `t`: each lands its robots (the descent
/// at the team's rate, touchdown, disarm; docs/safety.md).
async fn land(
    mut log: GcsLog,
    t: f64,
    sim: &mut tokio::sync::watch::Receiver<f64>,
    daemons: &mut [Daemon],
) -> anyhow::Result<GcsLog> {
    let now = wait_until(sim, t).await?;
    let target = Endpoint {
        system: 1,
        component: link::MAV_COMP_ID_ONBOARD_COMPUTER,
    };
    let mut shown = log.actions.len();
    for (k, d) in daemons.iter_mut().enumerate() {
        let r = command(d, target, Command::Land, true).await?;
        log.actions
            .push((now, format!("land daemon {k}"), result_name(r)));
    }
    show_new(&log, &mut shown);
    Ok(log)
}

/// Prints the actions logged since the last call on stderr, as they happen.
fn show_new(log: &GcsLog, shown: &mut usize) {
    for (t, what, result) in &log.actions[*shown..] {
        eprintln!("demo: {t:7.2} s  {what}: {result}");
    }
    *shown = log.actions.len();
}

/// Sends a COMMAND_LONG and waits for its ACK (resending twice); `None` when no ACK came
/// and `must_answer` is false (the daemon does not host that robot).
/// ARM to every daemon at once, again every 500 ms to each one not yet armed, until every
/// one has answered ACCEPTED (20 s at most). Together, because a daemon starts its motor
/// stream only on the ARM (docs/daemon.md): in lockstep the shim, armed by the first
/// handshake, waits for every robot's command, and a daemon armed after the others would
/// leave its robots unanswered.
async fn arm_all(daemons: &mut [Daemon], target: Endpoint) -> anyhow::Result<()> {
    let arm = Command::Arm(true);
    let msg = link::encode::command_long(target, arm)?;
    let mut last: Vec<Option<CommandResult>> = vec![None; daemons.len()];
    let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
    loop {
        let waiting = |r: &Option<CommandResult>| *r != Some(CommandResult::Accepted);
        if !last.iter().any(waiting) {
            return Ok(());
        }
        if tokio::time::Instant::now() >= deadline {
            let k = last.iter().position(waiting).unwrap_or(0);
            bail!("daemon {k} refused to arm: {:?}", last[k]);
        }
        for (d, r) in daemons.iter().zip(&last) {
            if waiting(r) {
                d.link.send(&msg).await.context("sending a command")?;
            }
        }
        let round = tokio::time::Instant::now() + Duration::from_millis(500);
        for (d, r) in daemons.iter_mut().zip(last.iter_mut()) {
            while waiting(r)
                && let Ok(Some(ack)) = tokio::time::timeout_at(round, d.acks.recv()).await
            {
                if ack.command == arm.id() {
                    *r = Some(ack.result);
                }
            }
        }
        tokio::time::sleep_until(round).await;
    }
}

async fn command(
    d: &mut Daemon,
    target: Endpoint,
    cmd: Command,
    must_answer: bool,
) -> anyhow::Result<Option<CommandResult>> {
    let msg = link::encode::command_long(target, cmd)?;
    while d.acks.try_recv().is_ok() {} // answers to earlier commands
    let wait = Duration::from_millis(if must_answer { 2000 } else { 300 });
    for _ in 0..3 {
        d.link.send(&msg).await.context("sending a command")?;
        let deadline = tokio::time::Instant::now() + wait;
        while let Ok(Some(ack)) = tokio::time::timeout_at(deadline, d.acks.recv()).await {
            if ack.command == cmd.id() {
                return Ok(Some(ack.result));
            }
        }
        if !must_answer {
            return Ok(None);
        }
    }
    bail!("no COMMAND_ACK for {cmd:?}")
}

/// Waits until the shim's clock reaches `t` [s]; returns the time seen.
async fn wait_until(sim: &mut tokio::sync::watch::Receiver<f64>, t: f64) -> anyhow::Result<f64> {
    loop {
        let now = *sim.borrow_and_update();
        if now >= t {
            return Ok(now);
        }
        tokio::time::timeout(Duration::from_secs(10), sim.changed())
            .await
            .context("the SITL shim's stream stopped")?
            .context("the SITL shim's stream ended")?;
    }
}

fn result_name(r: Option<CommandResult>) -> String {
    match r {
        Some(CommandResult::Accepted) => "ACCEPTED".into(),
        Some(other) => format!("{other:?}"),
        None => "no answer".into(),
    }
}

/// The shim's sim time from its next HIGHRES_IMU [s].
async fn sim_time(shim: &Link) -> anyhow::Result<f64> {
    loop {
        let (header, m) = tokio::time::timeout(Duration::from_secs(10), shim.recv())
            .await
            .context("the SITL shim's stream stopped")??;
        if let Ok(Inbound::Imu(imu)) = link::decode::decode(&header, &m) {
            return Ok(imu.time_us as f64 * 1e-6);
        }
    }
}
