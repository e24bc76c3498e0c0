//! The robustness map: many in-process flights over the design envelope (mass over
//! [m1, m2], the COM over its range, the failure of each robot that may fail, at several
//! times), for VG-ASSC and the PID baseline. Cases are enumerated deterministically so a
//! campaign can be cut into shards (`K/N`: case k belongs to shard k mod N) that any batch
//! scheduler runs, and the shards' CSV files merged into one table.

use std::fmt::Write as _;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use team::Team;

use crate::controllers::ControllerKind;
use crate::file::{EventSpec, Initial, ReferencePoint, Scenario, ScenarioFile};
use crate::run::{RunError, RunOptions, run};
use control::TeamGains;

/// The flight every case flies: hover at (0, 0, 2) m at the middle of the mass range, u0
/// latched at `latch`, then the case's mass and COM at `disturbance`, the failure at the
/// case's time, and `settle` seconds after the last event.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSpec {
    /// Masses per axis of the grid over [m1, m2] (>= 1; 1 = the middle).
    pub masses: usize,
    /// Failure times [s].
    pub failure_times: Vec<f64>,
    pub latch: f64,
    pub disturbance: f64,
    pub settle: f64,
    pub controllers: Vec<ControllerKind>,
}

impl Default for SweepSpec {
    fn default() -> Self {
        Self {
            masses: 3,
            failure_times: vec![22.0, 26.0, 30.0],
            latch: 12.0,
            disturbance: 20.0,
            settle: 15.0,
            controllers: vec![ControllerKind::Vgassc, ControllerKind::Pid],
        }
    }
}

/// One flight of the campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub index: usize,
    pub controller: ControllerKind,
    pub mass: f64,
    /// COM (x, y) [m]: the nominal COM or a COM-range vertex.
    pub com: [f64; 2],
    /// Failing robot id (None: no failure).
    pub robot: Option<u32>,
    pub failure_time: f64,
}

/// What a case produced.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseResult {
    pub case: Case,
    pub survived: bool,
    pub crash_time_s: Option<f64>,
    /// Largest |p - p_ref| after the disturbance [m] (until the crash if any).
    pub worst_error_m: f64,
    pub final_error_m: f64,
    /// The case's static hover headroom after the failure ([`crate::hover`]): negative
    /// when no controller can hover it within the thrust limits; `None` when no hover
    /// exists at all.
    pub hover_headroom: Option<f64>,
    /// The same on the design model's quadrants ([`crate::hover::quadrant_headroom`]).
    pub quadrant_headroom: Option<f64>,
    /// The same for the hover the decentralized controller can settle in, each quadrant
    /// sharing its load along its robots' rho lines ([`crate::hover::controller_hover`]),
    /// the smaller of the two states the flight must hold: after the mass/COM step with
    /// every robot working, and after the failure. `None` when either has no such hover.
    pub controller_headroom: Option<f64>,
}

impl CaseResult {
    /// The case satisfies the paper's assumption that a hover within the thrust limits
    /// exists (sec. 4.1.2).
    pub fn hover_feasible(&self) -> bool {
        self.hover_headroom.is_some_and(|s| s >= 0.0)
    }

    /// The design model's quadrants can hover the case within their capacities.
    pub fn quadrant_feasible(&self) -> bool {
        self.quadrant_headroom.is_some_and(|s| s >= 0.0)
    }

    /// The controller's own sharing inside the quadrants can hover the case.
    pub fn controller_feasible(&self) -> bool {
        self.controller_headroom.is_some_and(|s| s >= 0.0)
    }
}

