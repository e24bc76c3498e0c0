//! The controller record (`--controller-csv`): one CSV row per flying tick with the
//! reference, the broadcast error and every hosted robot's internals. The actuator writer
//! (never a robot task) formats the row and hands it to a [`link::RecordFile`]: its own
//! thread writes and flushes it (every 0.5 s, so a killed daemon loses at most that), and a
//! slow or stalled disk drops rows (counted) instead of stalling the tick.
//!
//! Columns (docs/operations.md): `t` (tick time, s), `x_ref y_ref z_ref yaw_ref` (paper
//! frame, m and rad), the error `e_x e_y e_z e_xdot e_ydot e_zdot e_phi e_theta e_psi
//! e_phidot e_thetadot e_psidot` (xi of eq. (error): horizontal components in the heading
//! frame) and `e_zddot e_phiddot e_thetaddot e_psiddot`, then per hosted robot `<id>`:
//! `eta_<id> phi_<id> k_<id> u_f_<id> u_s_<id> u_<id> failed_<id>` (N for the thrusts,
//! failed 0/1 as forced at the actuator).

use std::fmt::Write as _;
use std::io;
use std::path::Path;

use control::RobotStep;
use link::RecordFile;

use crate::robot::Snapshot;

/// Error columns, in the order of `xi` then the accelerations.
pub const ERROR_COLUMNS: [&str; 16] = [
    "e_x",
    "e_y",
    "e_z",
    "e_xdot",
    "e_ydot",
    "e_zdot",
    "e_phi",
    "e_theta",
    "e_psi",
    "e_phidot",
    "e_thetadot",
    "e_psidot",
    "e_zddot",
    "e_phiddot",
    "e_thetaddot",
    "e_psiddot",
];

/// Per-robot column prefixes (`<prefix>_<id>`).
pub const ROBOT_COLUMNS: [&str; 7] = ["eta", "phi", "k", "u_f", "u_s", "u", "failed"];

/// The header line for the hosted robots `ids` (no newline).
pub fn header(ids: &[u32]) -> String {
    let mut h = String::from("t,x_ref,y_ref,z_ref,yaw_ref");
    for c in ERROR_COLUMNS {
        h.push(',');
        h.push_str(c);
    }
    for id in ids {
        for c in ROBOT_COLUMNS {
            h.push_str(&format!(",{c}_{id}"));
        }
    }
    h
}

pub(crate) struct ControllerCsv {
    file: RecordFile,
    /// The row being formatted (kept to reuse its capacity).
    line: String,
    /// Write every `every`-th flying tick (decimation, `--controller-csv-every`).
    every: u32,
    /// Flying ticks seen.
    seen: u64,
}

impl ControllerCsv {
    /// Creates the file and writes the header. An error names the file; a FIFO with no
    /// reader is an error after [`link::record_file::OPEN_TIMEOUT`].
    /// `every`: one row per that many flying ticks (at least 1); `cap`: the file's size
    /// cap in bytes ([`RecordFile::create_capped`]).
    pub fn create(path: &Path, ids: &[u32], every: u32, cap: Option<u64>) -> io::Result<Self> {
        let file = RecordFile::create_capped(path, "controller record", cap)?;
        file.write(format!("{}\n", header(ids)).into_bytes());
        Ok(Self {
            file,
            line: String::with_capacity(1024),
            every: every.max(1),
            seen: 0,
        })
    }

