//! `runs.csv`: one [`RunRow`] per flight, columns [`RUNS_COLUMNS`], written and
//! read with the csv crate. Numbers are in their shortest round-trip form
//! ([`Num`]), so a row read back and written again is the same bytes: a merge
//! of shards is bit for bit one run.

use std::fs::File;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use quad_control::ControllerKind;
use quad_sim::metric::{self, Metric};
use quad_sim::record::Num;
use quad_sim::sweep::{Draw, FlightIndex};
use quad_sim::{Metrics, Sweep};

use super::{BatchOutputError, MergeError, SUMMARY_METRICS};

/// The columns of runs.csv before the figures: the flight's place and its draw.
const PLACE_COLUMNS: [&str; 13] = [
    "flight",
    "case",
    "draw",
    "controller",
    "wind_speed_mps",
    "wind_azimuth_rad",
    "wind_vertical_mps",
    "wind_onset_s",
    "gust_length_s",
    "turbulence_intensity_mps",
    "turbulence_seed",
    "mass_error_fraction",
    "inertia_error_fraction",
];

/// The figures of runs.csv, after the place: the summarised numbers, then the
/// outcome.
const RUNS_METRICS: [Metric; SUMMARY_METRICS.len() + 3] = {
    let mut metrics = [Metric::Steps; SUMMARY_METRICS.len() + 3];
    let mut i = 0;
    while i < SUMMARY_METRICS.len() {
        metrics[i] = SUMMARY_METRICS[i];
        i += 1;
    }
    metrics[i] = Metric::Diverged;
    metrics[i + 1] = Metric::LostTrack;
    metrics
};

/// The columns of runs.csv: the flight's place, its draw, its figures.
pub const RUNS_COLUMNS: [&str; PLACE_COLUMNS.len() + RUNS_METRICS.len()] = {
    let figures = metric::names(RUNS_METRICS);
    let mut columns = [""; PLACE_COLUMNS.len() + RUNS_METRICS.len()];
    let mut i = 0;
    while i < columns.len() {
        columns[i] = if i < PLACE_COLUMNS.len() {
            PLACE_COLUMNS[i]
        } else {
            figures[i - PLACE_COLUMNS.len()]
        };
        i += 1;
    }
    columns
};

/// One row of runs.csv. The field names and their order are [`RUNS_COLUMNS`] (a
/// test holds them to it); an optional figure that is not defined is an empty
/// field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// Flight number over the sweep.
    pub flight: usize,
    /// Case name.
    pub case: String,
    /// Draw number within the case.
    pub draw: usize,
    /// Who flew it.
    pub controller: ControllerKind,
    wind_speed_mps: Num,
    wind_azimuth_rad: Num,
    wind_vertical_mps: Num,
    wind_onset_s: Num,
    gust_length_s: Num,
    turbulence_intensity_mps: Num,
    turbulence_seed: u64,
    mass_error_fraction: Num,
    inertia_error_fraction: Num,
    rmse_m: Num,
    rmse_before_disturbance_m: Option<Num>,
    rmse_after_disturbance_m: Option<Num>,
    max_error_after_disturbance_m: Option<Num>,
    recovery_time_s: Option<Num>,
    steady_state_error_m: Num,
    max_tilt_rad: Num,
    saturation_fraction: Num,
    /// [`Metrics::diverged`].
    pub diverged: bool,
    /// [`Metrics::lost_track`].
    pub lost_track: bool,
    steps: usize,
}

impl RunRow {
    /// The row of flight `index` of `sweep`, drawn `draw`, which flew `m`.
    pub fn new(sweep: &Sweep, index: &FlightIndex, draw: &Draw, m: &Metrics) -> Self {
        let opt = |v: Option<f64>| v.map(Num);
        Self {
            flight: index.flight,
            case: sweep.cases[index.case].name.clone(),
            draw: index.draw,
            controller: index.controller,
            wind_speed_mps: Num(draw.wind_speed_mps),
            wind_azimuth_rad: Num(draw.wind_azimuth_rad),
            wind_vertical_mps: Num(draw.wind_vertical_mps),
            wind_onset_s: Num(draw.wind_onset_s),
            gust_length_s: Num(draw.gust_length_s),
            turbulence_intensity_mps: Num(draw.turbulence_intensity_mps),
            turbulence_seed: draw.turbulence_seed,
            mass_error_fraction: Num(draw.mass_error_fraction),
            inertia_error_fraction: Num(draw.inertia_error_fraction),
            rmse_m: Num(m.rmse_m),
            rmse_before_disturbance_m: opt(m.rmse_before_disturbance_m),
            rmse_after_disturbance_m: opt(m.rmse_after_disturbance_m),
            max_error_after_disturbance_m: opt(m.max_error_after_disturbance_m),
            recovery_time_s: opt(m.recovery_time_s),
            steady_state_error_m: Num(m.steady_state_error_m),
            max_tilt_rad: Num(m.max_tilt_rad),
            saturation_fraction: Num(m.saturation_fraction),
            diverged: m.diverged,
            lost_track: m.lost_track,
            steps: m.steps,
        }
    }

