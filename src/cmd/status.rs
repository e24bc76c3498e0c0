//! `scratchteam status --mavlink CONN`: a live view of the team from the daemon's
//! ground-station link: the daemon's heartbeat (armed or standby, failsafe), per-robot
//! thrust and integrator (its NAMED_VALUE_FLOAT telemetry `u<id>`, `phi<id>`) with their
//! age, failed robots and the last events (STATUSTEXT).
//!
//! A listener, not an operator: its heartbeat is MAV_TYPE_GENERIC, which the daemon's
//! ground-station-loss failsafe does not count (only MAV_TYPE_GCS heartbeats are), so
//! closing it starts no descent. On the operator's port it is a listener: the daemon
//! sends it its heartbeat, STATUSTEXT and telemetry, and the replies stay with the
//! operator (docs/operations.md).

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use link::Inbound;

/// Telemetry older than this is shown as stale, not as the robot's state [s].
const STALE_S: f64 = 1.0;

#[derive(clap::Args)]
pub struct Args {
    /// The daemon's ground-station link, e.g. udpout:127.0.0.1:14541.
    #[arg(long)]
    mavlink: String,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    duration: Option<f64>,
    /// MAVLink 2 signing key FILE (64 hex characters), the daemon's: our heartbeat is
    /// signed and the daemon's signed messages are verified.
    #[arg(long)]
    signing_key: Option<std::path::PathBuf>,
    /// Print one report at the end instead of redrawing the screen.
    #[arg(long)]
    plain: bool,
}

#[derive(Default)]
struct View {
    daemon_heartbeat: Option<Instant>,
    /// MAV_STATE of the daemon's last heartbeat: CRITICAL while a failsafe holds or descends.
    daemon_state: u8,
    /// The daemon's last heartbeat says armed (it flies the team).
    daemon_armed: bool,
    /// PX4's name of the mode in the daemon's last heartbeat (the team as one PX4
    /// vehicle: Offboard, Hold, Takeoff, Land).
    daemon_mode: Option<&'static str>,
    /// The last failsafe STATUSTEXT.
    failsafe: Option<String>,
    /// Largest tick lateness of the daemon's last telemetry interval [us].
    late_us: Option<f64>,
    late_worst_us: f64,
    /// Per robot id: thrust [N], integrator, when its telemetry last came.
    robots: BTreeMap<u32, (f64, f64, Instant)>,
    /// Robots the daemon reported with a motor at 0 rpm while commanded (PX4's ESC
    /// telemetry: a motor failed outside the daemon).
    dead: BTreeSet<u32>,
    events: Vec<String>,
}

impl View {
    fn take(&mut self, inbound: Inbound) {
        match inbound {
            Inbound::Heartbeat(h) if h.component == link::MAV_COMP_ID_ONBOARD_COMPUTER => {
                self.daemon_heartbeat = Some(Instant::now());
                self.daemon_state = h.system_status;
                self.daemon_armed = h.armed;
                self.daemon_mode = h
                    .px4_main_mode()
                    .and_then(|main| link::px4_mode_name(main, (h.custom_mode >> 24) as u8));
            }
            Inbound::Telemetry(t) if t.name.as_str() == "late_us" => {
                self.late_us = Some(t.value);
                self.late_worst_us = self.late_worst_us.max(t.value);
            }
            Inbound::Telemetry(t) => {
                let name = t.name.as_str();
                let (key, id) = name.split_at(
                    name.find(|c: char| c.is_ascii_digit())
                        .unwrap_or(name.len()),
                );
                if let Ok(id) = id.parse::<u32>() {
                    let now = Instant::now();
                    let e = self.robots.entry(id).or_insert((f64::NAN, f64::NAN, now));
                    match key {
                        "u" => e.0 = t.value,
                        "phi" => e.1 = t.value,
                        _ => {}
                    }
                    e.2 = now;
                }
            }
            Inbound::Status(s) => {
                if let Some(id) = dead_motor(s.text.as_str()) {
                    self.dead.insert(id);
                }
                if s.text.as_str().starts_with("failsafe ") {
                    self.failsafe = Some(s.text.as_str().to_owned());
                }
                self.events
                    .push(format!("{:?}: {}", s.severity, s.text.as_str()));
                if self.events.len() > 8 {
                    self.events.remove(0);
                }
            }
            _ => {}
        }
    }

