//! What a flight leaves on disk, for every tool of the project to share: the CSV
//! time series of [`Sample`](crate::Sample)s ([`CsvSink`], [`read_samples`]) and
//! `metrics.json` ([`MetricsFile`]). `quadsim`, the ROS 2 plant node and the
//! report tools all write and read these files through this module only, so the
//! format has one definition.
//!
//! Writing and reading never change a number: the CSV holds each value in Rust's
//! shortest round-trip form, so a value read back is the value written, bit for
//! bit (a NaN reads back as the canonical NaN). `metrics.json` writes non-finite
//! numbers as `null`, which reads back as NaN (or `None` for the optional figures).
//!
//! Every file is put in place whole or not at all ([`atomic`]).

pub mod atomic;
mod metrics_file;
mod samples;

use std::path::{Path, PathBuf};

pub use metrics_file::{read_metrics, write_metrics, ControllerMetrics, MetricsFile, METRICS_JSON_KEYS};
pub use samples::{
    read_samples, read_samples_from, read_samples_with, write_samples, BoundedSeries, CsvSink, Num, CSV_COLUMNS,
};

/// A record file (or stream) could not be written.
///
/// The errors of this module carry their cause in the message and not also as
/// `source()`, so that a chain printed with anyhow's `{:#}` says it once.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {error}", describe(.path.as_deref()))]
pub struct WriteError {
    /// The file, when the writer was made for one.
    pub path: Option<PathBuf>,
    /// The OS error.
    pub error: std::io::Error,
}

fn describe(path: Option<&Path>) -> String {
    path.map_or_else(|| "the CSV stream".to_owned(), |p| p.display().to_string())
}

/// A record file could not be read, or is not in the format this module writes.
/// Every variant names the file; those about one place in it name the line (1 is
/// the header) and, where one cell is at fault, its column.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("cannot read {}: {error}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        error: std::io::Error,
    },
    /// The CSV file has no header line.
    #[error("{}: empty file, expected the header line `{}`", .path.display(), CSV_COLUMNS.join(","))]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// Columns of the schema are not in the CSV header.
    #[error("{}: line 1: no column {}", .path.display(), quoted(.columns))]
    MissingColumns {
        /// The file.
        path: PathBuf,
        /// The columns of [`CSV_COLUMNS`] that the header lacks, in schema order.
        columns: Vec<&'static str>,
    },
    /// One cell does not hold a value of its column.
    #[error("{}: line {line}, column {column} `{name}`: {message}", .path.display())]
    Cell {
        /// The file.
        path: PathBuf,
        /// Line number, from 1 (the header).
        line: u64,
        /// Column number, from 1.
        column: u64,
        /// The column's name in the header.
        name: String,
        /// What is wrong with the value.
        message: String,
    },
    /// A CSV line as a whole is wrong (the number of fields, the encoding).
    #[error("{}: line {line}: {message}", .path.display())]
    Line {
        /// The file.
        path: PathBuf,
        /// Line number, from 1 (the header).
        line: u64,
        /// What is wrong.
        message: String,
    },
    /// `metrics.json` does not parse or lacks a key (serde_json names the line and column).
    #[error("{}: {error}", .path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's error, with its line and column.
        error: serde_json::Error,
    },
}

fn quoted(columns: &[&str]) -> String {
    columns.iter().map(|c| format!("`{c}`")).collect::<Vec<_>>().join(", ")
}
