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
}

impl ControllerCsv {
    /// Creates the file and writes the header. An error names the file; a FIFO with no
    /// reader is an error after [`link::record_file::OPEN_TIMEOUT`].
    pub fn create(path: &Path, ids: &[u32]) -> io::Result<Self> {
        let file = RecordFile::create(path, "controller record")?;
        file.write(format!("{}\n", header(ids)).into_bytes());
        Ok(Self {
            file,
            line: String::with_capacity(1024),
        })
    }

    /// One row for a flying tick (`s.error` set); ticks without an error are skipped.
    /// `steps` are the robots' newest results, in hosted order. Never blocks.
    pub fn row(&mut self, s: &Snapshot, steps: &[Option<RobotStep>]) {
        let Some(e) = s.error.as_ref() else {
            return;
        };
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
                "controller record: {} rows in {path} ({} dropped, {} errors)",
                self.file.records().saturating_sub(1),
                self.file.dropped(),
                self.file.errors()
            ),
            Err(e) => tracing::error!("controller record {path}: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
