use std::path::PathBuf;

/// Everything that can go wrong reading a time series or drawing a figure.
///
/// Every variant names the file involved; parse errors also name the line
/// (1-based, the header is line 1) and the column.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: file is empty (no header line)")]
    NoHeader { path: PathBuf },
    #[error("{path}: line 1: empty column name at position {position}")]
    EmptyColumnName { path: PathBuf, position: usize },
    #[error("{path}: line 1: column `{column}` appears more than once")]
    DuplicateColumn { path: PathBuf, column: String },
    #[error("{path}: missing required column `{column}`")]
    MissingColumn { path: PathBuf, column: String },
    #[error("{path}: line {line}: expected {expected} fields (as in the header), found {found}")]
    FieldCount {
        path: PathBuf,
        line: usize,
        expected: usize,
        found: usize,
    },
    #[error("{path}: line {line}, column `{column}`: cannot parse `{value}` as a number")]
    BadNumber {
        path: PathBuf,
        line: usize,
        column: String,
        value: String,
    },
    #[error("{path}: no data rows after the header")]
    NoRows { path: PathBuf },
    #[error("{path}: column `{column}` has {found} values but `t` has {expected}")]
    ColumnLength {
        path: PathBuf,
        column: String,
        expected: usize,
        found: usize,
    },
    #[error(
        "{path}: image size {width}x{height} is out of range (each side must be 200..=8000 px)"
    )]
    BadSize {
        path: PathBuf,
        width: u32,
        height: u32,
    },
    #[error("embedded DejaVu font could not be registered with plotters")]
    Font,
    #[error("{path}: drawing failed: {message}")]
    Draw { path: PathBuf, message: String },
    #[error("{path}: PNG encoding failed: {message}")]
    Encode { path: PathBuf, message: String },
}
