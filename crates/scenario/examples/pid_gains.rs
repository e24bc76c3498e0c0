//! Prints the cascade PID gains a team config's `[pid]` tuning gives, as a Markdown table
//! (docs/results.md states them), both tunings: `cargo run -p scenario --example pid_gains -- config/l_shape.toml`.

use control::PidGains;

fn main() {
    for path in std::env::args().skip(1) {
        let team = match team::Team::load(&path) {
            Ok(loaded) => loaded.team,
            Err(e) => {
                eprint!("{e}");
                std::process::exit(1);
            }
        };
        for (tuning, paper) in [("paper", true), ("vgassc", false)] {
            match control::from_team::pid_bandwidths(&team, paper) {
                Ok(b) => print_gains(
                    &format!("{path}, {tuning} tuning"),
                    &PidGains::from_bandwidths(&b),
                ),
                Err(e) => eprintln!("{path}, {tuning} tuning: {e}"),
            }
        }
    }
}

fn print_gains(title: &str, g: &PidGains) {
    {
        println!("{title}\n");
        println!("| loop | kp | ki [1/s] | kd [s] |\n|---|---|---|---|");
        for (axis, t) in [("x", g.x), ("y", g.y), ("z", g.z)] {
            println!("| {axis} position -> velocity | {:.4} | - | - |", t.pos_kp);
            let v = t.vel;
            println!(
                "| {axis} velocity -> acceleration | {:.4} | {:.4} | {:.4} |",
                v.kp, v.ki, v.kd
            );
        }
        for (axis, r) in [("roll", g.roll), ("pitch", g.pitch), ("yaw", g.yaw)] {
            println!("| {axis} angle -> rate | {:.4} | - | - |", r.att_kp);
            let v = r.rate;
            println!(
                "| {axis} rate -> angular acceleration | {:.4} | {:.4} | {:.4} |",
                v.kp, v.ki, v.kd
            );
        }
        println!();
    }
}