/// Every case, in a fixed order: controller x mass x COM x (no failure, each robot of a
/// quadrant with more than one robot x each failure time).
pub fn cases(team: &Team, spec: &SweepSpec) -> Vec<Case> {
    let [m1, m2] = team.config.design.mass_range;
    let masses: Vec<f64> = if spec.masses <= 1 || m1 == m2 {
        vec![0.5 * (m1 + m2)]
    } else {
        (0..spec.masses)
            .map(|k| m1 + (m2 - m1) * k as f64 / (spec.masses - 1) as f64)
            .collect()
    };
    let nominal = [team.config.payload.com[0], team.config.payload.com[1]];
    let coms: Vec<[f64; 2]> = std::iter::once(nominal)
        .chain(team.config.design.com_range.iter().copied())
        .collect();
    let mut failures: Vec<(Option<u32>, f64)> = vec![(None, 0.0)];
    for r in &team.robots {
        if team.quadrants[r.quadrant].robots.len() > 1 {
            failures.extend(spec.failure_times.iter().map(|&t| (Some(r.id), t)));
        }
    }
    let mut out = Vec::new();
    for &controller in &spec.controllers {
        for &mass in &masses {
            for &com in &coms {
                for &(robot, failure_time) in &failures {
                    out.push(Case {
                        index: out.len(),
                        controller,
                        mass,
                        com,
                        robot,
                        failure_time,
                    });
                }
            }
        }
    }
    out
}

/// Keeps the cases of shard `k` of `n` (0-based k).
pub fn shard(cases: Vec<Case>, k: usize, n: usize) -> Vec<Case> {
    cases.into_iter().filter(|c| c.index % n == k).collect()
}

/// The scenario a case flies.
pub fn case_scenario(team_file: &Path, team: &Team, spec: &SweepSpec, case: &Case) -> ScenarioFile {
    let [m1, m2] = team.config.design.mass_range;
    let mut events = vec![
        EventSpec::Mass {
            time: spec.disturbance,
            mass: case.mass,
        },
        EventSpec::Com {
            time: spec.disturbance,
            com: case.com,
        },
    ];
    if let Some(robot) = case.robot {
        events.push(EventSpec::Failure {
            time: case.failure_time,
            robot,
        });
    }
    let last = spec
        .failure_times
        .iter()
        .copied()
        .fold(spec.disturbance, f64::max);
    ScenarioFile {
        path: team_file.to_path_buf(),
        scenario: Scenario {
            name: format!("sweep-{}", case.index),
            team: team_file.file_name().map(PathBuf::from).unwrap_or_default(),
            gains: None,
            duration: last + spec.settle,
            initial: Initial {
                position: [0.0, 0.0, 2.0],
                yaw: 0.0,
                mass: 0.5 * (m1 + m2),
                com: [team.config.payload.com[0], team.config.payload.com[1]],
            },
            u0_latch_time: Some(spec.latch),
            references: vec![ReferencePoint {
                time: 0.0,
                position: [0.0, 0.0, 2.0],
                yaw: 0.0,
            }],
            events,
            contact: None,
            step: None,
        },
    }
}