    /// The figure `metric` as a number (`None` where it is not defined, and for
    /// the flags, the count and the figures runs.csv does not hold).
    pub fn figure(&self, metric: Metric) -> Option<f64> {
        match metric {
            Metric::RmseM => Some(self.rmse_m.0),
            Metric::RmseBeforeDisturbanceM => self.rmse_before_disturbance_m.map(|n| n.0),
            Metric::RmseAfterDisturbanceM => self.rmse_after_disturbance_m.map(|n| n.0),
            Metric::MaxErrorAfterDisturbanceM => self.max_error_after_disturbance_m.map(|n| n.0),
            Metric::RecoveryTimeS => self.recovery_time_s.map(|n| n.0),
            Metric::SteadyStateErrorM => Some(self.steady_state_error_m.0),
            Metric::MaxTiltRad => Some(self.max_tilt_rad.0),
            Metric::SaturationFraction => Some(self.saturation_fraction.0),
            Metric::RotorFloorFraction
            | Metric::RotorCeilingFraction
            | Metric::TiltLimitFraction
            | Metric::ThrustBoostCapFraction
            | Metric::Diverged
            | Metric::LostTrack
            | Metric::Steps => None,
        }
    }
}

/// A runs.csv being written, one row at a time.
pub struct RunsWriter {
    writer: csv::Writer<File>,
    path: PathBuf,
}

impl RunsWriter {
    /// Creates the file at `path` and writes the header.
    pub fn create(path: &Path) -> Result<Self, BatchOutputError> {
        let file = File::create(path).map_err(|error| output_error(path, error))?;
        // The header from RUNS_COLUMNS, not from serde, as for the time series.
        let mut writer = csv::WriterBuilder::new()
            .has_headers(false)
            .terminator(csv::Terminator::Any(b'\n'))
            .from_writer(file);
        writer
            .write_record(RUNS_COLUMNS)
            .map_err(|e| csv_output_error(path, e))?;
        Ok(Self {
            writer,
            path: path.to_owned(),
        })
    }

    /// Appends `row`.
    pub fn write(&mut self, row: &RunRow) -> Result<(), BatchOutputError> {
        self.writer.serialize(row).map_err(|e| csv_output_error(&self.path, e))
    }

    /// Flushes the file.
    pub fn finish(mut self) -> Result<(), BatchOutputError> {
        self.writer.flush().map_err(|error| output_error(&self.path, error))
    }
}

fn output_error(path: &Path, error: std::io::Error) -> BatchOutputError {
    BatchOutputError {
        path: path.to_owned(),
        error,
    }
}

fn csv_output_error(path: &Path, e: csv::Error) -> BatchOutputError {
    output_error(
        path,
        match e.into_kind() {
            csv::ErrorKind::Io(io) => io,
            // A row of numbers, strings and flags has no other failure.
            other => std::io::Error::other(format!("{other:?}")),
        },
    )
}

/// Calls `each` with every row of the runs.csv at `path`, after checking its
/// header; a reason `each` returns is reported with the row's line (1 is the
/// header).
pub fn for_each_run(path: &Path, mut each: impl FnMut(RunRow) -> Result<(), String>) -> Result<(), MergeError> {
    let unreadable = |reason: String| MergeError::Unreadable {
        path: path.to_owned(),
        reason,
    };
    let file = File::open(path).map_err(|e| unreadable(e.to_string()))?;
    let mut reader = csv::ReaderBuilder::new().has_headers(true).from_reader(file);
    let header = reader.headers().map_err(|e| unreadable(csv_reason(&e)))?.clone();
    if header.iter().ne(RUNS_COLUMNS) {
        return Err(unreadable("not a runs.csv of this version (its header differs)".into()));
    }
    let mut record = csv::StringRecord::new();
    while reader
        .read_record(&mut record)
        .map_err(|e| unreadable(csv_reason(&e)))?
    {
        let line = record.position().map_or(0, csv::Position::line);
        let row: RunRow = record.deserialize(Some(&header)).map_err(|e| {
            unreadable(match e.kind() {
                csv::ErrorKind::Deserialize { err, .. } => {
                    let column = err.field().and_then(|i| RUNS_COLUMNS.get(i as usize));
                    match column {
                        Some(name) => format!("line {line}, column `{name}`: {}", err.kind()),
                        None => format!("line {line}: {}", err.kind()),
                    }
                }
                _ => format!("line {line}: {e}"),
            })
        })?;
        each(row).map_err(|reason| unreadable(format!("line {line}: {reason}")))?;
    }
    Ok(())
}

