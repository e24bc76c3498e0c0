//! The shim's event loop: links, the frozen phase, the stepping loop (lockstep or
//! realtime), the PX4 face's answers, and what is written at the end.

use std::fs;
use std::future::Future;
use std::io::BufWriter;
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::time::Duration;

use link::encode;
use link::mav::MavMessage;
use link::{CommandResult, Endpoint, Inbound, Link, Severity};
use scenario::controllers::Internals;
use scenario::file::EventSpec;
use scenario::{ControllerKind, Flight, Notice, Sample, ScenarioFile};
use team::Team;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio::time::{Instant, sleep, sleep_until};
use tracing::{debug, info, warn};

use crate::dds_face::DdsFace;
use crate::error::Error;
use crate::faults::{FaultReport, HeartbeatFaults, Stream};
use crate::link_faults::{LinkFaults, Received};
use crate::motors::{MotorCommands, MotorUpdate};
use crate::outbound::{self, stamp_us};
use crate::params::Params;
use crate::px4_face::{self, FaceCommand, Px4Face, Snapshot};
use crate::streams::{DEFAULT_INTERVAL, Rate};
use crate::vehicle::{self, Conditions, Effect, Vehicle};
use crate::{
    CommandCounts, FROZEN_REPUBLISH, InjectedFailure, MOCAP_COMPONENT, MOCAP_SYSTEM, Mode,
    MotorCounts, PX4_COMPONENT, PX4_SYSTEM, SitlOptions, SitlReport, SitlRun,
};

const PX4: Endpoint = Endpoint::new(PX4_SYSTEM, PX4_COMPONENT);
const MOCAP: Endpoint = Endpoint::new(MOCAP_SYSTEM, MOCAP_COMPONENT);
/// How often a wait re-checks the stream timeout when nothing arrives.
const STREAM_CHECK: Duration = Duration::from_millis(20);
const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);

/// What a link is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    /// An offboard link (`--mavlink`, PX4's 14540): its motor messages drive the plant and
    /// are the stream OFFBOARD needs.
    Offboard,
    /// A ground-station link (`--gcs`, PX4's 14550): commands and telemetry; motor
    /// messages on it are counted and ignored, so no client there can take the vehicle
    /// over behind the daemon.
    Gcs,
}

/// One MAVLink address: one socket, for both the PX4 face (1/1) and the mocap bridge
/// (200/197), so that every peer gets each message and sends each command once.
struct Face {
    link: Arc<Link>,
    role: Role,
    /// Motor commands have come in on this (offboard) face. Lockstep sends every step's
    /// state only to those; any other face gets every [`GCS_LOCKSTEP_DECIMATION`]-th step,
    /// as fast lockstep would flood it.
    streaming: bool,
}

/// In lockstep, a face that has sent no motor command gets one step in this many (20 Hz
/// of sim time).
const GCS_LOCKSTEP_DECIMATION: u64 = 10;

/// The scenario as flown: without its failure/restore events when a ground station
/// injects failures instead.
fn flown_scenario(opts: &SitlOptions) -> Result<ScenarioFile, Error> {
    let mut file = ScenarioFile::load(&opts.scenario)?;
    if opts.skip_scenario_failures {
        let before = file.scenario.events.len();
        file.scenario
            .events
            .retain(|e| !matches!(e, EventSpec::Failure { .. } | EventSpec::Restore { .. }));
        info!(
            dropped = before - file.scenario.events.len(),
            "scenario failure events skipped"
        );
    }
    Ok(file)
}