/// Flies one case.
pub fn run_case(
    team_file: &Path,
    team: &Team,
    gains: &TeamGains,
    spec: &SweepSpec,
    case: &Case,
) -> Result<CaseResult, RunError> {
    let file = case_scenario(team_file, team, spec, case);
    let options = RunOptions {
        controller: case.controller,
        ..RunOptions::default()
    };
    let result = run(&file, team, gains, &options, &mut |_| {})?;
    let error = |s: &crate::Sample| -> f64 {
        (0..3)
            .map(|k| (s.position[k] - s.reference[k]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let worst_error_m = result
        .samples
        .iter()
        .filter(|s| s.t >= spec.disturbance)
        .map(error)
        .fold(0.0, f64::max);
    Ok(CaseResult {
        case: case.clone(),
        survived: result.summary.survived,
        crash_time_s: result.summary.crash_time_s,
        worst_error_m,
        final_error_m: result.samples.last().map_or(f64::NAN, error),
        hover_headroom: crate::hover::static_hover(team, case.mass, case.com, case.robot)
            .map(|h| h.headroom),
        quadrant_headroom: crate::hover::quadrant_headroom(team, case.mass, case.com, case.robot),
        controller_headroom: controller_headroom(team, case),
    })
}

/// [`CaseResult::controller_headroom`].
fn controller_headroom(team: &Team, case: &Case) -> Option<f64> {
    let u0 = team.initial_u0s();
    let hold = |failed: Option<u32>| {
        crate::hover::controller_hover(team, case.mass, case.com, failed, &u0).map(|h| h.headroom)
    };
    let intact = hold(None)?;
    match case.robot {
        None => Some(intact),
        Some(_) => hold(case.robot).map(|h| h.min(intact)),
    }
}

const HEADER: &str = "index,controller,mass,com_x,com_y,robot,failure_time,survived,crash_time,worst_error,final_error,hover_headroom,quadrant_headroom,controller_headroom";

fn optional(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.6}")).unwrap_or_default()
}

/// Writes results as CSV (one shard's output, or a merged campaign).
pub fn write_csv(mut w: impl Write, results: &[CaseResult]) -> std::io::Result<()> {
    writeln!(w, "{HEADER}")?;
    for r in results {
        let c = &r.case;
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{:.6},{:.6},{},{},{}",
            c.index,
            c.controller.name(),
            c.mass,
            c.com[0],
            c.com[1],
            c.robot.map(|id| id.to_string()).unwrap_or_default(),
            c.failure_time,
            r.survived,
            r.crash_time_s
                .map(|t| format!("{t:.3}"))
                .unwrap_or_default(),
            r.worst_error_m,
            r.final_error_m,
            optional(r.hover_headroom),
            optional(r.quadrant_headroom),
            optional(r.controller_headroom),
        )?;
    }
    Ok(())
}

/// A sweep CSV that cannot be read back.
#[derive(Debug, thiserror::Error)]
#[error("{file}:{line}: {message}")]
pub struct SweepCsvError {
    pub file: PathBuf,
    pub line: usize,
    pub message: String,
}

/// Reads a CSV written by [`write_csv`].
pub fn read_csv(path: &Path) -> Result<Vec<CaseResult>, SweepCsvError> {
    let err = |line: usize, message: String| SweepCsvError {
        file: path.to_path_buf(),
        line,
        message,
    };
    let f = std::fs::File::open(path).map_err(|e| err(0, e.to_string()))?;
    let mut out = Vec::new();
    for (k, line) in std::io::BufReader::new(f).lines().enumerate() {
        let line = line.map_err(|e| err(k + 1, e.to_string()))?;
        if k == 0 {
            if line != HEADER {
                return Err(err(1, format!("not a sweep CSV: header `{line}`")));
            }
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 14 {
            return Err(err(k + 1, format!("{} fields, expected 14", f.len())));
        }
        let num = |i: usize, name: &str| -> Result<f64, SweepCsvError> {
            f[i].parse()
                .map_err(|_| err(k + 1, format!("field `{name}`: `{}` is not a number", f[i])))
        };
        let controller = ControllerKind::from_name(f[1])
            .ok_or_else(|| err(k + 1, format!("field `controller`: unknown `{}`", f[1])))?;
        out.push(CaseResult {
            case: Case {
                index: num(0, "index")? as usize,
                controller,
                mass: num(2, "mass")?,
                com: [num(3, "com_x")?, num(4, "com_y")?],
                robot: if f[5].is_empty() {
                    None
                } else {
                    Some(num(5, "robot")? as u32)
                },
                failure_time: num(6, "failure_time")?,
            },
            survived: f[7] == "true",
            crash_time_s: if f[8].is_empty() {
                None
            } else {
                Some(num(8, "crash_time")?)
            },
            worst_error_m: num(9, "worst_error")?,
            final_error_m: num(10, "final_error")?,
            hover_headroom: if f[11].is_empty() {
                None
            } else {
                Some(num(11, "hover_headroom")?)
            },
            quadrant_headroom: if f[12].is_empty() {
                None
            } else {
                Some(num(12, "quadrant_headroom")?)
            },
            controller_headroom: if f[13].is_empty() {
                None
            } else {
                Some(num(13, "controller_headroom")?)
            },
        });
    }
    out.sort_by_key(|r| r.case.index);
    Ok(out)
}

/// The robustness table (Markdown): per controller and failing robot, survival over the
/// masses, COMs and failure times, and the worst error of the surviving flights; then every
/// failed case inside the envelope.
pub fn table(results: &[CaseResult]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| controller | failing robot | flights | survived | survival | worst error of survivors [m] |\n|---|---|---|---|---|---|"
    );
    let mut keys: Vec<(&'static str, Option<u32>)> = results
        .iter()
        .map(|r| (r.case.controller.name(), r.case.robot))
        .collect();
    keys.sort();
    keys.dedup();
    for (controller, robot) in keys {
        let group: Vec<&CaseResult> = results
            .iter()
            .filter(|r| r.case.controller.name() == controller && r.case.robot == robot)
            .collect();
        let ok = group.iter().filter(|r| r.survived).count();
        let worst = group
            .iter()
            .filter(|r| r.survived)
            .map(|r| r.worst_error_m)
            .fold(0.0, f64::max);
        let _ = writeln!(
            s,
            "| {controller} | {} | {} | {ok} | {:.0} % | {worst:.2} |",
            robot
                .map(|r| r.to_string())
                .unwrap_or_else(|| "none".into()),
            group.len(),
            100.0 * ok as f64 / group.len() as f64
        );
    }
    for controller in ["vgassc", "pid"] {
        let all: Vec<&CaseResult> = results
            .iter()
            .filter(|r| r.case.controller.name() == controller)
            .collect();
        if all.is_empty() {
            continue;
        }
        let ok = all.iter().filter(|r| r.survived).count();
        let _ = writeln!(
            s,
            "\n**{controller}**: {ok} of {} flights survived ({:.0} %).",
            all.len(),
            100.0 * ok as f64 / all.len() as f64
        );
        let feasible: Vec<&&CaseResult> = all.iter().filter(|r| r.hover_feasible()).collect();
        let feasible_ok = feasible.iter().filter(|r| r.survived).count();
        let _ = writeln!(
            s,
            "Where a static hover within the thrust limits exists ({} of {} flights; the rest no \
             controller can hover): {feasible_ok} survived ({:.1} %).",
            feasible.len(),
            all.len(),
            100.0 * feasible_ok as f64 / feasible.len().max(1) as f64
        );
        let quadrant: Vec<&&CaseResult> = all.iter().filter(|r| r.quadrant_feasible()).collect();
        let quadrant_ok = quadrant.iter().filter(|r| r.survived).count();
        let _ = writeln!(
            s,
            "Where the design model's quadrants can hover within their capacities ({} of {} \
             flights): {quadrant_ok} survived ({:.1} %).",
            quadrant.len(),
            all.len(),
            100.0 * quadrant_ok as f64 / quadrant.len().max(1) as f64
        );
        let sharing: Vec<&&CaseResult> = all.iter().filter(|r| r.controller_feasible()).collect();
        let sharing_ok = sharing.iter().filter(|r| r.survived).count();
        let _ = writeln!(
            s,
            "Where VG-ASSC's own sharing inside the quadrants can hover, after the step and after \
             the failure ({} of {} flights): \
             {sharing_ok} survived ({:.1} %).",
            sharing.len(),
            all.len(),
            100.0 * sharing_ok as f64 / sharing.len().max(1) as f64
        );
        let failed: Vec<String> = all
            .iter()
            .filter(|r| !r.survived)
            .map(|r| {
                let hover = match r.hover_headroom {
                    Some(h) if h >= 0.0 => format!("static hover headroom {h:.3}"),
                    Some(h) => format!("no static hover: {:.0} % over a thrust limit", -100.0 * h),
                    None => "no static hover".into(),
                };
                let hover = if r.hover_feasible() && !r.quadrant_feasible() {
                    format!("{hover}, not on the quadrants")
                } else {
                    hover
                };
                let hover = match r.controller_headroom {
                    Some(h) => format!("{hover}; VG-ASSC's sharing {h:.3}"),
                    None => format!("{hover}; no hover on VG-ASSC's sharing"),
                };
                format!(
                    "m = {:.2} kg, COM ({:+.2}, {:+.2}), {} -> crash at {:.1} s ({hover})",
                    r.case.mass,
                    r.case.com[0],
                    r.case.com[1],
                    r.case
                        .robot
                        .map(|id| format!("robot {id} fails at {} s", r.case.failure_time))
                        .unwrap_or_else(|| "no failure".into()),
                    r.crash_time_s.unwrap_or(f64::NAN)
                )
            })
            .collect();
        if !failed.is_empty() {
            let _ = writeln!(s, "Failed cells inside the design envelope:\n");
            for f in failed {
                let _ = writeln!(s, "* {f}");
            }
        }
    }
    s
}