/// A read error of a line as a whole, as `line N: what` (the csv crate's own
/// text adds the byte offset and the record number).
fn csv_reason(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            pos: Some(pos),
            expected_len,
            len,
        } => format!("line {}: {len} fields, expected {expected_len}", pos.line()),
        _ => e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The committed 1,000-flight comparison, read and written again.
    const COMMITTED: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/comparison/paper_monte_carlo/runs.csv"
    );

    #[test]
    fn the_row_fields_are_the_columns() {
        let mut writer = csv::WriterBuilder::new().has_headers(true).from_writer(Vec::new());
        let text = std::fs::read_to_string(COMMITTED).expect("committed runs.csv");
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        let row: RunRow = reader.deserialize().next().expect("a row").expect("parses");
        writer.serialize(&row).expect("serialises");
        let bytes = writer.into_inner().expect("flushed");
        let header = String::from_utf8(bytes).expect("utf-8");
        assert_eq!(header.lines().next(), Some(RUNS_COLUMNS.join(",").as_str()));
    }

    #[test]
    fn a_committed_runs_csv_reads_back_and_writes_the_same_bytes() {
        let text = std::fs::read_to_string(COMMITTED).expect("committed runs.csv");
        let dir = std::env::temp_dir().join(format!("quadsim-runs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let copy = dir.join("runs.csv");
        let mut writer = RunsWriter::create(&copy).expect("create");
        let mut rows = 0usize;
        for_each_run(Path::new(COMMITTED), |row| {
            rows += 1;
            writer.write(&row).map_err(|e| e.to_string())
        })
        .expect("reads");
        writer.finish().expect("finish");
        assert_eq!(rows, text.lines().count() - 1);
        assert!(
            std::fs::read_to_string(&copy).expect("copy") == text,
            "the copy differs"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_bad_cell_or_line_is_named_by_its_line() {
        let dir = std::env::temp_dir().join(format!("quadsim-runs-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let text = std::fs::read_to_string(COMMITTED).expect("committed runs.csv");
        let lines: Vec<&str> = text.lines().take(4).collect();
        let bad = dir.join("runs.csv");
        let check = |body: String, needles: &[&str]| {
            std::fs::write(&bad, body).expect("write");
            let e = for_each_run(&bad, |_| Ok(())).expect_err("refused").to_string();
            for needle in needles {
                assert!(e.contains(needle), "{needle:?} not in {e}");
            }
        };
        let with_cell = |line: &str, column: &str, value: &str| -> String {
            let i = RUNS_COLUMNS.iter().position(|c| *c == column).expect("a column");
            let mut cells: Vec<&str> = line.split(',').collect();
            cells[i] = value;
            cells.join(",")
        };
        check(
            format!("{}\n{}\n{}\n", lines[0], lines[1], with_cell(lines[2], "rmse_m", "x")),
            &["line 3, column `rmse_m`", "float"],
        );
        check(
            format!("{}\n{}\n", lines[0], with_cell(lines[1], "diverged", "maybe")),
            &["line 2, column `diverged`"],
        );
        check(
            format!("{}\n{}\n{},1\n", lines[0], lines[1], lines[2]),
            &["line 3", "25 fields, expected 24"],
        );
        check(format!("flight\n{}\n", lines[1]), &["header differs"]);
        std::fs::write(&bad, format!("{}\n{}\n{}\n", lines[0], lines[1], lines[2])).expect("write");
        let e = for_each_run(&bad, |row| if row.flight == 1 { Err("no".into()) } else { Ok(()) }).expect_err("refused");
        assert!(e.to_string().ends_with("line 3: no"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_number_reads_back_to_the_same_bits() {
        let text = std::fs::read_to_string(COMMITTED).expect("committed runs.csv");
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        let first: RunRow = reader.deserialize().next().expect("a row").expect("parses");
        let values = [0.1, 1.0 / 3.0, 1e-300, 6.02e23, -0.0, 123456.789e-10];
        let dir = std::env::temp_dir().join(format!("quadsim-runs-bits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("runs.csv");
        let mut writer = RunsWriter::create(&path).expect("create");
        for (flight, v) in values.iter().enumerate() {
            let row = RunRow {
                flight,
                rmse_m: Num(*v),
                recovery_time_s: Some(Num(*v)),
                ..first.clone()
            };
            writer.write(&row).expect("write");
        }
        writer.finish().expect("finish");
        let mut back = Vec::new();
        for_each_run(&path, |row| {
            back.push([row.figure(Metric::RmseM), row.figure(Metric::RecoveryTimeS)]);
            Ok(())
        })
        .expect("reads");
        assert_eq!(back.len(), values.len());
        for (figures, v) in back.iter().zip(values) {
            for figure in *figures {
                assert_eq!(figure.map(f64::to_bits), Some(v.to_bits()), "{v}");
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