pub(crate) async fn run(
    opts: SitlOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<SitlRun, Error> {
    let file = flown_scenario(&opts)?;
    let team_path = file.team_path();
    let team = Team::load(&team_path)
        .map_err(|error| Error::Team {
            path: team_path.clone(),
            error,
        })?
        .team;
    if team.robots.iter().any(|r| r.kind.min_thrust > 0.0) {
        warn!(
            "a robot type has min_thrust > 0: a disarmed robot is commanded 0 N, which \
             the plant clamps to min_thrust"
        );
    }
    if opts.mavlink.is_empty() {
        return Err(Error::Refused(
            "no offboard MAVLink address given (--mavlink)".into(),
        ));
    }
    let flight = Flight::new(&file, &team, opts.rk4_step)?;
    if let Some(f) = &opts.faults {
        f.validate().map_err(Error::Faults)?;
        let mut faulty: Vec<&str> = Stream::ALL
            .iter()
            .filter(|&&s| !f.is_clean(s))
            .map(|s| s.name())
            .collect();
        if f.heartbeat.as_ref().is_some_and(|h| !h.dropout.is_empty()) {
            faulty.push("heartbeat");
        }
        info!(seed = f.seed, streams = ?faulty, "link faults from the first step on");
    }

    let (tx, rx) = mpsc::unbounded_channel();
    let mut faces = Vec::new();
    let mut tasks: Vec<JoinHandle<()>> = Vec::new();
    let tlog = match &opts.tlog {
        Some(p) => Some(
            link::TlogWriter::create(p)
                .map_err(Error::io(format!("creating the tlog {}", p.display())))?,
        ),
        None => None,
    };
    let signing = match &opts.signing_key {
        Some(p) => {
            let c =
                link::SigningConfig::from_key_file(p, 0).map_err(|error| Error::SigningKey {
                    path: p.clone(),
                    error,
                })?;
            info!(key = %p.display(), "MAVLink signing on: unsigned or badly signed frames are dropped");
            Some(c)
        }
        None => None,
    };
    // One replay state for all the links; a link id per socket.
    let mut links = link::LinkSet::new(signing, tlog);
    let failed = |address: &String| {
        let address = address.clone();
        move |error| Error::Link { address, error }
    };
    let addresses = (opts.mavlink.iter().map(|a| (a, Role::Offboard)))
        .chain(opts.gcs.iter().map(|a| (a, Role::Gcs)));
    for (i, (address, role)) in addresses.enumerate() {
        let link = Arc::new(links.open(address, PX4).await.map_err(failed(address))?);
        tasks.push(tokio::spawn(receive(i, link.clone(), tx.clone())));
        info!(%address, ?role, "MAVLink link open (PX4 1/1, mocap 200/197)");
        faces.push(Face {
            link,
            role,
            streaming: false,
        });
    }
    let hb_state = Arc::new(AtomicU8::new(0));
    let heartbeat = HeartbeatGap {
        faults: opts.faults.as_ref().and_then(|f| f.heartbeat.clone()),
        sim_us: Arc::new(AtomicU64::new(0)),
        dropped: Arc::new(AtomicU64::new(0)),
    };
    tasks.push(tokio::spawn(heartbeats(
        faces.iter().map(|f| f.link.clone()).collect(),
        hb_state.clone(),
        team.robots.len(),
        heartbeat.clone(),
    )));
    let dds = match &opts.dds {
        Some(o) => {
            // Motors over DDS count as face 0's (the daemon's MAVLink address).
            let (face, task) = DdsFace::start(o, 0, tx.clone(), hb_state.clone())
                .map_err(|e| Error::Refused(format!("DDS face: {e}")))?;
            tasks.push(task);
            Some(face)
        }
        None => None,
    };

    let now = Instant::now();
    let motors = MotorCommands::new(&team, opts.output, team.initial_u0());
    let motors = match &dds {
        Some(_) => motors.latest_wins(),
        None => motors,
    };
    let mut shim = Shim {
        links: LinkFaults::new(opts.faults.as_ref()),
        heard: motors.clone(),
        last_motor_sim_us: 0,
        streams: [
            Rate::new(Some(DEFAULT_INTERVAL), now),
            Rate::new(Some(DEFAULT_INTERVAL), now),
            Rate::new(Some(DEFAULT_INTERVAL), now),
            Rate::hz(opts.mocap_rate_hz, now),
        ],
        samples: Vec::with_capacity((file.scenario.duration / flight.period()) as usize + 2),
        report: SitlReport {
            mode: opts.mode,
            steps: 0,
            missed_steps: 0,
            late_steps: 0,
            flight_wall_time_s: 0.0,
            flight_sim_time_s: 0.0,
            steps_per_second: 0.0,
            motor_messages: MotorCounts::default(),
            commands: CommandCounts::default(),
            undecodable_messages: 0,
            skipped_frames: 0,
            mavlink1_frames: 0,
            stream_losses: 0,
            injected_failures: Vec::new(),
            armed_at_s: None,
            disarmed_at_s: None,
            interrupted: false,
            faults: FaultReport::default(),
        },
        opts: &opts,
        team: &team,
        flight,
        faces,
        rx,
        _tx: tx,
        hb_state,
        heartbeat,
        vehicle: Vehicle::default(),
        params: Params::default(),
        face: Px4Face::new(link::autopilot::PX4_SITL_HOME, now),
        warned_gcs_motors: false,
        motors,
        last_motor: None,
        flight_start: None,
        waiting_for: None,
        warned_stamp: false,
        dds,
    };
    let interrupted = {
        let fly = shim.fly();
        tokio::select! {
            r = fly => { r?; false }
            _ = shutdown => true,
        }
    };
    if interrupted {
        info!("shutdown requested: ending the run");
    }
    shim.finish(interrupted, &file, tasks).await
}

/// Feeds one link's messages into the shim's queue.
async fn receive(face: usize, link: Arc<Link>, tx: mpsc::UnboundedSender<Received>) {
    loop {
        match link.recv().await {
            Ok((header, message)) => {
                if tx
                    .send(Received {
                        face,
                        header,
                        message,
                    })
                    .is_err()
                {
                    return;
                }
            }
            Err(link::LinkError::Closed) => {
                warn!(face, "MAVLink peer closed the link");
                return;
            }
            Err(e) => {
                debug!(face, "MAVLink receive: {e}");
                sleep(Duration::from_millis(10)).await;
            }
        }
    }
}

/// The `[heartbeat]` faults and what the heartbeat task needs to apply them: the plant's
/// simulated time (set after every step) and the count of heartbeats not sent.
#[derive(Clone)]
struct HeartbeatGap {
    faults: Option<HeartbeatFaults>,
    sim_us: Arc<AtomicU64>,
    dropped: Arc<AtomicU64>,
}

/// HEARTBEAT at 1 Hz (wall clock) on every face: a multirotor of `rotors` rotors; none
/// inside a `[heartbeat]` drop-out window (simulated time).
async fn heartbeats(links: Vec<Arc<Link>>, state: Arc<AtomicU8>, rotors: usize, gap: HeartbeatGap) {
    let mut tick = tokio::time::interval(HEARTBEAT_PERIOD);
    loop {
        tick.tick().await;
        let sim_us = gap.sim_us.load(Ordering::Relaxed);
        if gap.faults.as_ref().is_some_and(|f| f.silent(sim_us)) {
            gap.dropped.fetch_add(links.len() as u64, Ordering::Relaxed);
            continue;
        }
        let msg = outbound::heartbeat(state.load(Ordering::Relaxed), rotors);
        for l in &links {
            if let Err(e) = l.send(&msg).await {
                debug!("heartbeat: {e}");
            }
        }
    }
}

struct Shim<'a> {
    opts: &'a SitlOptions,
    team: &'a Team,
    flight: Flight<'a>,
    faces: Vec<Face>,
    rx: mpsc::UnboundedReceiver<Received>,
    /// Keeps the queue open even if every receiving task ends.
    _tx: mpsc::UnboundedSender<Received>,
    hb_state: Arc<AtomicU8>,
    /// The heartbeat task's `[heartbeat]` faults, clock and count.
    heartbeat: HeartbeatGap,
    vehicle: Vehicle,
    /// COM_OF_LOSS_T, SYS_FAILURE_EN, ...
    params: Params,
    /// The telemetry for standard clients.
    face: Px4Face,
    /// A motor message came in on a ground-station link (logged once).
    warned_gcs_motors: bool,
    /// The commands the plant flies: motor messages as delivered through the `motors`
    /// faults.
    motors: MotorCommands,
    /// The stamps of the motor messages as received, before the `motors` faults: what a
    /// lockstep step waits for (a message the faults drop or delay has still come).
    heard: MotorCommands,
    links: LinkFaults,
    /// Wall time of the last motor message delivered (stream liveness).
    last_motor: Option<Instant>,
    /// Simulated time of the last motor message delivered [us] (lockstep liveness).
    last_motor_sim_us: u64,
    /// ATTITUDE_QUATERNION, HIGHRES_IMU, LOCAL_POSITION_NED, mocap ODOMETRY.
    streams: [Rate; 4],
    samples: Vec<Sample>,
    report: SitlReport,
    flight_start: Option<Instant>,
    /// Lockstep: the stamp being waited for.
    waiting_for: Option<u64>,
    warned_stamp: bool,
    /// `--px4 dds`: the DDS face (its heartbeat is the stream, its commands are answered there).
    dds: Option<DdsFace>,
}