    fn render(&self) -> String {
        let mut out = String::new();
        let hb = match self.daemon_heartbeat {
            Some(t) if t.elapsed().as_secs_f64() > 3.0 * STALE_S => format!(
                "heartbeat {:.1} s ago: STALE, state unknown",
                t.elapsed().as_secs_f64()
            ),
            Some(t) => format!(
                "heartbeat {:.1} s ago, {}{}",
                t.elapsed().as_secs_f64(),
                if self.daemon_armed {
                    "armed, flying"
                } else {
                    "standby, not flying"
                },
                self.daemon_mode
                    .map_or(String::new(), |m| format!(", mode {m}"))
            ),
            None => "no heartbeat yet".into(),
        };
        out += &format!("daemon: {hb}\n");
        let state = match self.daemon_state {
            link::MAV_STATE_CRITICAL => "ACTIVE (holding or descending)",
            _ if self.daemon_heartbeat.is_none() => "unknown",
            _ if self.failsafe.is_some() => "none now",
            _ => "none",
        };
        out += &format!("failsafe: {state}\n");
        if let Some(f) = &self.failsafe {
            out += &format!("  last: {f}\n");
        }
        if let Some(late) = self.late_us {
            out += &format!(
                "tick lateness: {late:.0} us (max of the last 0.1 s), worst seen {:.0} us\n",
                self.late_worst_us
            );
        }
        out += "  robot  thrust [N]      phi   state\n";
        for (id, (u, phi, at)) in &self.robots {
            let age = at.elapsed().as_secs_f64();
            let state = if age > STALE_S {
                format!("stale ({age:.1} s)")
            } else if *u == 0.0 {
                "off / failed".into()
            } else if self.dead.contains(id) {
                "MOTOR DEAD (0 rpm while commanded)".into()
            } else if self.daemon_armed {
                "flying".into()
            } else {
                "commanded, daemon not armed".into()
            };
            out += &format!("  {id:5}  {u:10.3}  {phi:7.3}   {state}\n");
        }
        out += "events:\n";
        for e in &self.events {
            out += &format!("  {e}\n");
        }
        out
    }
}

/// The robot id of the daemon's dead-motor STATUSTEXT ("robot 7: motor at 0 rpm while
/// commanded 4.2 N").
fn dead_motor(text: &str) -> Option<u32> {
    let rest = text.strip_prefix("robot ")?;
    let (id, what) = rest.split_once(':')?;
    what.trim_start()
        .starts_with("motor at 0 rpm")
        .then(|| id.parse().ok())
        .flatten()
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let signing = crate::gcs::signing(args.signing_key.as_deref())?;
        let link = crate::gcs::connect(&args.mavlink, signing).await?;
        let mut view = View::default();
        let started = Instant::now();
        let mut next_heartbeat = Instant::now();
        let mut next_draw = Instant::now();
        loop {
            if args
                .duration
                .is_some_and(|d| started.elapsed().as_secs_f64() >= d)
            {
                break;
            }
            // Our heartbeat tells the daemon's udpin link where we are; a listener's
            // heartbeat, not a ground station's (no link-loss failsafe hangs on it).
            if Instant::now() >= next_heartbeat {
                link.send(&link::encode::heartbeat_listener()).await?;
                next_heartbeat += Duration::from_secs(1);
            }
            if let Ok(r) = tokio::time::timeout(Duration::from_millis(100), link.recv()).await {
                let (h, m) = r?;
                if let Ok(inbound) = link::decode(&h, &m) {
                    view.take(inbound);
                }
            }
            if !args.plain && Instant::now() >= next_draw {
                print!("\x1b[2J\x1b[H{}", view.render());
                std::io::stdout().flush()?;
                next_draw += Duration::from_millis(500);
            }
        }
        print!("{}", view.render());
        Ok(ExitCode::SUCCESS)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dead_motors_stale_telemetry_and_a_standby_daemon_are_not_flying() {
        assert_eq!(
            dead_motor("robot 7: motor at 0 rpm while commanded 4.2 N"),
            Some(7)
        );
        assert_eq!(dead_motor("robot 7 motor off"), None);
        let now = Instant::now();
        let mut v = View {
            daemon_heartbeat: Some(now),
            daemon_armed: true,
            ..View::default()
        };
        v.robots.insert(1, (4.0, 0.1, now));
        v.robots.insert(2, (4.0, 0.1, now));
        v.robots.insert(3, (4.0, 0.1, now - Duration::from_secs(3)));
        v.dead.insert(2);
        v.take(Inbound::Heartbeat(link::Heartbeat {
            system: 1,
            component: link::MAV_COMP_ID_ONBOARD_COMPUTER,
            autopilot: link::MAV_AUTOPILOT_PX4,
            mav_type: 2,
            base_mode: link::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            custom_mode: link::px4_custom_mode(4, 6),
            system_status: 4,
            armed: true,
        }));
        let text = v.render();
        assert!(text.contains("armed, flying, mode Land"), "{text}");
        let row = |id: &str| {
            text.lines()
                .find(|l| l.trim_start().starts_with(id))
                .unwrap()
                .to_owned()
        };
        assert!(row("1 ").ends_with("flying"), "{text}");
        assert!(row("2 ").contains("MOTOR DEAD"), "{text}");
        assert!(row("3 ").contains("stale"), "{text}");
        v.daemon_armed = false;
        let text = v.render();
        assert!(text.contains("standby, not flying"), "{text}");
        assert!(!text.contains("  flying"), "{text}");
    }
}
