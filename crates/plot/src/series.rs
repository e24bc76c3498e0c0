use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::PlotError;

/// Columns every `timeseries.csv` must have: time, payload position and yaw,
/// and their references. `roll`, `pitch` and the per-robot groups are
/// optional.
pub const REQUIRED_COLUMNS: [&str; 9] = [
    "t", "x", "y", "z", "yaw", "x_ref", "y_ref", "z_ref", "yaw_ref",
];

/// A simulator time series: one row per control tick, columns by header name.
///
/// `t` is also available as `column("t")`.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeSeries {
    source: PathBuf,
    header: Vec<String>,
    columns: BTreeMap<String, Vec<f64>>,
}

impl TimeSeries {
    /// Reads a CSV file with a header line of column names and rows of plain
    /// floats (`NaN` and `inf` are accepted; they break lines when drawn).
    pub fn read_csv(path: &Path) -> Result<Self, PlotError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlotError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_csv(&text, path)
    }

    /// Parses CSV text; `source` is only used to name the origin in errors.
    pub fn parse_csv(text: &str, source: &Path) -> Result<Self, PlotError> {
        let path = || source.to_path_buf();
        let mut lines = text.lines().enumerate();
        let header_line = loop {
            match lines.next() {
                Some((_, l)) if l.trim().is_empty() => continue,
                Some((_, l)) => break l,
                None => return Err(PlotError::NoHeader { path: path() }),
            }
        };
        let header: Vec<String> = header_line
            .split(',')
            .map(|s| s.trim().to_string())
            .collect();
        for (position, name) in header.iter().enumerate() {
            if name.is_empty() {
                return Err(PlotError::EmptyColumnName {
                    path: path(),
                    position: position + 1,
                });
            }
            if header[..position].contains(name) {
                return Err(PlotError::DuplicateColumn {
                    path: path(),
                    column: name.clone(),
                });
            }
        }
        for column in REQUIRED_COLUMNS {
            if !header.iter().any(|h| h == column) {
                return Err(PlotError::MissingColumn {
                    path: path(),
                    column: column.to_string(),
                });
            }
        }

        let mut values: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
        for (index, line) in lines {
            if line.trim().is_empty() {
                continue;
            }
            let line_no = index + 1;
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != header.len() {
                return Err(PlotError::FieldCount {
                    path: path(),
                    line: line_no,
                    expected: header.len(),
                    found: fields.len(),
                });
            }
            for ((field, name), column) in fields.iter().zip(&header).zip(values.iter_mut()) {
                let field = field.trim();
                let v: f64 = field.parse().map_err(|_| PlotError::BadNumber {
                    path: path(),
                    line: line_no,
                    column: name.clone(),
                    value: field.to_string(),
                })?;
                column.push(v);
            }
        }
        if values.first().is_none_or(|c| c.is_empty()) {
            return Err(PlotError::NoRows { path: path() });
        }
        let columns = header.iter().cloned().zip(values).collect();
        Ok(Self {
            source: source.to_path_buf(),
            header,
            columns,
        })
    }

    /// Builds a series in memory (e.g. straight from a simulation run).
    /// `columns` must include every name in [`REQUIRED_COLUMNS`] and all
    /// columns must have the same length; `source` names the origin in
    /// errors.
    pub fn from_columns(
        source: &Path,
        columns: Vec<(String, Vec<f64>)>,
    ) -> Result<Self, PlotError> {
        let path = || source.to_path_buf();
        let mut header = Vec::with_capacity(columns.len());
        let mut map = BTreeMap::new();
        for (name, data) in columns {
            if name.is_empty() {
                return Err(PlotError::EmptyColumnName {
                    path: path(),
                    position: header.len() + 1,
                });
            }
            if map.contains_key(&name) {
                return Err(PlotError::DuplicateColumn {
                    path: path(),
                    column: name,
                });
            }
            header.push(name.clone());
            map.insert(name, data);
        }
        for column in REQUIRED_COLUMNS {
            if !map.contains_key(column) {
                return Err(PlotError::MissingColumn {
                    path: path(),
                    column: column.to_string(),
                });
            }
        }
        let n = map["t"].len();
        if n == 0 {
            return Err(PlotError::NoRows { path: path() });
        }
        for name in &header {
            let found = map[name].len();
            if found != n {
                return Err(PlotError::ColumnLength {
                    path: path(),
                    column: name.clone(),
                    expected: n,
                    found,
                });
            }
        }
        Ok(Self {
            source: source.to_path_buf(),
            header,
            columns: map,
        })
    }

    /// This series with one more column `name`, taken from another record `(t, values)`
    /// on this series' time axis by zero-order hold (each row gets the last value at or
    /// before its time; NaN before the other record starts). For a record of another
    /// process, e.g. the daemon's reference beside the plant's true state.
    pub fn with_held_column(
        mut self,
        name: &str,
        t: &[f64],
        values: &[f64],
    ) -> Result<Self, PlotError> {
        if self.columns.contains_key(name) {
            return Err(PlotError::DuplicateColumn {
                path: self.source.clone(),
                column: name.to_string(),
            });
        }
        if t.len() != values.len() {
            return Err(PlotError::ColumnLength {
                path: self.source.clone(),
                column: name.to_string(),
                expected: t.len(),
                found: values.len(),
            });
        }
        let mut k = 0;
        let held = self.columns["t"]
            .iter()
            .map(|&now| {
                while k < t.len() && t[k] <= now {
                    k += 1;
                }
                if k == 0 { f64::NAN } else { values[k - 1] }
            })
            .collect();
        self.header.push(name.to_string());
        self.columns.insert(name.to_string(), held);
        Ok(self)
    }

    /// Where the series came from (the CSV path, or the name given to
    /// [`TimeSeries::from_columns`]).
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// Time stamps in seconds.
    pub fn t(&self) -> &[f64] {
        &self.columns["t"]
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t().len()
    }

    /// Always false: a series has at least one row.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Column names in header order.
    pub fn names(&self) -> &[String] {
        &self.header
    }

    /// A column by header name.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns.get(name).map(Vec::as_slice)
    }

    /// Robot ids of the per-robot group `prefix` (e.g. `"thrust"` finds
    /// `thrust_<id>` columns), in header order.
    pub fn robot_ids(&self, prefix: &str) -> Vec<String> {
        let lead = format!("{prefix}_");
        self.header
            .iter()
            .filter_map(|h| h.strip_prefix(&lead))
            .filter(|id| !id.is_empty())
            .map(str::to_string)
            .collect()
    }
}