impl Shim<'_> {
    fn lockstep(&self) -> bool {
        self.opts.mode == Mode::Lockstep
    }

    /// A motor message from an offboard link was delivered within COM_OF_LOSS_T.
    fn stream_live(&self, now: Instant) -> bool {
        if let Some(d) = &self.dds {
            return d.heartbeat_live();
        }
        let timeout = self.params.offboard_loss_timeout();
        self.last_motor
            .is_some_and(|t| now.saturating_duration_since(t) <= timeout)
    }

    /// The frozen phase, then one control period at a time until the scenario is over.
    async fn fly(&mut self) -> Result<(), Error> {
        info!(
            scenario = %self.flight_name(),
            mode = ?self.opts.mode,
            "plant frozen at t = 0 until armed in offboard"
        );
        let republish = if self.lockstep() {
            FROZEN_REPUBLISH
        } else {
            Duration::from_secs_f64(self.flight.period())
        };
        let mut next = Instant::now();
        // Each republication is followed by a full period of message handling, even when
        // arming comes in meanwhile: step 0 (t = 0 again) then goes out no sooner than a
        // regular republication would, so a daemon that rate-limits its answers to
        // repeated stamps (the daemon answers them at most every 4 ms) answers it too.
        while !self.vehicle.flying() {
            self.publish().await;
            next += republish;
            let now = Instant::now();
            if next <= now {
                next = now + republish;
            }
            self.pump_until(next).await;
        }
        let start = Instant::now();
        self.flight_start = Some(start);
        // Step 0 waits for commands answering its own publication.
        self.motors.clear_stamps();
        self.heard.clear_stamps();
        let period = Duration::from_secs_f64(self.flight.period());
        let mut next = start;
        while !self.flight.finished() {
            for notice in self.flight.begin_tick()? {
                match notice {
                    Notice::LatchU0 => info!(t = self.flight.time(), "scenario u0 latch time"),
                    Notice::Failure(j, failed) => {
                        info!(
                            t = self.flight.time(),
                            robot = self.team.robots[j].id,
                            failed,
                            "scenario failure event"
                        );
                        let text = format!(
                            "scenario: robot {} {}",
                            self.team.robots[j].id,
                            if failed { "failed" } else { "restored" }
                        );
                        self.statustext(Severity::Warning, &text).await;
                    }
                }
            }
            self.check_stream(Instant::now()).await;
            let t = self.flight.time();
            let t_us = stamp_us(t);
            let m = self.flight.measure();
            let reference = self.flight.reference();
            let newest_imu = self.publish().await;
            if self.lockstep() {
                match newest_imu {
                    Some(want) if self.vehicle.flying() => self.wait_for_step(want).await,
                    // No HIGHRES_IMU went out this step (the imu faults dropped or delayed
                    // it): no answer can come, fly the last commands at once.
                    None if self.vehicle.flying() => {
                        self.report.faults.steps_without_imu += 1;
                        self.drain().await;
                    }
                    _ => self.drain().await,
                }
                // Delayed motor messages due now.
                self.release_motors(t_us);
                if self.vehicle.flying() && !self.motors.complete_since(t_us) {
                    self.report.faults.stale_command_steps += 1;
                }
            } else {
                next += period;
                let now = Instant::now();
                if now > next + period {
                    self.report.late_steps += 1;
                    next = now;
                }
                self.pump_until(next).await;
            }
            let thrusts = self.thrusts();
            self.samples
                .push(Sample::new(t, &m, &reference, &thrusts, Internals::None));
            self.flight.advance(&thrusts);
            self.heartbeat
                .sim_us
                .store(stamp_us(self.flight.time()), Ordering::Relaxed);
            self.report.steps += 1;
        }
        let end = match self.flight.crash() {
            Some(c) => format!("crash at {:.3} s: {:?}", c.time, c.reason),
            None => "scenario complete".to_string(),
        };
        info!("{end}");
        self.statustext(Severity::Notice, &end).await;
        Ok(())
    }

    fn flight_name(&self) -> String {
        self.opts.scenario.display().to_string()
    }

    /// The thrust each robot is commanded this step [N]: 0 when not flying or failed (by
    /// injection or by the scenario; the plant then forces it to 0 anyway), otherwise its
    /// latest command through its thrust curve.
    fn thrusts(&self) -> Vec<f64> {
        let flying = self.vehicle.flying();
        (0..self.team.robots.len())
            .map(|j| {
                if !flying || self.flight.plant().is_failed(j) {
                    0.0
                } else {
                    self.motors.thrust(j)
                }
            })
            .collect()
    }

    /// Lockstep: handle messages until a motor message stamped `t_us` (or later) has been
    /// received for every robot channel (whether the `motors` faults then pass it, delay
    /// it or drop it), the vehicle stops flying, or the timeout (a missed step). `t_us` is
    /// the newest HIGHRES_IMU stamp sent this step: the step's own without imu faults.
    ///
    /// Step 0 carries the frozen t = 0 stamp again, which a daemon that rate-limits its
    /// answers to repeated stamps may not answer if it came soon after the last frozen
    /// republication (their gap shrinks when either process runs late): while waiting for
    /// it, the t = 0 state is republished every [`FROZEN_REPUBLISH`], as in the frozen phase.
    async fn wait_for_step(&mut self, t_us: u64) {
        let deadline = Instant::now() + self.opts.lockstep_timeout;
        let mut republish = (t_us == 0).then(|| Instant::now() + FROZEN_REPUBLISH);
        self.waiting_for = Some(t_us);
        loop {
            if let Some(at) = republish.filter(|&at| Instant::now() >= at) {
                self.publish().await;
                republish = Some(at + FROZEN_REPUBLISH);
            }
            if self.heard.complete_since(t_us) {
                break;
            }
            if !self.vehicle.flying() {
                // Disarmed or stream lost while waiting: this step's commands never came.
                self.report.missed_steps += 1;
                break;
            }
            tokio::select! {
                biased;
                msg = self.rx.recv() => if let Some(m) = msg { self.handle(m).await },
                _ = sleep_until(deadline) => {
                    self.report.missed_steps += 1;
                    warn!(
                        t_us,
                        have = self.heard.count_since(t_us),
                        of = self.heard.len(),
                        "lockstep: step's commands did not all arrive in time, flying the last ones"
                    );
                    break;
                }
                _ = sleep(STREAM_CHECK) => {}
            }
            self.check_stream(Instant::now()).await;
        }
        self.waiting_for = None;
    }

    /// Handle messages until `deadline` (realtime: releasing delayed packets when due).
    async fn pump_until(&mut self, deadline: Instant) {
        loop {
            let wake = self.next_release().map_or(deadline, |t| t.min(deadline));
            tokio::select! {
                biased;
                msg = self.rx.recv() => if let Some(m) = msg { self.handle(m).await },
                _ = sleep_until(wake) => {
                    if wake >= deadline {
                        break;
                    }
                    let (now_us, _) = self.fault_clock();
                    self.send_released(now_us).await;
                    self.release_motors(now_us);
                }
            }
            self.check_stream(Instant::now()).await;
        }
        self.check_stream(Instant::now()).await;
    }

    /// Realtime, flying: when the next delayed packet is due (wall clock). Lockstep
    /// releases only at steps.
    fn next_release(&self) -> Option<Instant> {
        if self.lockstep() {
            return None;
        }
        let start = self.flight_start?;
        let us = self.links.next_release_us()?;
        Some(start + Duration::from_micros(us))
    }

    /// The clocks of the faults [us]: (delays, drop-out windows). Delays run on simulated
    /// time in lockstep and on wall time since the first step in realtime; drop-out windows
    /// are always in simulated time.
    fn fault_clock(&self) -> (u64, u64) {
        let sim_us = stamp_us(self.flight.time());
        let now_us = match (self.lockstep(), self.flight_start) {
            (false, Some(start)) => start.elapsed().as_micros() as u64,
            _ => sim_us,
        };
        (now_us, sim_us)
    }

    /// The clock the PX4 face's telemetry rates run on: wall time, but in lockstep
    /// simulated time from the first step on (as PX4 SITL in lockstep runs its streams on
    /// the simulation's clock), so that a client gets the same number of ATTITUDE, ESC_STATUS,
    /// ... per simulated second in both modes. Continuous at the first step (sim time 0 is
    /// the wall time the flight started); whole microseconds, as the stamps, so that a
    /// 50 ms interval is 10 steps exactly.
    fn telemetry_clock(&self) -> Instant {
        match self.flight_start {
            Some(start) if self.lockstep() => {
                start + Duration::from_micros(stamp_us(self.flight.time()))
            }
            _ => Instant::now(),
        }
    }

    /// Handle whatever is queued, without waiting.
    async fn drain(&mut self) {
        while let Ok(m) = self.rx.try_recv() {
            self.handle(m).await;
        }
    }

    /// Stream loss while flying: PX4's offboard-loss failsafe (leave offboard, disarm).
    /// Lockstep also counts the stream lost when no motor message has been delivered for
    /// COM_OF_LOSS_T of simulated time (as PX4 SITL in lockstep would), so that a
    /// motor drop-out the shim flies through quickly still ends in the failsafe.
    async fn check_stream(&mut self, now: Instant) {
        let sim_lost = self.lockstep()
            && stamp_us(self.flight.time()).saturating_sub(self.last_motor_sim_us)
                > self.params.offboard_loss_timeout().as_micros() as u64;
        if self.vehicle.flying()
            && (!self.stream_live(now) || sim_lost)
            && self.vehicle.stream_lost()
        {
            self.report.stream_losses += 1;
            self.report.disarmed_at_s = Some(self.flight.time());
            warn!(
                t = self.flight.time(),
                "motor command stream lost: disarmed, motors off"
            );
            self.state_changed().await;
            self.statustext(
                Severity::Critical,
                "Offboard stream lost: disarmed, motors off",
            )
            .await;
        }
    }

    /// State of this step (or the frozen t = 0 state) to every face, with the PX4 face's
    /// telemetry that is due. Lockstep: every enabled stream, HIGHRES_IMU always and last.
    /// Realtime: the streams that are due. From the first step on, through the link
    /// faults: what goes out is what the faults release now. Returns the newest
    /// HIGHRES_IMU stamp that went out.
    async fn publish(&mut self) -> Option<u64> {
        let t_us = stamp_us(self.flight.time());
        let m = self.flight.measure();
        let now = Instant::now();
        let telemetry = self
            .face
            .due(self.telemetry_clock(), &self.snapshot(t_us, &m));
        let [att, imu, pos, mocap] = if self.lockstep() {
            [
                self.streams[0].enabled(),
                true,
                self.streams[2].enabled(),
                self.streams[3].enabled(),
            ]
        } else {
            let mut due = [false; 4];
            for (d, s) in due.iter_mut().zip(self.streams.iter_mut()) {
                *d = s.due(now);
            }
            due
        };
        let [attitude, position, odometry, imu] =
            outbound::state_messages(t_us, &m, [att, pos, mocap, imu]);
        if self.flight_start.is_none() {
            // Frozen before arming: no faults (the handshake needs the stream).
            let batch = [attitude, position, odometry, imu].map(|m| m.into_iter().collect());
            return self.send_step(&telemetry, batch).await;
        }
        let (now_us, sim_us) = self.fault_clock();
        let l = &mut self.links;
        for (channel, msg) in [
            (&mut l.attitude, attitude),
            (&mut l.local_position, position),
            (&mut l.mocap, odometry),
            (&mut l.imu, imu),
        ] {
            if let Some(msg) = msg {
                channel.offer(msg, now_us, sim_us);
            }
        }
        let batch = self.links.release(now_us);
        self.send_step(&telemetry, batch).await
    }

    /// Sends the outbound packets the faults release at `now_us`; the newest HIGHRES_IMU
    /// stamp among them.
    async fn send_released(&mut self, now_us: u64) -> Option<u64> {
        let batch = self.links.release(now_us);
        self.send_step(&[], batch).await
    }

    /// To every face, as one batch ([`Link::send_batch`]: one datagram on loopback): the
    /// `telemetry`, then ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ODOMETRY (as the mocap
    /// bridge), HIGHRES_IMU last, so that a daemon ticking on HIGHRES_IMU has the step's
    /// other samples (lockstep: a face that sends no motor commands gets the state
    /// messages only every [`GCS_LOCKSTEP_DECIMATION`]-th step). Returns the newest
    /// HIGHRES_IMU stamp.
    async fn send_step(
        &self,
        telemetry: &[MavMessage],
        batch: [Vec<MavMessage>; 4],
    ) -> Option<u64> {
        let [attitude, position, odometry, imu] = &batch;
        let step = (self.flight.time() / self.flight.period()).round() as u64;
        let mut msgs: Vec<(Endpoint, &MavMessage)> = Vec::new();
        for face in &self.faces {
            msgs.clear();
            msgs.extend(telemetry.iter().map(|m| (PX4, m)));
            if !self.lockstep() || face.streaming || step.is_multiple_of(GCS_LOCKSTEP_DECIMATION) {
                msgs.extend(attitude.iter().chain(position).map(|m| (PX4, m)));
                msgs.extend(odometry.iter().map(|m| (MOCAP, m)));
                msgs.extend(imu.iter().map(|m| (PX4, m)));
            }
            if msgs.is_empty() {
                continue;
            }
            if let Err(e) = face.link.send_batch(&msgs).await {
                debug!("MAVLink send: {e}");
            }
        }
        imu.iter().filter_map(outbound::imu_stamp).max()
    }

    async fn statustext(&self, severity: Severity, text: &str) {
        for msg in encode::statustext(severity, text) {
            for face in &self.faces {
                send(&face.link, &msg).await;
            }
        }
    }

    /// What the telemetry for standard clients reports at `t_us`: on the ground until
    /// the plant runs (the frozen t = 0 state stands for the team before take-off) or
    /// when it rests on the floor, a motor output unhealthy while a robot is failed, the
    /// rotor speeds of the thrusts the plant is given (0 for a failed motor).
    fn snapshot<'m>(&self, t_us: u64, m: &'m sim::Measurement) -> Snapshot<'m> {
        let landed = if self.landed(m) {
            link::autopilot::Landed::OnGround
        } else {
            link::autopilot::Landed::InAir
        };
        let plant = self.flight.plant();
        let channels = self.team.robots.iter().map(|r| r.channel as usize + 1);
        let mut esc_rpm = vec![0; channels.max().unwrap_or(0)];
        for (r, thrust) in self.team.robots.iter().zip(self.thrusts()) {
            esc_rpm[r.channel as usize] = px4_face::rpm(thrust, r.kind.max_thrust);
        }
        Snapshot {
            t_us,
            measurement: m,
            landed,
            health: link::autopilot::Health {
                motors_ok: (0..self.team.robots.len()).all(|j| !plant.is_failed(j)),
                armable: true,
            },
            esc_rpm,
        }
    }

    /// On the ground: before the plant runs (the frozen t = 0 state stands for the team
    /// before take-off) or while it rests on the floor.
    fn landed(&self, m: &sim::Measurement) -> bool {
        self.flight_start.is_none() || m.resting
    }

    /// Publish a changed armed flag / mode now (and in the 1 Hz heartbeat from now on).
    async fn state_changed(&self) {
        let bits = outbound::heartbeat_bits(&self.vehicle);
        self.hb_state.store(bits, Ordering::Relaxed);
        let msg = outbound::heartbeat(bits, self.team.robots.len());
        for face in &self.faces {
            send(&face.link, &msg).await;
        }
    }

    async fn handle(&mut self, r: Received) {
        let now = Instant::now();
        if self.faces[r.face].role == Role::Gcs && outbound::motor_stamp(&r.message).is_some() {
            self.report.motor_messages.from_gcs_link += 1;
            if !self.warned_gcs_motors {
                self.warned_gcs_motors = true;
                warn!(
                    from = ?(r.header.system_id, r.header.component_id),
                    "motor message on a ground-station link ignored: only an offboard link \
                     (--mavlink) drives the motors (further ones are counted)"
                );
            }
            return;
        }
        if let Some(reply) = self.params.handle(PX4, &r.message) {
            for msg in &reply.values {
                send(&self.faces[r.face].link, msg).await;
            }
            if let Some(why) = reply.refused {
                warn!("{why}");
                self.statustext(Severity::Warning, &why).await;
            }
            if let Some((name, value)) = reply.changed {
                info!(name, ?value, "parameter set");
            }
            return;
        }
        let heard = self.heard.apply(PX4, &r.message);
        if !matches!(heard, MotorUpdate::NotMotor) {
            self.faces[r.face].streaming = true;
            let counts = &mut self.report.motor_messages;
            counts.received += 1;
            if heard == MotorUpdate::NotForUs {
                counts.not_for_us += 1;
                return;
            }
            if let (Some(want), MotorUpdate::Applied { .. }) = (self.waiting_for, heard) {
                let got = outbound::motor_stamp(&r.message);
                if got != Some(want) && self.links.imu_clean && !self.warned_stamp {
                    self.warned_stamp = true;
                    warn!(
                        ?got,
                        want,
                        "lockstep: motor command stamped with another time than the \
                         step's HIGHRES_IMU (is the daemon running with --clock link?)"
                    );
                }
            }
            if self.flight_start.is_some() {
                let (now_us, sim_us) = self.fault_clock();
                self.links.motors.offer(r, now_us, sim_us);
                self.release_motors(now_us);
            } else {
                self.deliver(&r.message, now);
            }
            return;
        }
        match link::decode(&r.header, &r.message) {
            Ok(Inbound::Command(c)) => {
                if !c.is_for(PX4) {
                    self.report.commands.not_for_us += 1;
                    return;
                }
                let live = self.stream_live(now);
                let (result, effect) = match c.body {
                    link::Command::Other(_) => self.face_command(&r).await,
                    link::Command::SetMessageInterval {
                        message_id,
                        interval,
                    } if Px4Face::streams(message_id) => {
                        self.face
                            .set_interval(message_id, interval, self.telemetry_clock());
                        (CommandResult::Accepted, Effect::None)
                    }
                    body => {
                        let when = Conditions {
                            stream_live: live,
                            failure_injection: self.params.failure_injection_enabled(),
                            landed: self.landed(&self.flight.measure()),
                            team: self.team,
                        };
                        self.vehicle.command(body, when)
                    }
                };
                debug!(command = ?c.body, ?result, from = ?c.from, "COMMAND_LONG");
                self.answer(r.face, c.from, c.body.id(), result).await;
                if matches!(c.body, link::Command::InjectFailure { .. })
                    && !self.params.failure_injection_enabled()
                {
                    let text = "Failure injection disabled: set SYS_FAILURE_EN to 1";
                    warn!("{text}");
                    self.statustext(Severity::Warning, text).await;
                }
                self.apply(effect).await;
                self.answer_request(r.face, &r.message).await;
            }
            Ok(_) => {}
            Err(e) => {
                self.report.undecodable_messages += 1;
                debug!(
                    "undecodable message from {}/{}: {e}",
                    r.header.system_id, r.header.component_id
                );
                if let MavMessage::COMMAND_LONG(d) = &r.message
                    && PX4.is_target(d.target_system, d.target_component)
                {
                    let from = Endpoint::new(r.header.system_id, r.header.component_id);
                    self.answer(r.face, from, d.command as u16, CommandResult::Denied)
                        .await;
                }
            }
        }
    }

    /// A COMMAND_LONG that `link` leaves to the autopilot: MAV_CMD_REQUEST_MESSAGE and
    /// its kin (answered by [`Shim::answer_request`] after the ACK); anything else is
    /// unsupported.
    async fn face_command(&mut self, r: &Received) -> (CommandResult, Effect) {
        let MavMessage::COMMAND_LONG(d) = &r.message else {
            return (CommandResult::Unsupported, Effect::None);
        };
        match px4_face::face_command(d) {
            Ok(Some(FaceCommand::RequestMessage(id))) => {
                let m = self.flight.measure();
                let known = self.face.message(id, &self.snapshot(0, &m)).is_some();
                if known {
                    (CommandResult::Accepted, Effect::None)
                } else {
                    (CommandResult::Unsupported, Effect::None)
                }
            }
            Ok(None) => (CommandResult::Unsupported, Effect::None),
            Err(why) => {
                warn!(
                    "COMMAND_LONG {} from {}/{} denied: {why}",
                    d.command as u16, r.header.system_id, r.header.component_id
                );
                (CommandResult::Denied, Effect::None)
            }
        }
    }

    /// After the ACK of a MAV_CMD_REQUEST_MESSAGE (or REQUEST_AUTOPILOT_CAPABILITIES,
    /// GET_HOME_POSITION) for a message the face produces: the message, to the asker.
    async fn answer_request(&self, face: usize, msg: &MavMessage) {
        let MavMessage::COMMAND_LONG(d) = msg else {
            return;
        };
        if let Ok(Some(FaceCommand::RequestMessage(id))) = px4_face::face_command(d) {
            let t_us = stamp_us(self.flight.time());
            let m = self.flight.measure();
            if let Some(reply) = self.face.message(id, &self.snapshot(t_us, &m)) {
                send(&self.faces[face].link, &reply).await;
            }
        }
    }

    /// Delivers the motor messages the `motors` faults release at `now_us`.
    fn release_motors(&mut self, now_us: u64) {
        let released = self.links.motors.release(now_us);
        if released.is_empty() {
            return;
        }
        let now = Instant::now();
        for r in released {
            self.deliver(&r.message, now);
        }
    }

    /// A motor message reaches the motor input: the robots take their commands from it
    /// (newest stamp wins), and it keeps the stream live.
    fn deliver(&mut self, msg: &MavMessage, now: Instant) {
        let counts = &mut self.report.motor_messages;
        match self.motors.apply(PX4, msg) {
            MotorUpdate::NotMotor | MotorUpdate::NotForUs => return,
            MotorUpdate::Ignored { stale } => {
                counts.ignored += 1;
                counts.stale_channels += stale as u64;
            }
            MotorUpdate::Applied { stale, .. } => {
                counts.applied += 1;
                counts.stale_channels += stale as u64;
            }
        }
        self.last_motor = Some(now);
        self.last_motor_sim_us = stamp_us(self.flight.time());
    }

    async fn answer(&mut self, face: usize, to: Endpoint, command: u16, result: CommandResult) {
        let c = &mut self.report.commands;
        c.received += 1;
        match result {
            CommandResult::Accepted => c.accepted += 1,
            CommandResult::Denied | CommandResult::TemporarilyRejected => c.denied += 1,
            _ => c.unsupported += 1,
        }
        if self
            .dds
            .as_ref()
            .is_some_and(|d| d.answered(to, command, result))
        {
            return;
        }
        match encode::command_ack(to, command, result) {
            Ok(ack) => send(&self.faces[face].link, &ack).await,
            Err(e) => debug!("no COMMAND_ACK for {command}: {e}"),
        }
    }

    async fn apply(&mut self, effect: Effect) {
        let t = self.flight.time();
        match effect {
            Effect::None => {}
            Effect::Offboard => {
                info!(t, "offboard");
                self.state_changed().await;
                self.statustext(Severity::Info, "Offboard mode").await;
            }
            Effect::Refused(text) => {
                warn!(t, "{text}");
                self.statustext(Severity::Critical, text).await;
            }
            Effect::Hold => {
                info!(t, "hold");
                self.state_changed().await;
                self.statustext(Severity::Info, "Hold mode").await;
            }
            Effect::Armed => {
                info!(t, "armed");
                self.report.armed_at_s.get_or_insert(t);
                self.state_changed().await;
                self.statustext(Severity::Info, "Armed").await;
            }
            Effect::Disarmed => {
                info!(t, "disarmed");
                self.report.disarmed_at_s = Some(t);
                self.state_changed().await;
                self.statustext(Severity::Info, "Disarmed: motors off")
                    .await;
            }
            Effect::Failure { robots, off } => {
                for j in robots {
                    let event = if off {
                        sim::Event::FailRobot(j)
                    } else {
                        sim::Event::RestoreRobot(j)
                    };
                    if let Err(e) = self.flight.apply(&event) {
                        warn!(t, "failure injection not applied: {e}");
                        continue;
                    }
                    let robot = self.team.robots[j].id;
                    info!(t, robot, off, "failure injection");
                    self.report.injected_failures.push(InjectedFailure {
                        time_s: t,
                        robot,
                        off,
                    });
                    let text = format!("robot {robot} motor {}", if off { "off" } else { "ok" });
                    self.statustext(Severity::Warning, &text).await;
                }
            }
            Effect::Interval {
                message_id,
                interval,
            } => {
                let k = match message_id {
                    vehicle::ATTITUDE_QUATERNION => 0,
                    vehicle::HIGHRES_IMU => 1,
                    _ => 2,
                };
                self.streams[k].set(interval, Instant::now());
                debug!(message_id, ?interval, "stream interval");
            }
        }
    }

    /// Report, files, and the summary.
    async fn finish(
        mut self,
        interrupted: bool,
        file: &ScenarioFile,
        tasks: Vec<JoinHandle<()>>,
    ) -> Result<SitlRun, Error> {
        for t in &tasks {
            t.abort();
        }
        if let Some(t) = self.faces.first().and_then(|f| f.link.tlog()) {
            match t.flush() {
                Ok(()) => info!(frames = t.frames(), path = %t.path().display(), "tlog written"),
                Err(e) => warn!("tlog {}: {e}", t.path().display()),
            }
        }
        // The summary's windows follow the scenario as written (a ground station flying
        // with --skip-scenario-failures injects its failures at their times) plus any
        // failure injected over MAVLink, at the time it took effect.
        let mut flown = ScenarioFile::load(&self.opts.scenario).unwrap_or_else(|_| file.clone());
        for f in self.report.injected_failures.iter().filter(|f| f.off) {
            flown.scenario.events.push(EventSpec::Failure {
                time: f.time_s,
                robot: f.robot,
            });
        }
        let summary = scenario::summary::summarize(
            &flown,
            self.team,
            ControllerKind::default(),
            &self.samples,
            self.flight.crash(),
        );
        let wall = self.flight_start.map_or(0.0, |s| s.elapsed().as_secs_f64());
        let r = &mut self.report;
        r.interrupted = interrupted;
        r.flight_wall_time_s = wall;
        r.flight_sim_time_s = self.samples.last().map_or(0.0, |s| s.t);
        r.steps_per_second = if wall > 0.0 {
            r.steps as f64 / wall
        } else {
            0.0
        };
        self.links.report(&mut r.faults);
        r.faults.heartbeats_dropped = self.heartbeat.dropped.load(Ordering::Relaxed);
        r.skipped_frames = self.faces.iter().map(|f| f.link.skipped()).sum();
        r.mavlink1_frames = self.faces.iter().map(|f| f.link.mavlink1_frames()).sum();
        info!(
            steps = r.steps,
            missed = r.missed_steps,
            steps_per_second = r.steps_per_second.round(),
            survived = summary.survived,
            "run over"
        );
        if let Some(dir) = &self.opts.out {
            fs::create_dir_all(dir).map_err(Error::io(format!("creating {}", dir.display())))?;
            let write = |name: &str, text: String| {
                let path = dir.join(name);
                fs::write(&path, text).map_err(Error::io(format!("writing {}", path.display())))
            };
            let json = Error::io("encoding the summary as JSON");
            let summary_json =
                serde_json::to_string_pretty(&summary).map_err(|e| json(e.into()))?;
            write("summary.json", summary_json + "\n")?;
            let json = Error::io("encoding the report as JSON");
            let report_json =
                serde_json::to_string_pretty(&self.report).map_err(|e| json(e.into()))?;
            write("sitl_report.json", report_json + "\n")?;
            let path = dir.join("timeseries.csv");
            let what = format!("writing {}", path.display());
            let csv = fs::File::create(&path).map_err(Error::io(what.clone()))?;
            scenario::summary::write_timeseries(BufWriter::new(csv), self.team, &self.samples)
                .map_err(Error::io(what))?;
            info!(dir = %dir.display(), "summary.json, timeseries.csv, sitl_report.json written");
        }
        Ok(SitlRun {
            summary,
            report: self.report,
            samples: self.samples,
        })
    }
}

async fn send(link: &Link, msg: &MavMessage) {
    if let Err(e) = link.send(msg).await {
        debug!("MAVLink send: {e}");
    }
}
