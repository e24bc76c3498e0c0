//! `sim` without a terminal (a CI log, a pipe) still reports its progress: plain lines on
//! stderr at the start, every few seconds and at the end, not a bar nobody sees.

use std::path::PathBuf;
use std::process::Command;

#[test]
fn sim_into_a_pipe_reports_progress_in_lines() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("scratchteam-progress-{}", std::process::id()));
    let o = Command::new(env!("CARGO_BIN_EXE_scratchteam"))
        .current_dir(&root)
        .args(["sim", "sitl/scenarios/l_shape_step_z.toml", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("l_shape_step_z (vgassc): "))
        .collect();
    assert_eq!(
        lines.first(),
        Some(&"l_shape_step_z (vgassc): 0/40 s simulated"),
        "{stderr}"
    );
    assert!(
        lines
            .last()
            .unwrap()
            .starts_with("l_shape_step_z (vgassc): 40/40 s simulated (100 %, "),
        "{stderr}"
    );
    std::fs::remove_dir_all(&out).ok();
}
