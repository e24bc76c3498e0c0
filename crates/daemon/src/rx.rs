//! One receive task per link: decode every frame with `link::decode`, keep the latest
//! sensor values in the shared store, forward what needs a decision (heartbeats, commands,
//! references, ACKs, link and pose ticks) to the snapshot task in order.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use decide::accept::{MocapBinding, Refusal, Routed, Rule, Verdict, refused_name};
use link::mav::MavHeader;
use link::{Endpoint, Inbound, Link, LinkError, PeerVerdict};
use tokio::sync::mpsc;

use crate::clock::{PoseClock, Tick};
use crate::core::Input;
use crate::inbound::{Sample, Stored};
use crate::motor_check::EscReadings;
use crate::options::Clock;
use crate::report::Rejections;
use crate::state::Latest;

pub(crate) use decide::rate_limit::RateLimited;

/// What the snapshot task decides on, in arrival order: a tick (the shell adds the
/// latest-state copy), or an input the core takes as it came. The receive side's rate
/// limits: a peer move and a decode error reach the core at most once per second per link.
#[derive(Debug, Clone)]
pub(crate) enum Event {
    Tick(Tick),
    Input(Input<'static>),
}

/// State shared by the receive tasks.
#[derive(Debug)]
pub(crate) struct Shared {
    pub latest: Mutex<Latest>,
    pub decode_errors: AtomicU64,
    /// Last HIGHRES_IMU stamp seen from PX4 on any link (u64::MAX: none yet).
    pub last_imu_stamp: AtomicU64,
    pub link_ticks: AtomicU64,
    pub rejected_unsigned: AtomicU64,
    pub rejected_bad_signature: AtomicU64,
    pub rejected_replay: AtomicU64,
    pub rejected_system: AtomicU64,
    /// PX4's identity on another link than [`PX4_LINK`], or the mocap bridge's on another
    /// than the one its poses come on.
    pub rejected_link: AtomicU64,
    /// Sensor samples a gate of `inbound::Sample::store` held, by `Stored::index`.
    pub held: [AtomicU64; 4],
    /// The link the mocap bridge's poses come on, and when it was last heard there.
    pub mocap_link: Mutex<MocapBinding>,
    /// PX4's ESC telemetry (ESC_STATUS), for the writer's dead-motor check.
    pub esc: Mutex<EscReadings>,
}

impl Shared {
    /// The store's stamp gate uses the receive clock of `clock`.
    pub fn new(clock: Clock) -> Self {
        Self {
            latest: Mutex::new(Latest::new(clock)),
            decode_errors: AtomicU64::new(0),
            last_imu_stamp: AtomicU64::new(u64::MAX),
            link_ticks: AtomicU64::new(0),
            rejected_unsigned: AtomicU64::new(0),
            rejected_bad_signature: AtomicU64::new(0),
            rejected_replay: AtomicU64::new(0),
            rejected_system: AtomicU64::new(0),
            rejected_link: AtomicU64::new(0),
            held: std::array::from_fn(|_| AtomicU64::new(0)),
            mocap_link: Mutex::new(MocapBinding::default()),
            esc: Mutex::new(EscReadings::default()),
        }
    }

    pub fn rejections(&self) -> Rejections {
        let n = |a: &AtomicU64| a.load(Ordering::Relaxed);
        Rejections {
            unsigned: n(&self.rejected_unsigned),
            bad_signature: n(&self.rejected_bad_signature),
            replay: n(&self.rejected_replay),
            system: n(&self.rejected_system),
            wrong_link: n(&self.rejected_link),
            overtaken: n(&self.held[0]),
            ahead_of_clock: n(&self.held[1]),
            pose_jumps: n(&self.held[2]),
            attitude_jumps: n(&self.held[3]),
        }
    }

