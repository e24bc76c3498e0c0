//! The controller record (`--controller-csv`): one CSV row per flying tick with the
//! reference, the broadcast error and every hosted robot's internals. Written by the
//! actuator writer (never by a robot task) through a buffer flushed once a second, so a
//! killed daemon loses at most the last second.
//!
//! Columns (docs/operations.md): `t` (tick time, s), `x_ref y_ref z_ref yaw_ref` (paper
//! frame, m and rad), the error `e_x e_y e_z e_xdot e_ydot e_zdot e_phi e_theta e_psi
//! e_phidot e_thetadot e_psidot` (xi of eq. (error): horizontal components in the heading
//! frame) and `e_zddot e_phiddot e_thetaddot e_psiddot`, then per hosted robot `<id>`:
//! `eta_<id> phi_<id> k_<id> u_f_<id> u_s_<id> u_<id> failed_<id>` (N for the thrusts,
//! failed 0/1 as forced at the actuator).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use control::RobotStep;

use crate::robot::Snapshot;

/// Flush interval of the record.
pub(crate) const FLUSH_INTERVAL: Duration = Duration::from_secs(1);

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
    out: BufWriter<File>,
    path: PathBuf,
    last_flush: Instant,
    rows: u64,
    failed: bool,
}

impl ControllerCsv {
    pub fn create(path: &Path, ids: &[u32]) -> io::Result<Self> {
        let file = File::create(path)
            .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        let mut out = BufWriter::with_capacity(64 * 1024, file);
        writeln!(out, "{}", header(ids))?;
        out.flush()?;
        Ok(Self {
            out,
            path: path.to_path_buf(),
            last_flush: Instant::now(),
            rows: 0,
            failed: false,
        })
    }

    /// One row for a flying tick (`s.error` set); ticks without an error are skipped.
    /// `steps` are the robots' newest results, in hosted order.
    pub fn row(&mut self, s: &Snapshot, steps: &[Option<RobotStep>]) {
        if self.failed {
            return;
        }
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
        let res = (|| -> io::Result<()> {
            let o = &mut self.out;
            write!(o, "{}", s.tick.time_us as f64 * 1e-6)?;
            for v in r {
                write!(o, ",{v}")?;
            }
            for v in e.xi.iter() {
                write!(o, ",{v}")?;
            }
            write!(
                o,
                ",{},{},{},{}",
                e.zddot_e, e.phiddot_e.x, e.phiddot_e.y, e.phiddot_e.z
            )?;
            for (k, st) in steps.iter().enumerate() {
                let failed = s.failed & (1 << k) != 0 || st.is_some_and(|st| st.failed);
                match st {
                    Some(st) => write!(
                        o,
                        ",{},{},{},{},{},{}",
                        st.eta, st.phi, st.k, st.u_f, st.u_s, st.u
                    )?,
                    None => write!(o, ",NaN,NaN,NaN,NaN,NaN,NaN")?,
                }
                write!(o, ",{}", u8::from(failed))?;
            }
            writeln!(o)
        })();
        match res {
            Ok(()) => self.rows += 1,
            Err(e) => self.fail(e),
        }
    }

    /// Flush if the last flush is [`FLUSH_INTERVAL`] old (call every tick).
    pub fn flush_due(&mut self, now: Instant) {
        if !self.failed && now.duration_since(self.last_flush) >= FLUSH_INTERVAL {
            self.last_flush = now;
            if let Err(e) = self.out.flush() {
                self.fail(e);
            }
        }
    }

    pub fn finish(&mut self) {
        if self.failed {
            return;
        }
        match self.out.flush() {
            Ok(()) => tracing::info!(
                "controller record: {} rows in {}",
                self.rows,
                self.path.display()
            ),
            Err(e) => self.fail(e),
        }
    }

    fn fail(&mut self, e: io::Error) {
        self.failed = true;
        tracing::error!(
            "controller record {}: {e}; no more rows are written",
            self.path.display()
        );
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