    /// One row for a flying tick (`s.error` set), the first of every `every`; ticks
    /// without an error are skipped.
    /// `steps` are the robots' newest results, in hosted order. Never blocks.
    pub fn row(&mut self, s: &Snapshot, steps: &[Option<RobotStep>]) {
        let Some(e) = s.error.as_ref() else {
            return;
        };
        self.seen += 1;
        if !(self.seen - 1).is_multiple_of(u64::from(self.every)) {
            return;
        }
        let r = s.reference;
        let r = [
            r.map_or(f64::NAN, |r| r.position.x),
            r.map_or(f64::NAN, |r| r.position.y),
            r.map_or(f64::NAN, |r| r.position.z),
            r.map_or(f64::NAN, |r| r.yaw),
        ];
        let o = &mut self.line;
        o.clear();
        // Writing into a String cannot fail.
        let _ = write!(o, "{}", s.tick.time_us as f64 * 1e-6);
        for v in r.iter().chain(e.xi.iter()) {
            let _ = write!(o, ",{v}");
        }
        let _ = write!(
            o,
            ",{},{},{},{}",
            e.zddot_e, e.phiddot_e.x, e.phiddot_e.y, e.phiddot_e.z
        );
        for (k, st) in steps.iter().enumerate() {
            let failed = s.failed & (1 << k) != 0 || st.is_some_and(|st| st.failed);
            let _ = match st {
                Some(st) => write!(
                    o,
                    ",{},{},{},{},{},{}",
                    st.eta, st.phi, st.k, st.u_f, st.u_s, st.u
                ),
                None => write!(o, ",NaN,NaN,NaN,NaN,NaN,NaN"),
            };
            let _ = write!(o, ",{}", u8::from(failed));
        }
        o.push('\n');
        self.file.write(o.as_bytes().to_vec());
    }

    /// A handle on the file (its counters: rows, drops, errors).
    pub fn file(&self) -> RecordFile {
        self.file.clone()
    }

    /// Writes what is queued; says how many rows went where.
    pub fn finish(&mut self) {
        let path = self.file.path().display();
        match self.file.flush() {
            Ok(()) => tracing::info!(
                "controller record: {} rows in {path} (every {} flying ticks; {} dropped, {} beyond the cap, {} errors)",
                self.file.records().saturating_sub(1 + self.file.capped()),
                self.every,
                self.file.dropped(),
                self.file.capped(),
                self.file.errors()
            ),
            Err(e) => tracing::error!("controller record {path}: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::Tick;
    use std::time::{Duration, Instant};

    fn flying(index: u64) -> Snapshot {
        Snapshot {
            tick: Tick {
                index,
                deadline: Instant::now(),
                lateness: Duration::ZERO,
                time_us: index * 5_000,
                fresh: true,
                by_pose: false,
            },
            flying: true,
            error: Some(control::BroadcastError::zero()),
            reference: None,
            failed: 0,
            px4: None,
            built: Instant::now(),
            last: false,
        }
    }

    #[test]
    fn decimation_keeps_every_nth_flying_tick_and_the_cap_whole_rows() {
        let dir = std::env::temp_dir().join(format!("daemon-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("c.csv");
        let mut csv = ControllerCsv::create(&path, &[1], 4, None).unwrap();
        for k in 0..10 {
            csv.row(&flying(k), &[None]);
        }
        csv.finish();
        drop(csv);
        let text = std::fs::read_to_string(&path).unwrap();
        let t: Vec<&str> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap())
            .collect();
        assert_eq!(t, ["0", "0.02", "0.04"], "ticks 0, 4, 8");
        // A cap of the header and about two rows: whole rows only, the rest counted.
        let row = text.lines().nth(1).unwrap().len() as u64 + 1;
        let head = text.lines().next().unwrap().len() as u64 + 1;
        let mut csv = ControllerCsv::create(&path, &[1], 1, Some(head + 2 * row + 5)).unwrap();
        for k in 0..10 {
            csv.row(&flying(k), &[None]);
        }
        csv.finish();
        let capped = csv.file().capped();
        drop(csv);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.ends_with('\n'));
        assert_eq!(text.lines().count() as u64 + capped, 11, "{text}");
        assert!(capped >= 7, "{capped}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn header_names_every_column_once() {
        let h = header(&[3, 7]);
        let cols: Vec<&str> = h.split(',').collect();
        assert_eq!(cols.len(), 5 + 16 + 2 * 7);
        assert_eq!(cols[0], "t");
        assert_eq!(cols[21], "eta_3");
        assert_eq!(cols[34], "failed_7");
        let mut sorted = cols.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), cols.len());
    }
}
