//! The closed loop in one process: the scenario's references and events, one controller
//! per robot (or the centralized PID baseline), and the nonlinear plant, sampled every
//! control period with a zero-order hold (sec. 5.1). No MAVLink, no clock.

use control::{TeamError, TeamGains};
use nalgebra::Vector3;
use sim::{Event, Plant, PlantParams, RotorParams, SimConfig};
use team::Team;

use crate::controllers::{ControllerKind, TeamController};
use crate::file::{EventSpec, ScenarioFile};
use crate::summary::{Sample, Summary, summarize};

/// How a run is carried out.
#[derive(Debug, Clone, Copy)]
pub struct RunOptions {
    pub controller: ControllerKind,
    /// RK4 step [s] (10 us in the paper).
    pub rk4_step: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Vgassc,
            rk4_step: sim::DEFAULT_STEP,
        }
    }
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub samples: Vec<Sample>,
    pub summary: Summary,
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(
        "scenario {scenario}: event[{index}] names robot {robot}, which is not in team `{team}`"
    )]
    UnknownRobot {
        scenario: String,
        index: usize,
        robot: u32,
        team: String,
    },
    #[error("scenario {scenario}: the plant: {source}")]
    Plant {
        scenario: String,
        source: sim::params::ParamError,
    },
    #[error("scenario {scenario}: {source}")]
    Event {
        scenario: String,
        source: sim::plant::EventError,
    },
    #[error("controller: {0}")]
    Controller(#[from] TeamError),
}

/// Plant parameters of a team with the scenario's actual initial mass and COM.
pub fn plant_params(team: &Team, mass: f64, com: [f64; 2]) -> PlantParams {
    let c = &team.config;
    PlantParams {
        g: c.flight.g,
        mass,
        inertia: Vector3::from(c.payload.inertia),
        com: Vector3::new(com[0], com[1], c.payload.com[2]),
        robots: team
            .robots
            .iter()
            .map(|r| RotorParams {
                position: r.position,
                direction: r.direction,
                c_q: r.kind.c_q,
                min_thrust: r.kind.min_thrust,
                max_thrust: r.kind.max_thrust,
                time_constant: r.kind.motor_time_constant,
            })
            .collect(),
    }
}

/// A scenario being flown: the plant, the scenario's clock and its events. The caller
/// closes the loop: each tick it reads [`Flight::measure`] and [`Flight::reference`],
/// computes the thrusts and hands them to [`Flight::advance`]. The in-process loop
/// ([`run`]) and the SITL shim both drive the plant this way.
pub struct Flight<'a> {
    file: &'a ScenarioFile,
    plant: Plant,
    events: Vec<(f64, Event)>,
    h: f64,
    ticks: u64,
    k: u64,
    latched: bool,
    crash: Option<sim::Crash>,
}

/// What the controller side must learn at the start of a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Notice {
    /// Robot (index) failed (`true`) or was restored (`false`) by a scenario event.
    Failure(usize, bool),
    /// The scenario's u0 latch time has come.
    LatchU0,
}