    pub fn esc(&self) -> std::sync::MutexGuard<'_, EscReadings> {
        // Every update is one assignment per channel: a poisoned lock is still usable.
        self.esc.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn mocap_link(&self) -> std::sync::MutexGuard<'_, MocapBinding> {
        // One assignment per update: a poisoned lock is still usable.
        self.mocap_link.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn latest(&self) -> std::sync::MutexGuard<'_, Latest> {
        // A panic while holding the lock cannot leave a half-written sample (every write is
        // one assignment), so a poisoned lock is still usable.
        self.latest.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Repeated IMU stamps (the frozen pre-arm state) make at most one tick per this interval:
/// below the shim's 5 ms republication (`sitl::FROZEN_REPUBLISH`), so that every one ticks.
pub(crate) const REPEAT_TICK_INTERVAL: Duration = Duration::from_millis(4);

/// Per-task state of [`Rx::run`] that [`Rx::route`] updates.
struct Lanes {
    last_repeat: Option<Instant>,
    held_warn: RateLimited,
}

pub(crate) struct Rx {
    pub index: usize,
    pub link: Arc<Link>,
    pub shared: Arc<Shared>,
    pub events: mpsc::Sender<Event>,
    /// The acceptance rule (identity, signature, allow-list, addressing).
    pub rule: Rule,
    pub clock: Clock,
    /// `Clock::Pose`: the tick source a stored mocap pose ticks.
    pub pose_clock: Option<Arc<PoseClock>>,
}

impl Rx {
    pub async fn run(self) {
        let mut decode_warn = RateLimited::new(Duration::from_secs(1));
        let mut io_warn = RateLimited::new(Duration::from_secs(1));
        let mut peer_warn = RateLimited::new(Duration::from_secs(1));
        let mut auth_warn = Refusal::ALL.map(|_| RateLimited::new(Duration::from_secs(1)));
        let mut lanes = Lanes {
            last_repeat: None,
            held_warn: RateLimited::new(Duration::from_secs(1)),
        };
        let mut peer_moves = self.link.peer_changes();
        loop {
            let frame = match self.link.recv_frame().await {
                Ok(r) => r,
                Err(LinkError::Closed) => {
                    tracing::warn!("link {}: closed by the peer", self.index);
                    return;
                }
                Err(e) => {
                    if let Some(n) = io_warn.due(Instant::now()) {
                        tracing::warn!("link {}: receive error: {e} (+{n} suppressed)", self.index);
                    }
                    tokio::time::sleep(Duration::from_millis(10)).await;
                    continue;
                }
            };
            let (header, signature) = (frame.header, frame.signature);
            let msg = &frame.message;
            let received = Instant::now();
            let moves = self.link.peer_changes();
            if moves != peer_moves {
                peer_moves = moves;
                if let (Some(change), Some(_)) =
                    (self.link.last_peer_change(), peer_warn.due(received))
                {
                    let ev = Event::Input(Input::PeerMoved {
                        link: self.index,
                        to: change.to,
                        moves,
                    });
                    if self.events.send(ev).await.is_err() {
                        return;
                    }
                }
            }
            // Judged before decoding: a refused frame is counted as refused, never as a
            // decode error, and never echoed.
            let verdict = {
                let mut mocap = self.shared.mocap_link();
                self.rule
                    .judge(self.index, &header, msg, signature, &mut mocap, received)
            };
            let peer = match verdict {
                Verdict::Refused(why) => {
                    self.count(why);
                    if let Some(n) = auth_warn[why.index()].due(received) {
                        tracing::warn!(
                            "link {}: dropped {} from {}/{}: {} (+{n} suppressed)",
                            self.index,
                            refused_name(msg),
                            header.system_id,
                            header.component_id,
                            why.reason()
                        );
                    }
                    continue;
                }
                Verdict::Unused { listener } => {
                    if listener {
                        self.link.judge_peer(&frame, PeerVerdict::Listener);
                    }
                    continue;
                }
                Verdict::Decode { peer } => peer,
            };
            match link::decode(&header, msg) {
                Ok(inbound) => {
                    // Judged good (identity, signature, decoded content): only now may
                    // the frame's sender become the link's reply peer.
                    if let Some(verdict) = peer {
                        self.link.judge_peer(&frame, verdict);
                    }
                    if !self.route(&header, inbound, received, &mut lanes).await {
                        return;
                    }
                }
                Err(e) => {
                    self.shared.decode_errors.fetch_add(1, Ordering::Relaxed);
                    if let Some(n) = decode_warn.due(received) {
                        tracing::warn!(
                            "link {}: rejected a message from {}/{}: {e} (+{n} suppressed)",
                            self.index,
                            header.system_id,
                            header.component_id
                        );
                        let ev = Event::Input(Input::Malformed {
                            link: self.index,
                            from: Endpoint::new(header.system_id, header.component_id),
                            error: e,
                            suppressed: n,
                        });
                        if self.events.send(ev).await.is_err() {
                            return;
                        }
                    }
                }
            }
        }
    }

