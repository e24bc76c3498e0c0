//! Drives the offboard gate at 200 Hz over DDS against a PX4 (or a stand-in for one),
//! for the CycloneDDS interop test (tests/interop/test_cyclonedds.py).
//!
//! ```text
//! offboard_stream --release 1.16 [--domain 0] [--namespace NS] [--robots 4]
//!                 [--seconds 4] [--stall-after 3] [--check-formats] [--loopback]
//! ```
//!
//! With `--check-formats` it first asks PX4 for the format hash of each message the gate
//! uses and exits with status 3 and the error on a mismatch, before any heartbeat.
//! Robot r commands `0.1 * (r + 1)` on `Motor r+1`. After `--stall-after` seconds the
//! control loop stops ticking (the process stays up), as if the daemon's loop hung.
//! Prints one JSON line per event on stdout: `engaged`, `stopped`, `stall` (with the
//! wall-clock time of the last tick) and a final `summary`.

use std::cell::RefCell;
use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use px4dds::Release;
use px4dds::motors::MotorMap;
use px4dds::offboard::{GateConfig, Input, OffboardGate, Output};
use px4dds::transport::{self, DdsConfig, Px4Dds};

const TICK: Duration = Duration::from_millis(5);

struct Args {
    release: Release,
    domain: u16,
    namespace: Option<String>,
    robots: usize,
    seconds: f64,
    stall_after: Option<f64>,
    check_formats: bool,
    loopback: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        release: Release::V1_16,
        domain: 0,
        namespace: None,
        robots: 4,
        seconds: 4.0,
        stall_after: None,
        check_formats: false,
        loopback: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--release" => a.release = value()?.parse().map_err(|e| format!("{e}"))?,
            "--domain" => a.domain = value()?.parse().map_err(|e| format!("--domain: {e}"))?,
            "--namespace" => a.namespace = Some(value()?),
            "--robots" => a.robots = value()?.parse().map_err(|e| format!("--robots: {e}"))?,
            "--seconds" => a.seconds = value()?.parse().map_err(|e| format!("--seconds: {e}"))?,
            "--stall-after" => {
                a.stall_after = Some(
                    value()?
                        .parse()
                        .map_err(|e| format!("--stall-after: {e}"))?,
                )
            }
            "--loopback" => a.loopback = true,
            "--check-formats" => a.check_formats = true,
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    Ok(a)
}

fn unix_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("offboard_stream: {e}");
            std::process::exit(2);
        }
    };
    if let Err(e) = run(&args) {
        eprintln!("offboard_stream: {e}");
        std::process::exit(1);
    }
}

fn run(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let mut config = DdsConfig::gate(args.domain, args.namespace.clone(), args.release);
    if args.loopback {
        config.only_networks = vec![IpAddr::V4(Ipv4Addr::LOCALHOST)];
    }
    let mut dds = Px4Dds::new(&config)?;
    if args.check_formats {
        dds = check_formats(dds).unwrap_or_else(|e| {
            println!(
                "{{\"event\":\"format_error\",\"error\":{:?}}}",
                e.to_string()
            );
            std::process::exit(3);
        });
    }
    let map = MotorMap::identity(args.robots)?;
    let commands: Vec<f32> = (0..args.robots).map(|r| 0.1 * (r as f32 + 1.0)).collect();
    let mut gate = OffboardGate::new(GateConfig::default(), map);

    let start = Instant::now();
    let now_us = || start.elapsed().as_micros() as u64;
    gate.handle(Input::Engage, now_us());
    let (mut ticks, mut heartbeats, mut motors) = (0u64, 0u64, 0u64);
    let mut next = start;
    let mut last_tick_unix = 0.0;
    loop {
        let elapsed = start.elapsed().as_secs_f64();
        if elapsed >= args.seconds {
            break;
        }
        let polled = dds.poll();
        for e in &polled.bad {
            eprintln!("offboard_stream: dropped a sample: {e}");
        }
        for input in polled.inputs {
            if let Input::HeartbeatMatched(m) = input {
                println!(
                    "{{\"event\":\"matched\",\"matched\":{m},\"unix_s\":{:.6}}}",
                    unix_s()
                );
            }
            report(&gate.handle(input, now_us()), elapsed);
        }
        let stalled = args.stall_after.is_some_and(|s| elapsed >= s);
        if stalled {
            if ticks > 0 && last_tick_unix > 0.0 {
                println!("{{\"event\":\"stall\",\"last_tick_unix_s\":{last_tick_unix:.6}}}");
                last_tick_unix = -1.0;
            }
        } else if !gate.stopped() {
            let out = gate.handle(
                Input::Tick {
                    commands: &commands,
                },
                now_us(),
            );
            dds.publish_outputs(&out)?;
            last_tick_unix = unix_s();
            ticks += 1;
            heartbeats += out.iter().filter(|o| **o == Output::Heartbeat).count() as u64;
            motors += out
                .iter()
                .filter(|o| matches!(o, Output::Motors(_)))
                .count() as u64;
            report(&out, elapsed);
        }
        next += TICK;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
    println!(
        "{{\"event\":\"summary\",\"ticks\":{ticks},\"heartbeats\":{heartbeats},\"motors\":{motors}}}"
    );
    Ok(())
}

/// Asks for each message's format hash and checks every answer, printing each
/// ([`px4dds::transport::check_formats`]); gives up after 5 s.
fn check_formats(dds: Px4Dds) -> Result<Px4Dds, Box<dyn std::error::Error>> {
    let dds = RefCell::new(dds);
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()?;
    runtime.block_on(transport::check_formats(
        || dds.borrow_mut(),
        Duration::from_secs(5),
        tokio::time::sleep,
        |topic, response| {
            println!(
                "{{\"event\":\"format\",\"message\":\"{}\",\"hash\":{}}}",
                topic.message(),
                response.message_hash
            )
        },
    ))?;
    Ok(dds.into_inner())
}

fn report(out: &[Output], elapsed: f64) {
    for o in out {
        match o {
            Output::Engaged => println!(
                "{{\"event\":\"engaged\",\"t\":{elapsed:.3},\"unix_s\":{:.6}}}",
                unix_s()
            ),
            Output::Stopped(r) => println!(
                "{{\"event\":\"stopped\",\"t\":{elapsed:.3},\"reason\":{:?}}}",
                r.to_string()
            ),
            _ => {}
        }
    }
}
