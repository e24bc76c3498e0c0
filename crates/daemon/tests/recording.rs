//! Recording never stops a flight (docs/security.md, docs/operations.md): a `--tlog` on a
//! FIFO whose reader stalls does not freeze the links (issue item 8), and a FIFO with no
//! reader, as `--tlog` or as `--controller-csv`, is a start-up error naming it rather than a
//! silent hang (item 10).

#![cfg(unix)]

mod common;

use std::path::PathBuf;
use std::time::Duration;

use common::*;
use link::MotorOutput;

fn fifo(tag: &str) -> PathBuf {
    fifo_named(tag, "flight.tlog")
}

fn fifo_named(tag: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("daemon-fifo-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    let _ = std::fs::remove_file(&path);
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&path)
            .status()
            .unwrap()
            .success()
    );
    path
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tlog_fifo_without_a_reader_is_a_start_up_error() {
    let path = fifo("noreader");
    let mut opts = options(free_ports(), MotorOutput::HilActuatorControls, None);
    opts.tlog = Some(path.clone());
    let e = start(opts).outcome().await.unwrap_err();
    assert!(format!("{e:#}").contains("flight.tlog"), "{e:#}");
    // Release the writer thread blocked in open.
    drop(std::fs::File::open(&path));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_controller_csv_fifo_without_a_reader_is_a_start_up_error() {
    let path = fifo_named("csv-noreader", "controller.csv");
    let mut opts = options(free_ports(), MotorOutput::HilActuatorControls, None);
    opts.controller_csv = Some(path.clone());
    let e = start(opts).outcome().await.unwrap_err();
    assert!(format!("{e:#}").contains("controller.csv"), "{e:#}");
    drop(std::fs::File::open(&path));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_tlog_reader_does_not_freeze_the_links() {
    let path = fifo("stall");
    let reader_path = path.clone();
    // Opens the pipe, then never reads from it.
    let reader = std::thread::spawn(move || std::fs::File::open(reader_path).unwrap());
    // Fill the pipe (64 KiB on Linux) first, so the daemon's first write blocks.
    {
        use std::io::Write;
        let mut filler = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        filler.write_all(&vec![0u8; 65_536]).unwrap();
    }
    let _held = reader.join().unwrap();
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let mut opts = options(ports, output, None);
    opts.tlog = Some(path);
    let daemon = start(opts);
    let vehicle = vehicle(ports[0], ports[2], output, 0).await;
    // Flying, so that the motor stream runs (an idle daemon sends PX4 none).
    let mut gcs = Gcs::connect(ports[1]).await;
    gcs.arm().await;
    // The writer's first flush (after 0.5 s) blocks on the full pipe.
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let before = vehicle.seen().motors.len();
    tokio::time::sleep(Duration::from_secs(1)).await;
    let during = vehicle.seen().motors.len() - before;
    assert!(
        during >= 20,
        "{during} motor messages in 1 s with the tlog stalled"
    );
    let report = daemon.stop().await;
    assert_eq!(report.tlog_errors, 0, "{report:?}");
}