    fn count(&self, why: Refusal) {
        let c = match why {
            Refusal::Unsigned => &self.shared.rejected_unsigned,
            Refusal::BadSignature => &self.shared.rejected_bad_signature,
            Refusal::Replay => &self.shared.rejected_replay,
            Refusal::System => &self.shared.rejected_system,
            Refusal::WrongLink => &self.shared.rejected_link,
        };
        c.fetch_add(1, Ordering::Relaxed);
    }

    /// Returns false when the snapshot task is gone.
    async fn route(
        &self,
        h: &MavHeader,
        inbound: Inbound,
        received: Instant,
        lanes: &mut Lanes,
    ) -> bool {
        let sample = match self.rule.route(self.index, h, inbound) {
            Routed::Sample(sample) => sample,
            Routed::Input(input) => return self.events.send(Event::Input(input)).await.is_ok(),
            Routed::Esc(e) => {
                self.shared.esc().put(e.first, e.rpm, received);
                return true;
            }
            Routed::Nothing => return true,
        };
        let stored = sample.store(&mut self.shared.latest(), received);
        if let Some(k) = stored.index() {
            self.shared.held[k].fetch_add(1, Ordering::Relaxed);
            if stored != Stored::Overtaken
                && let Some(n) = lanes.held_warn.due(received)
            {
                tracing::warn!(
                    "link {}: held a sample from {}/{}: {} (+{n} suppressed)",
                    self.index,
                    h.system_id,
                    h.component_id,
                    stored.reason()
                );
            }
        }
        let tick = match sample {
            // Every IMU stamp not refused as ahead of the clock ticks (a held one too, so
            // that lockstep never waits on a gate).
            Sample::Imu(s) if stored != Stored::AheadOfClock => {
                self.link_tick(s.time_us, received, &mut lanes.last_repeat)
            }
            Sample::Mocap(_) if stored == Stored::Yes => self.pose_tick(received),
            _ => None,
        };
        match tick {
            Some(ev) => self.events.send(ev).await.is_ok(),
            None => true,
        }
    }

    /// `Clock::Pose`: a tick for a stored mocap pose, at its receive instant (unless the
    /// last tick was too recent, `clock::PoseClock::on_pose`).
    fn pose_tick(&self, received: Instant) -> Option<Event> {
        self.pose_clock.as_ref()?.on_pose(received).map(Event::Tick)
    }

    /// `Clock::Link`: a tick for a new IMU stamp; a repeated stamp makes a non-fresh tick
    /// at most every [`REPEAT_TICK_INTERVAL`] (keeps the pre-flight stream alive while the
    /// shim is frozen at t = 0).
    fn link_tick(
        &self,
        stamp: u64,
        received: Instant,
        last_repeat: &mut Option<Instant>,
    ) -> Option<Event> {
        if self.clock != Clock::Link {
            return None;
        }
        let prev = self.shared.last_imu_stamp.swap(stamp, Ordering::Relaxed);
        let fresh = prev != stamp;
        let repeat_due = last_repeat
            .is_none_or(|t| received.saturating_duration_since(t) >= REPEAT_TICK_INTERVAL);
        if !fresh && !repeat_due {
            return None;
        }
        *last_repeat = Some(received);
        Some(Event::Tick(Tick {
            index: self.shared.link_ticks.fetch_add(1, Ordering::Relaxed),
            deadline: received,
            lateness: Duration::ZERO,
            time_us: stamp,
            fresh,
            by_pose: false,
        }))
    }
}
