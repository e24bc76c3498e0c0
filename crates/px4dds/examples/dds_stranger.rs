//! A stranger on PX4's DDS domain, for the attack tests (tests/dds_attack.rs): a second
//! participant that is not PX4's agent and writes what the red team wrote.
//!
//! ```text
//! dds_stranger --release 1.16 [--domain 0] [--all-interfaces] [--wait 1.5] ATTACK...
//! ```
//!
//! Attacks, run in the order given, after `--wait` seconds of discovery:
//!
//! - `status`: one vehicle_status (nav_state 4, standby) and one vehicle_control_mode
//!   (disarmed, allocation on), as PX4 would send them after a disarm;
//! - `short`: an 8-byte sample (the header and 4 bytes) on vehicle_status and on
//!   vehicle_control_mode;
//! - `burst`: vehicle_status with nav_state 4 (position, not offboard), armed, at 500 Hz
//!   for 1.5 s;
//! - `motors`: (as a companion, to PX4's side) an 8-byte ActuatorMotors, then one with
//!   every motor at 0 stamped `timestamp_sample` = 2^62;
//! - `answer`: for 4 s, answers every message_format_request as PX4's agent would (the
//!   release's hashes): a companion that hears it passes its start-up check.
//!
//! Best-effort DDS loses a lone sample now and then, so `status`, `short` and `motors`
//! write theirs [`REPEAT`] times, 20 ms apart (each one alone did the damage before).
//! DDS on 127.0.0.1 only, unless `--all-interfaces`. Prints one JSON line per attack
//! with the samples it wrote.

use std::time::{Duration, Instant};

use px4dds::Release;
use px4dds::topics::Px4Topic;
use px4dds::transport::{DdsConfig, Px4Dds, only_networks};
use px4dds::wire::{self, ControlMode, Status};

/// An 8-byte sample: the CDR_LE header and 4 bytes, far short of any PX4 message.
const SHORT: [u8; 8] = [0x00, 0x01, 0x00, 0x00, 0xde, 0xad, 0xbe, 0xef];
/// How often a single-sample attack is written.
const REPEAT: u64 = 5;
const REPEAT_GAP: Duration = Duration::from_millis(20);

struct Args {
    release: Release,
    domain: u16,
    all_interfaces: bool,
    wait: f64,
    attacks: Vec<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        release: Release::V1_16,
        domain: 0,
        all_interfaces: false,
        wait: 1.5,
        attacks: Vec::new(),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--release" => a.release = value()?.parse().map_err(|e| format!("{e}"))?,
            "--domain" => a.domain = value()?.parse().map_err(|e| format!("--domain: {e}"))?,
            "--wait" => a.wait = value()?.parse().map_err(|e| format!("--wait: {e}"))?,
            "--all-interfaces" => a.all_interfaces = true,
            "status" | "short" | "burst" | "motors" | "answer" => a.attacks.push(flag),
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    Ok(a)
}

fn main() {
    let args = parse_args().unwrap_or_else(|e| {
        eprintln!("dds_stranger: {e}");
        std::process::exit(2);
    });
    if let Err(e) = run(&args) {
        eprintln!("dds_stranger: {e}");
        std::process::exit(1);
    }
}

fn participant(args: &Args, px4_side: bool) -> Result<Px4Dds, Box<dyn std::error::Error>> {
    let mut config = if px4_side {
        DdsConfig::px4_side(args.domain, None, args.release)
    } else {
        DdsConfig::gate(args.domain, None, args.release)
    };
    config.read = if px4_side {
        vec![Px4Topic::MessageFormatRequest]
    } else {
        Vec::new()
    };
    if !args.all_interfaces {
        config.only_networks = only_networks(&[]);
    }
    Ok(Px4Dds::new(&config)?)
}

fn run(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let mut px4 = participant(args, true)?;
    let companion = participant(args, false)?;
    std::thread::sleep(Duration::from_secs_f64(args.wait));
    let r = args.release;
    let status = |nav_state, arming_state| Status {
        timestamp_us: 0,
        nav_state,
        arming_state,
        failsafe: false,
    };
    for attack in &args.attacks {
        let mut sent = 0u64;
        match attack.as_str() {
            "status" => {
                for _ in 0..REPEAT {
                    px4.publish(
                        Px4Topic::VehicleStatus,
                        &wire::vehicle_status(r, &status(4, 1)),
                    )?;
                    let mode = ControlMode {
                        timestamp_us: 0,
                        armed: false,
                        offboard_enabled: false,
                        allocation_enabled: true,
                    };
                    px4.publish(
                        Px4Topic::VehicleControlMode,
                        &wire::vehicle_control_mode(r, &mode),
                    )?;
                    sent += 2;
                    std::thread::sleep(REPEAT_GAP);
                }
            }
            "short" => {
                for _ in 0..REPEAT {
                    px4.publish(Px4Topic::VehicleStatus, &SHORT)?;
                    px4.publish(Px4Topic::VehicleControlMode, &SHORT)?;
                    sent += 2;
                    std::thread::sleep(REPEAT_GAP);
                }
            }
            "burst" => {
                let sample = wire::vehicle_status(r, &status(4, wire::ARMING_STATE_ARMED));
                let start = Instant::now();
                let period = Duration::from_millis(2);
                while start.elapsed() < Duration::from_millis(1500) {
                    px4.publish(Px4Topic::VehicleStatus, &sample)?;
                    sent += 1;
                    std::thread::sleep(
                        (start + period * sent as u32).saturating_duration_since(Instant::now()),
                    );
                }
            }
            "answer" => {
                let start = Instant::now();
                while start.elapsed() < Duration::from_secs(4) {
                    for s in px4.take(Px4Topic::MessageFormatRequest)?.samples {
                        let Ok((protocol_version, topic_name)) =
                            wire::decode_message_format_request(r, &s.bytes)
                        else {
                            continue;
                        };
                        let uorb = topic_name.rsplit('/').next().unwrap_or_default();
                        let hash = Px4Topic::ALL
                            .into_iter()
                            .find(|t| t.uorb_name() == uorb)
                            .map(|t| t.info(r).hash);
                        let response = wire::FormatResponse {
                            protocol_version,
                            topic_name,
                            success: hash.is_some(),
                            message_hash: hash.unwrap_or(0),
                        };
                        px4.publish(
                            Px4Topic::MessageFormatResponse,
                            &wire::message_format_response(r, &response),
                        )?;
                        sent += 1;
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            _ => {
                let far = wire::actuator_motors_sampled(r, &[0.0; 12], 1 << 62);
                for sample in [&SHORT[..], &far] {
                    for _ in 0..REPEAT {
                        companion.publish(Px4Topic::ActuatorMotors, sample)?;
                        sent += 1;
                        std::thread::sleep(REPEAT_GAP);
                    }
                }
            }
        }
        println!("{{\"attack\":\"{attack}\",\"samples\":{sent}}}");
    }
    // Best effort: give rustdds' threads a moment to send the last samples.
    std::thread::sleep(Duration::from_millis(200));
    Ok(())
}
