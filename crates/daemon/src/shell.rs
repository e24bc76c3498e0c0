//! The decision core's async shell: it reads the clock, turns what arrives (ticks, the
//! receive tasks' events, stop requests, a 20 ms housekeeping beat) into the core's
//! inputs, and performs the core's outputs in order: sends on the links, STATUSTEXT,
//! snapshots to the robot tasks and the writer, requests to the robot tasks, log records.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use link::{Endpoint, Link, Severity, encode};
use tokio::sync::{broadcast, mpsc, watch};

use crate::clock::Tick;
use crate::core::{Core, Input, Level, Output, StopRequest};
use crate::dds::Px4DdsSide;
use crate::options::Clock;
use crate::recorders::RecorderWatch;
use crate::report::Metrics;
use crate::robot::{RobotCmd, Snapshot};
use crate::rx::{Event, Shared};

/// How recently a sender must have passed a link's peer rule to get the alerts: five
/// ground-station heartbeats.
const ALERT_PEERS_WITHIN: Duration = Duration::from_secs(5);
/// The same for the daemon's heartbeat, STATUSTEXT and telemetry: the link's peer (the
/// operator) and every listener heard within it (`scratchteam status`, whose frames do
/// not move the peer: docs/security.md).
pub(crate) const LISTENERS_WITHIN: Duration = ALERT_PEERS_WITHIN;

/// The housekeeping beat.
const HOUSEKEEPING: Duration = Duration::from_millis(20);

pub(crate) struct Shell {
    pub core: Core,
    pub clock: Clock,
    pub links: Vec<Arc<Link>>,
    pub shared: Arc<Shared>,
    pub metrics: Arc<Mutex<Metrics>>,
    pub robot_cmds: Vec<mpsc::UnboundedSender<RobotCmd>>,
    /// The only sender of the snapshot channel: dropped after the last snapshot, which
    /// ends the robot tasks and the writer.
    pub snapshots: Option<broadcast::Sender<Arc<Snapshot>>>,
    /// PX4 over DDS: its commands go out as VehicleCommand.
    pub dds: Option<Arc<Px4DdsSide>>,
    /// The daemon's id (the VehicleCommand's source).
    pub me: Endpoint,
    /// The flight records, polled for failures at the housekeeping beat.
    pub recorders: Vec<RecorderWatch>,
}

async fn next_tick(rx: &mut Option<watch::Receiver<Option<Tick>>>) -> Option<Tick> {
    match rx {
        Some(rx) => loop {
            rx.changed().await.ok()?;
            if let Some(t) = *rx.borrow_and_update() {
                return Some(t);
            }
        },
        None => std::future::pending().await,
    }
}

/// The next stop request; pending forever once the channel is closed (nobody can ask).
async fn next_stop(rx: &mut mpsc::UnboundedReceiver<StopRequest>) -> StopRequest {
    match rx.recv().await {
        Some(r) => r,
        None => std::future::pending().await,
    }
}

impl Shell {
    /// Run until the core has sent its last snapshot (a stop request handled, or every
    /// input gone).
    pub async fn run(
        mut self,
        mut events: mpsc::Receiver<Event>,
        mut ticks: Option<watch::Receiver<Option<Tick>>>,
        mut stops: mpsc::UnboundedReceiver<StopRequest>,
    ) -> Self {
        let mut housekeeping = tokio::time::interval(HOUSEKEEPING);
        housekeeping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        while !self.core.finished() {
            tokio::select! {
                biased;
                r = next_stop(&mut stops) => self.handle(Input::Stop(r)).await,
                t = next_tick(&mut ticks) => match t {
                    Some(t) => self.tick(t).await,
                    None => self.handle(Input::InputsClosed).await,
                },
                ev = events.recv() => match ev {
                    Some(ev) => self.event(ev).await,
                    None => self.handle(Input::InputsClosed).await,
                },
                _ = housekeeping.tick() => self.housekeeping().await,
            }
        }
        self
    }

    async fn tick(&mut self, tick: Tick) {
        // A copy: the receive tasks keep writing while the core decides.
        let latest = self.shared.latest().clone();
        let out = self.core.handle(
            Input::Tick {
                tick,
                latest: &latest,
            },
            Instant::now(),
        );
        self.perform(out).await;
        // On the flight thread's one-thread runtime: let the robot tasks and the writer
        // this tick woke run before the next event is handled.
        tokio::task::yield_now().await;
    }

    async fn event(&mut self, ev: Event) {
        match ev {
            Event::Tick(t) => self.tick(t).await,
            Event::Input(input) => self.handle(input).await,
        }
    }

