//! Re-flies the VG-ASSC flights of a sweep that crashed although a static hover exists, and
//! says for each which event it did not survive (the mass/COM step or the failure), which
//! robot reached a thrust limit first after it, when, with its RFC term u_f (eq. (uf_dec))
//! and its integral term rho(phi) (eq. (assc)), and which robots sit at a limit 0.1 s before
//! the crash. `sharing` is the controller's hover after that event on the sharing lines of
//! the initial u0s, `sharing_now` the same on the lines as they stand just before the event
//! (docs/robustness.md, the failure classes):
//! `cargo run --release -p scenario --example lost_cases -- config/rectangle.toml out/sweep_r/sweep.csv`

use std::path::PathBuf;

use control::TeamGains;
use scenario::controllers::{ControllerKind, Internals, TeamController};
use scenario::hover::controller_hover;
use scenario::sweep::{self, SweepSpec};
use scenario::{Flight, Notice};

/// What happened after one event of a flight.
#[derive(Default)]
struct AfterEvent {
    time: f64,
    failed: Option<u32>,
    /// The controller's hover on the lines as they stood just before the event.
    sharing_now: Option<f64>,
    /// The first robot at a limit: id, "max" or "min", seconds after the event, u_f, rho.
    first: Option<(u32, &'static str, f64, f64, f64)>,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [config, csv] = args.as_slice() else {
        return Err("usage: lost_cases CONFIG SWEEP_CSV".into());
    };
    let config = PathBuf::from(config);
    let team = team::Team::load(&config)?.team;
    let g = rfc::load_certified(&team, &config.with_extension("gains.toml"))?.gains;
    let gains = TeamGains {
        f: g.f,
        g: g.g,
        phi_range: g.scale.phi_range,
    };
    let spec = SweepSpec::default();
    let opt = |v: Option<f64>| v.map_or("none".to_string(), |v| format!("{v:.3}"));
    let lost = sweep::read_csv(&PathBuf::from(csv))?
        .into_iter()
        .filter(|r| r.case.controller == ControllerKind::Vgassc && !r.survived)
        .filter(|r| r.hover_feasible());
    println!(
        "mass,com_x,com_y,robot,failure_time,lost_at,crash_after,reason,hover,sharing,sharing_now,first_robot,first_limit,first_after,first_u_f,first_rho,at_limit_0.1s_before_crash"
    );
    for r in lost {
        let case = r.case.clone();
        let file = sweep::case_scenario(&config, &team, &spec, &case);
        let mut flight = Flight::new(&file, &team, sim::DEFAULT_STEP)?;
        let mut controller = TeamController::new(ControllerKind::Vgassc, &team, &gains)?;
        let mut events = vec![AfterEvent {
            time: spec.disturbance,
            ..AfterEvent::default()
        }];
        if let Some(id) = case.robot {
            events.push(AfterEvent {
                time: case.failure_time,
                failed: Some(id),
                ..AfterEvent::default()
            });
        }
        let mut thrusts = vec![0.0; team.robots.len()];
        let mut history: Vec<Vec<String>> = Vec::new();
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
            let Internals::Robots(robots) = internals else {
                unreachable!("VG-ASSC flies robot controllers")
            };
            for e in events.iter_mut() {
                // the line each robot's thrust moves on, u = base + (U_p - U_n) phi / phi_range,
                // as it stands one tick before the event (at rest, u_f = 0)
                if e.sharing_now.is_none() && (t - (e.time - 0.005)).abs() < 1e-6 {
                    let base: Vec<f64> = (robots.iter().zip(&team.robots))
                        .map(|(c, r)| {
                            let s = r.kind.max_thrust - r.kind.min_thrust;
                            c.last().u_s - s * c.phi() / gains.phi_range
                        })
                        .collect();
                    e.sharing_now = controller_hover(&team, case.mass, case.com, e.failed, &base)
                        .map(|h| h.headroom);
                }
            }
            if t >= spec.disturbance {
                let current = events.iter_mut().rev().find(|e| t >= e.time);
                let mut at: Vec<String> = Vec::new();
                let mut first = None;
                for (c, robot) in robots.iter().zip(&team.robots) {
                    let s = c.last();
                    if s.failed {
                        continue;
                    }
                    let limit = if s.u >= robot.kind.max_thrust - 1e-9 {
                        "max"
                    } else if s.u <= robot.kind.min_thrust + 1e-9 {
                        "min"
                    } else {
                        continue;
                    };
                    at.push(format!("r{}@{limit}", robot.id));
                    first = first.or(Some((robot.id, limit, s.u_f, s.u_s - c.u0())));
                }
                if let (Some(e), Some((id, limit, u_f, rho))) = (current, first)
                    && e.first.is_none()
                {
                    e.first = Some((id, limit, t - e.time, u_f, rho));
                }
                history.push(at);
                if history.len() > 21 {
                    history.remove(0);
                }
            }
            flight.advance(&thrusts);
        }
        let crash = flight.crash();
        let crash_time = crash.map_or(f64::INFINITY, |c| c.time);
        let Some(e) = events.iter().rev().find(|e| e.time <= crash_time) else {
            continue;
        };
        let (id, limit, after, u_f, rho) = e.first.unwrap_or((0, "-", f64::NAN, 0.0, 0.0));
        let sharing = controller_hover(&team, case.mass, case.com, e.failed, &team.initial_u0s())
            .map(|h| h.headroom);
        println!(
            "{},{},{},{},{},{},{:.3},{},{},{},{},r{id},{limit},{after:.3},{u_f:.3},{rho:.3},{}",
            case.mass,
            case.com[0],
            case.com[1],
            case.robot.map_or("none".into(), |r| r.to_string()),
            case.failure_time,
            e.failed
                .map_or("disturbance".to_string(), |id| format!("failure of {id}")),
            crash_time - e.time,
            crash.map_or("-".into(), |c| format!("{:?}", c.reason)),
            opt(r.hover_headroom),
            opt(sharing),
            opt(e.sharing_now),
            history.first().map(|at| at.join(" ")).unwrap_or_default(),
        );
    }
    Ok(())
}
