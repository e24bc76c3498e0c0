//! Plain timing bench (no harness): `cargo bench -p daemon --bench fanout [-- TICKS [ROUNDS]]`.
//!
//! The tick's fan-out and gathering, timed as the daemon times it ("compute": snapshot
//! built to motor message sent): the L-shape team's ten real robot tasks and the real
//! actuator writer, synthetic snapshots at 200 Hz, the motor messages over loopback UDP to
//! a socket that reads them. Three layouts (and the daemon's with the flight records that
//! `demo` writes too) in one run, interleaved round by round, each round's figures also as a
//! ratio to the round's multi-thread row (the machine is shared and noisy: compare ratios
//! of one run). First, the floor: what the tick's one `sendto` alone costs after a period
//! asleep, against the same from a thread that spins. The last line states #27's goal
//! against that floor, measured in the same run.

use std::path::PathBuf;
use std::time::Duration;

use daemon::fanout_bench::{Design, Idle, Run, run, sendto_floor};

/// (layout, flight records as `demo` writes them, name).
const ROWS: [(Design, bool, &str); 4] = [
    (
        Design::MultiThread,
        false,
        "all on a 2-worker multi-thread runtime (the daemon's before the flight thread)",
    ),
    (
        Design::Dedicated,
        false,
        "robot tasks + writer on a thread of their own",
    ),
    (
        Design::SingleThread,
        false,
        "all on one current-thread runtime (the daemon's flight thread)",
    ),
    (
        Design::SingleThread,
        true,
        "the same, with the .tlog and controller CSV",
    ),
];

fn main() {
    let mut args = std::env::args().skip(1).filter(|a| a != "--bench");
    let ticks: u64 = args.next().map_or(2_000, |a| a.parse().expect("TICKS"));
    let rounds: u32 = args.next().map_or(2, |a| a.parse().expect("ROUNDS"));
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let config = root.join("config/l_shape.toml");
    let gains = root.join("config/l_shape.gains.toml");
    let period = Duration::from_millis(5);
    println!(
        "fan-out: 10 robots, {ticks} ticks at {} Hz per row, {rounds} round(s)",
        1.0 / period.as_secs_f64()
    );
    println!(
        "the floor: one 120-byte sendto on loopback after each 5 ms idle period (1 000 sends)"
    );
    let mut floor_p99 = 0;
    println!("| the thread, between sends | p50 us | p99 us | max us |");
    println!("|---|---|---|---|");
    for (idle, name) in [
        (
            Idle::Asleep,
            "asleep (as the flight thread waits for its tick)",
        ),
        (Idle::Spinning, "spinning (never leaves the core)"),
    ] {
        let f = sendto_floor(idle, period, 1_000).expect("sendto floor");
        println!("| {name} | {} | {} | {} |", f.p50_us, f.p99_us, f.max_us);
        if idle == Idle::Asleep {
            floor_p99 = f.p99_us;
        }
    }
    println!();
    println!(
        "| round | layout | p50 us | p99 us | max us | mean us | p99 / multi-thread | late results | sent / received |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut daemon_p99 = Vec::new();
    for round in 1..=rounds {
        let mut base: Option<Run> = None;
        for (design, records, name) in ROWS {
            let dir = std::env::temp_dir().join(format!("fanout-bench-{}", std::process::id()));
            std::fs::create_dir_all(&dir).expect("records directory");
            let r = run(
                design,
                &config,
                &gains,
                ticks,
                period,
                records.then_some(&*dir),
            )
            .expect("bench run");
            let _ = std::fs::remove_dir_all(&dir);
            let c = r.compute;
            if design == Design::SingleThread && !records {
                daemon_p99.push(c.p99_us);
            }
            let b = *base.get_or_insert(r);
            println!(
                "| {round} | {name} | {} | {} | {} | {:.1} | {:.2} | {} | {} / {} |",
                c.p50_us,
                c.p99_us,
                c.max_us,
                c.mean_us,
                c.p99_us as f64 / b.compute.p99_us.max(1) as f64,
                r.late_results,
                r.sent,
                r.received
            );
        }
    }
    let worst = daemon_p99.iter().copied().max().unwrap_or(0);
    println!(
        "goal (#15): compute p99 < {GOAL_P99_US} us for 10 robots, the daemon's layout: p99 {daemon_p99:?} us: {}",
        if worst < GOAL_P99_US {
            "met".to_owned()
        } else {
            format!(
                "not met ({:.1}x at worst)",
                worst as f64 / GOAL_P99_US as f64
            )
        }
    );
    let ratio = worst as f64 / floor_p99.max(1) as f64;
    println!(
        "goal (#27): compute p99 within 1.5x of the cold sendto p99 ({floor_p99} us, this run), 10 robots: {ratio:.2}x: {}",
        if ratio <= 1.5 { "met" } else { "not met" }
    );
}

/// Issue #15: compute p99 below this, for 10 robots.
const GOAL_P99_US: u64 = 50;