    async fn housekeeping(&mut self) {
        let now = Instant::now();
        let faults: Vec<_> = self
            .recorders
            .iter_mut()
            .filter_map(|r| r.poll(now))
            .collect();
        for f in faults {
            self.handle(Input::RecorderFault(f)).await;
        }
        self.handle(Input::Housekeeping).await;
    }

    async fn handle(&mut self, input: Input<'_>) {
        let out = self.core.handle(input, Instant::now());
        self.perform(out).await;
    }

    /// After the writer sent its zeros: the core's goodbye (PX4 disarmed if it armed it).
    pub async fn finish(&mut self) {
        let out = self.core.finish();
        self.perform(out).await;
    }

    pub async fn perform(&mut self, out: Vec<Output>) {
        for o in out {
            match o {
                Output::Send { link, msg } => self.send(link, &msg).await,
                Output::Heartbeat {
                    px4_link,
                    onboard,
                    vehicle,
                } => {
                    for k in 0..self.links.len() {
                        let hb = match px4_link {
                            Some(p) if p != k => &vehicle,
                            _ => &onboard,
                        };
                        self.send_to_listeners(k, hb).await;
                    }
                }
                Output::Px4Command { to, command, .. } if self.dds.is_some() => {
                    self.dds_command(to, command)
                }
                Output::Px4Command { link, to, command } => {
                    match encode::command_long(to, command) {
                        Ok(m) => self.send(link, &m).await,
                        Err(e) => tracing::error!("cannot encode {command:?}: {e}"),
                    }
                }
                Output::Ack {
                    link,
                    to,
                    command,
                    result,
                } => match encode::command_ack(to, command, result) {
                    Ok(m) => self.send(link, &m).await,
                    Err(e) => tracing::warn!("cannot ACK command {command}: {e}"),
                },
                Output::Status { severity, text } => self.status(severity, &text).await,
                Output::Alert { severity, text } => self.alert(severity, &text).await,
                Output::Snapshot(s) => {
                    let last = s.last;
                    if let Some(tx) = &self.snapshots {
                        let _ = tx.send(s);
                    }
                    if last {
                        self.snapshots = None;
                    }
                }
                Output::Robot { robot, cmd } => {
                    let _ = self.robot_cmds[robot].send(cmd);
                }
                Output::Log { level, text } => match level {
                    Level::Info => tracing::info!("{text}"),
                    Level::Warn => tracing::warn!("{text}"),
                    Level::Error => tracing::error!("{text}"),
                },
                Output::LogStats => {
                    let decode_errors = self
                        .shared
                        .decode_errors
                        .load(std::sync::atomic::Ordering::Relaxed);
                    self.metrics
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .log_window(self.clock.real_time(), decode_errors);
                }
            }
        }
    }

    fn dds_command(&self, to: Endpoint, command: link::Command) {
        let Some(side) = &self.dds else { return };
        match crate::dds::vehicle_command(command, to, self.me) {
            Some(c) => {
                if let Err(e) = side.command(&c) {
                    tracing::warn!("DDS: VehicleCommand {}: {e}", c.command);
                }
            }
            None => tracing::error!("{command:?} has no VehicleCommand over DDS here"),
        }
    }

    async fn send(&self, link: usize, msg: &link::mav::MavMessage) {
        if let Err(e) = self.links[link].send(msg).await {
            tracing::warn!("link {link}: send failed: {e}");
        }
    }

    /// STATUSTEXT on every link, to each link's peer and to every sender that passed the
    /// link's peer rule within [`ALERT_PEERS_WITHIN`]: every authenticated ground station
    /// heard recently sees "motors off", not only the last one that spoke.
    async fn alert(&self, sev: Severity, text: &str) {
        tracing::info!("STATUSTEXT {sev:?} (to every recent peer): {text}");
        for m in encode::statustext(sev, text) {
            for (k, link) in self.links.iter().enumerate() {
                if let Err(e) = link.send_to_recent_peers(&m, ALERT_PEERS_WITHIN).await {
                    tracing::warn!("link {k}: send failed: {e}");
                }
            }
        }
    }

    /// STATUSTEXT on every link, to its peer and its listeners.
    async fn status(&self, sev: Severity, text: &str) {
        tracing::info!("STATUSTEXT {sev:?}: {text}");
        for m in encode::statustext(sev, text) {
            for k in 0..self.links.len() {
                self.send_to_listeners(k, &m).await;
            }
        }
    }

    async fn send_to_listeners(&self, link: usize, msg: &link::mav::MavMessage) {
        if let Err(e) = self.links[link]
            .send_to_recent_peers(msg, LISTENERS_WITHIN)
            .await
        {
            tracing::warn!("link {link}: send failed: {e}");
        }
    }
}