impl<'a> Flight<'a> {
    pub fn new(file: &'a ScenarioFile, team: &Team, rk4_step: f64) -> Result<Self, RunError> {
        let s = &file.scenario;

        let config = SimConfig {
            step: rk4_step,
            contact: s.contact.as_ref().map(crate::file::contact_model),
            crash_rules: true,
        };
        let mut plant =
            Plant::with_config(plant_params(team, s.initial.mass, s.initial.com), config).map_err(
                |source| RunError::Plant {
                    scenario: s.name.clone(),
                    source,
                },
            )?;
        let mut start = sim::BodyState::at_rest(Vector3::from(s.initial.position));
        start.attitude = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, s.initial.yaw);
        plant.set_state(&start);
        // Start in equilibrium where the scenario starts airborne: every motor at its
        // initial u0 (on the ground the contact model holds the body).
        plant.set_thrusts(&team.initial_u0s());
        let h = team.config.flight.control_period;
        Ok(Self {
            file,
            plant,
            events: plant_events(file, team)?,
            h,
            ticks: (s.duration / h).round() as u64,
            k: 0,
            latched: false,
            crash: None,
        })
    }

    /// Simulated time of the current tick [s].
    pub fn time(&self) -> f64 {
        self.k as f64 * self.h
    }

    /// Control period [s].
    pub fn period(&self) -> f64 {
        self.h
    }

    /// The scenario is over: its duration is flown or the team crashed.
    pub fn finished(&self) -> bool {
        self.k > self.ticks || self.crash.is_some()
    }

    pub fn crash(&self) -> Option<sim::Crash> {
        self.crash
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Applies the scenario events due at this tick to the plant and says what the
    /// controllers must be told.
    pub fn begin_tick(&mut self) -> Result<Vec<Notice>, RunError> {
        let t = self.time();
        let mut notices = Vec::new();
        while let Some(index) = self
            .events
            .iter()
            .position(|(time, _)| *time <= t + 0.5 * self.h)
        {
            let (_, event) = self.events.remove(index);
            self.apply(&event)?;
            match event {
                Event::FailRobot(j) => notices.push(Notice::Failure(j, true)),
                Event::RestoreRobot(j) => notices.push(Notice::Failure(j, false)),
                _ => {}
            }
        }
        let latch = self.file.scenario.u0_latch_time;
        if !self.latched && latch.is_some_and(|tl| t >= tl - 0.5 * self.h) {
            self.latched = true;
            notices.push(Notice::LatchU0);
        }
        if self.crash.is_none() {
            self.crash = self.plant.crash();
        }
        Ok(notices)
    }

    /// Applies a plant event now (e.g. a motor failure injected over MAVLink).
    pub fn apply(&mut self, event: &Event) -> Result<(), RunError> {
        self.plant.apply(event).map_err(|source| RunError::Event {
            scenario: self.file.scenario.name.clone(),
            source,
        })
    }

    pub fn measure(&self) -> sim::Measurement {
        self.plant.measure()
    }

    pub fn reference(&self) -> crate::file::ReferencePoint {
        self.file.reference_at(self.time())
    }

    /// Holds `thrusts` for one control period (zero-order hold) and moves to the next tick.
    pub fn advance(&mut self, thrusts: &[f64]) {
        if self.k < self.ticks && self.crash.is_none() {
            self.crash = self.plant.advance(thrusts, self.h);
        }
        self.k += 1;
    }
}

/// Runs a scenario to its end or to a crash. `progress` is called with the simulated time
/// about once per simulated second.
pub fn run(
    file: &ScenarioFile,
    team: &Team,
    gains: &TeamGains,
    options: &RunOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<RunResult, RunError> {
    let mut flight = Flight::new(file, team, options.rk4_step)?;
    let mut controller = TeamController::new(options.controller, team, gains)?;
    let mut samples = Vec::with_capacity((file.scenario.duration / flight.period()) as usize + 1);
    let mut thrusts = vec![0.0; team.robots.len()];
    let mut next_progress = 0.0;
    while !flight.finished() {
        for notice in flight.begin_tick()? {
            match notice {
                Notice::Failure(j, failed) => controller.set_failed(j, failed),
                Notice::LatchU0 => controller.latch_u0(),
            }
        }
        let t = flight.time();
        let m = flight.measure();
        let reference = flight.reference();
        let internals = controller.step(&m, &reference, &mut thrusts);
        samples.push(Sample::new(t, &m, &reference, &thrusts, internals));
        flight.advance(&thrusts);
        if t >= next_progress {
            progress(t);
            next_progress += 1.0;
        }
    }
    let summary = summarize(file, team, options.controller, &samples, flight.crash());
    Ok(RunResult { samples, summary })
}

/// The scenario's events as plant events (robot ids mapped to indices), in time order.
fn plant_events(file: &ScenarioFile, team: &Team) -> Result<Vec<(f64, Event)>, RunError> {
    let index_of = |k: usize, id: u32| {
        team.robots
            .iter()
            .position(|r| r.id == id)
            .ok_or(RunError::UnknownRobot {
                scenario: file.scenario.name.clone(),
                index: k,
                robot: id,
                team: team.config.name.clone(),
            })
    };
    let mut out = Vec::new();
    for (k, e) in file.scenario.events.iter().enumerate() {
        let event = match e {
            EventSpec::Mass { mass, .. } => Event::SetMass(*mass),
            EventSpec::Com { com, .. } => {
                Event::SetCom([com[0], com[1], team.config.payload.com[2]])
            }
            EventSpec::Failure { robot, .. } => Event::FailRobot(index_of(k, *robot)?),
            EventSpec::Restore { robot, .. } => Event::RestoreRobot(index_of(k, *robot)?),
        };
        out.push((e.time(), event));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}
