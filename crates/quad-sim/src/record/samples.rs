//! The CSV time series: one row per [`Sample`], columns [`CSV_COLUMNS`].

use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize, Serializer};

use quad_control::BindingLimits;

use super::{ReadError, WriteError};
use crate::Sample;

/// Columns of the CSV time series, in the order written. Frames: world ENU for
/// positions, velocities and wind; body FLU for rates and moments; Euler angles
/// ZYX (roll, pitch, yaw). `error_*` is reference minus actual position;
/// `saturated` is 1 on steps where a limit cut the command, and the last four
/// columns say which (0 or 1 each: a rotor asked for less than 0 N, more than its
/// maximum, the tilt limit, the thrust boost cap). Tools outside this crate (the
/// Python harness, notebooks) read these names, so a change here is a change of
/// the file format: columns are added at the end, never renamed.
pub const CSV_COLUMNS: [&str; 36] = [
    "t_s",
    "ref_x_m",
    "ref_y_m",
    "ref_z_m",
    "x_m",
    "y_m",
    "z_m",
    "vx_mps",
    "vy_mps",
    "vz_mps",
    "roll_rad",
    "pitch_rad",
    "yaw_rad",
    "p_radps",
    "q_radps",
    "r_radps",
    "thrust_n",
    "moment_x_nm",
    "moment_y_nm",
    "moment_z_nm",
    "rotor1_thrust_n",
    "rotor2_thrust_n",
    "rotor3_thrust_n",
    "rotor4_thrust_n",
    "wind_x_mps",
    "wind_y_mps",
    "wind_z_mps",
    "error_x_m",
    "error_y_m",
    "error_z_m",
    "error_norm_m",
    "saturated",
    "rotor_floor",
    "rotor_ceiling",
    "tilt_limit",
    "thrust_boost_cap",
];

/// The columns a file must have to be read: those of the format before the
/// limit columns were added (files without those read as "no limit bound").
const REQUIRED_COLUMNS: usize = 32;

/// The 0/1 columns, checked after parsing.
const FLAG_COLUMNS: [&str; 5] = [
    "saturated",
    "rotor_floor",
    "rotor_ceiling",
    "tilt_limit",
    "thrust_boost_cap",
];

/// A number as the project's CSV files hold it (the time series here, a batch's
/// `runs.csv`). Written with `Display`, Rust's shortest form that parses back to
/// the same `f64` (the csv crate's own `f64` output, ryu, would also round-trip,
/// but would change every file's bytes: `1` becomes `1.0`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(transparent)]
pub struct Num(pub f64);

impl Serialize for Num {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(&self.0)
    }
}

/// One CSV row. The field names and their order are [`CSV_COLUMNS`] (a test holds
/// them to it): the header is written from that constant, the rows from this.
#[derive(Debug, Serialize, Deserialize)]
struct Row {
    t_s: Num,
    ref_x_m: Num,
    ref_y_m: Num,
    ref_z_m: Num,
    x_m: Num,
    y_m: Num,
    z_m: Num,
    vx_mps: Num,
    vy_mps: Num,
    vz_mps: Num,
    roll_rad: Num,
    pitch_rad: Num,
    yaw_rad: Num,
    p_radps: Num,
    q_radps: Num,
    r_radps: Num,
    thrust_n: Num,
    moment_x_nm: Num,
    moment_y_nm: Num,
    moment_z_nm: Num,
    rotor1_thrust_n: Num,
    rotor2_thrust_n: Num,
    rotor3_thrust_n: Num,
    rotor4_thrust_n: Num,
    wind_x_mps: Num,
    wind_y_mps: Num,
    wind_z_mps: Num,
    error_x_m: Num,
    error_y_m: Num,
    error_z_m: Num,
    error_norm_m: Num,
    /// 0 or 1, checked after parsing (serde's custom errors would lose the column).
    saturated: u8,
    /// 0 or 1, as `saturated`; absent from files written before the column was.
    #[serde(default)]
    rotor_floor: u8,
    /// As `rotor_floor`.
    #[serde(default)]
    rotor_ceiling: u8,
    /// As `rotor_floor`.
    #[serde(default)]
    tilt_limit: u8,
    /// As `rotor_floor`.
    #[serde(default)]
    thrust_boost_cap: u8,
}

impl From<&Sample> for Row {
    fn from(s: &Sample) -> Self {
        let [ref_x_m, ref_y_m, ref_z_m] = s.reference_position_m.map(Num);
        let [x_m, y_m, z_m] = s.position_m.map(Num);
        let [vx_mps, vy_mps, vz_mps] = s.velocity_mps.map(Num);
        let [roll_rad, pitch_rad, yaw_rad] = s.attitude_rad.map(Num);
        let [p_radps, q_radps, r_radps] = s.body_rates_radps.map(Num);
        let [moment_x_nm, moment_y_nm, moment_z_nm] = s.moment_nm.map(Num);
        let [rotor1_thrust_n, rotor2_thrust_n, rotor3_thrust_n, rotor4_thrust_n] = s.rotor_thrusts_n.map(Num);
        let [wind_x_mps, wind_y_mps, wind_z_mps] = s.wind_mps.map(Num);
        let error = |i: usize| Num(s.reference_position_m[i] - s.position_m[i]);
        Self {
            t_s: Num(s.t_s),
            ref_x_m,
            ref_y_m,
            ref_z_m,
            x_m,
            y_m,
            z_m,
            vx_mps,
            vy_mps,
            vz_mps,
            roll_rad,
            pitch_rad,
            yaw_rad,
            p_radps,
            q_radps,
            r_radps,
            thrust_n: Num(s.thrust_n),
            moment_x_nm,
            moment_y_nm,
            moment_z_nm,
            rotor1_thrust_n,
            rotor2_thrust_n,
            rotor3_thrust_n,
            rotor4_thrust_n,
            wind_x_mps,
            wind_y_mps,
            wind_z_mps,
            error_x_m: error(0),
            error_y_m: error(1),
            error_z_m: error(2),
            error_norm_m: Num(s.error_m),
            saturated: u8::from(s.saturated),
            rotor_floor: u8::from(s.limits.rotor_floor),
            rotor_ceiling: u8::from(s.limits.rotor_ceiling),
            tilt_limit: u8::from(s.limits.tilt),
            thrust_boost_cap: u8::from(s.limits.thrust_boost),
        }
    }
}

impl Row {
    /// The sample of this row, or the column and message of a flag cell that is
    /// neither 0 nor 1. The `error_*` columns are reference minus position, so
    /// they are not read back; the Lyapunov values are not in the CSV.
    fn into_sample(self) -> Result<Sample, (&'static str, String)> {
        let r = self;
        let flag = |name: &'static str, value: u8| match value {
            0 => Ok(false),
            1 => Ok(true),
            other => Err((name, format!("expected 0 or 1, found {other}"))),
        };
        let [saturated, rotor_floor, rotor_ceiling, tilt, thrust_boost] = FLAG_COLUMNS;
        let limits = BindingLimits {
            rotor_floor: flag(rotor_floor, r.rotor_floor)?,
            rotor_ceiling: flag(rotor_ceiling, r.rotor_ceiling)?,
            tilt: flag(tilt, r.tilt_limit)?,
            thrust_boost: flag(thrust_boost, r.thrust_boost_cap)?,
        };
        let saturated = flag(saturated, r.saturated)?;
        Ok(Sample {
            t_s: r.t_s.0,
            reference_position_m: [r.ref_x_m.0, r.ref_y_m.0, r.ref_z_m.0],
            position_m: [r.x_m.0, r.y_m.0, r.z_m.0],
            velocity_mps: [r.vx_mps.0, r.vy_mps.0, r.vz_mps.0],
            attitude_rad: [r.roll_rad.0, r.pitch_rad.0, r.yaw_rad.0],
            body_rates_radps: [r.p_radps.0, r.q_radps.0, r.r_radps.0],
            thrust_n: r.thrust_n.0,
            moment_nm: [r.moment_x_nm.0, r.moment_y_nm.0, r.moment_z_nm.0],
            rotor_thrusts_n: [
                r.rotor1_thrust_n.0,
                r.rotor2_thrust_n.0,
                r.rotor3_thrust_n.0,
                r.rotor4_thrust_n.0,
            ],
            wind_mps: [r.wind_x_mps.0, r.wind_y_mps.0, r.wind_z_mps.0],
            error_m: r.error_norm_m.0,
            saturated,
            limits,
            lyapunov: None,
        })
    }
}

/// A CSV time series being written, one [`Sample`] at a time: memory stays at the
/// csv crate's buffer however long the run, so a node can write as it flies.
///
/// Call [`finish`](Self::finish) at the end: it flushes and reports the errors
/// that dropping the sink would swallow.
#[derive(Debug)]
pub struct CsvSink<W: Write> {
    writer: csv::Writer<W>,
    path: Option<PathBuf>,
    rows: u64,
}

impl CsvSink<File> {
    /// Creates (or truncates) the file at `path` and writes the header.
    pub fn create(path: &Path) -> Result<Self, WriteError> {
        let file = File::create(path).map_err(|error| WriteError {
            path: Some(path.to_owned()),
            error,
        })?;
        Self::start(file, Some(path.to_owned()))
    }
}

impl<W: Write> CsvSink<W> {
    /// A sink that writes to `out` (buffered inside: `out` need not be), starting
    /// with the header.
    pub fn new(out: W) -> Result<Self, WriteError> {
        Self::start(out, None)
    }

    fn start(out: W, path: Option<PathBuf>) -> Result<Self, WriteError> {
        // The header comes from CSV_COLUMNS, not from serde, so that a run with no
        // sample still writes it.
        let writer = csv::WriterBuilder::new()
            .has_headers(false)
            .terminator(csv::Terminator::Any(b'\n'))
            .from_writer(out);
        let mut sink = Self { writer, path, rows: 0 };
        let result = sink.writer.write_record(CSV_COLUMNS);
        sink.check(result)?;
        Ok(sink)
    }

    /// Appends one row.
    pub fn write(&mut self, sample: &Sample) -> Result<(), WriteError> {
        let result = self.writer.serialize(Row::from(sample));
        self.check(result)?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far (the header not counted).
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes everything written and returns the underlying writer.
    pub fn finish(self) -> Result<W, WriteError> {
        let path = self.path;
        self.writer.into_inner().map_err(|e| WriteError {
            path,
            error: e.into_error(),
        })
    }

    fn check(&self, result: csv::Result<()>) -> Result<(), WriteError> {
        result.map_err(|e| WriteError {
            path: self.path.clone(),
            error: match e.into_kind() {
                csv::ErrorKind::Io(io) => io,
                // Serialising a struct of numbers has no other failure; kept as an
                // I/O error rather than a panic should csv ever report one.
                other => std::io::Error::other(format!("{other:?}")),
            },
        })
    }
}

/// Writes the whole time series `samples` to `path`.
pub fn write_samples(path: &Path, samples: &[Sample]) -> Result<(), WriteError> {
    let mut sink = CsvSink::create(path)?;
    for s in samples {
        sink.write(s)?;
    }
    sink.finish().map(drop)
}

/// Reads a CSV time series written by [`CsvSink`]. Columns are found by name, so
/// their order does not matter and columns outside [`CSV_COLUMNS`] are ignored;
/// every column of the schema must be there, except the four limit columns
/// (files written before them read as "no limit bound"). The
/// `error_x_m`..`error_z_m` cells are not read (they are reference minus
/// position), and `lyapunov` is `None`.
pub fn read_samples(path: &Path) -> Result<Vec<Sample>, ReadError> {
    let mut samples = Vec::new();
    read_samples_with(path, |s| samples.push(s))?;
    Ok(samples)
}

/// [`read_samples`] one sample at a time, in file order, without keeping them:
/// memory does not grow with the file. Returns the number of samples read.
pub fn read_samples_with(path: &Path, each: impl FnMut(Sample)) -> Result<u64, ReadError> {
    let file = File::open(path).map_err(|error| ReadError::Io {
        path: path.to_owned(),
        error,
    })?;
    read_rows(std::io::BufReader::new(file), path, each)
}

/// [`read_samples`] from any reader; `path` is the name errors give it.
pub fn read_samples_from<R: Read>(input: R, path: &Path) -> Result<Vec<Sample>, ReadError> {
    let mut samples = Vec::new();
    read_rows(input, path, |s| samples.push(s))?;
    Ok(samples)
}

fn read_rows<R: Read>(input: R, path: &Path, mut each: impl FnMut(Sample)) -> Result<u64, ReadError> {
    let mut reader = csv::ReaderBuilder::new().has_headers(true).from_reader(input);
    let header = reader.headers().map_err(|e| csv_error(e, path, None))?.clone();
    if header.is_empty() {
        return Err(ReadError::Empty { path: path.to_owned() });
    }
    let columns: Vec<&'static str> = CSV_COLUMNS[..REQUIRED_COLUMNS]
        .iter()
        .copied()
        .filter(|c| !header.iter().any(|h| h == *c))
        .collect();
    if !columns.is_empty() {
        return Err(ReadError::MissingColumns {
            path: path.to_owned(),
            columns,
        });
    }
    let column_of = |name: &str| header.iter().position(|h| h == name).map_or(0, |i| i as u64 + 1);
    let mut rows = 0;
    for record in reader.records() {
        let record = record.map_err(|e| csv_error(e, path, Some(&header)))?;
        let row: Row = record
            .deserialize(Some(&header))
            .map_err(|e| csv_error(e, path, Some(&header)))?;
        let sample = row.into_sample().map_err(|(name, message)| ReadError::Cell {
            path: path.to_owned(),
            line: record.position().map_or(0, csv::Position::line),
            column: column_of(name),
            name: name.to_owned(),
            message,
        })?;
        each(sample);
        rows += 1;
    }
    Ok(rows)
}

/// A time series of at most `capacity` samples, however many are pushed: every
/// `stride`-th sample is kept, and when the series is full every other kept
/// sample is dropped and the stride doubles. So the samples kept are evenly
/// spaced over the whole run (the first one always among them), and a plot of a
/// long flight costs bounded memory. Until `capacity` samples have been pushed
/// it keeps every one.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundedSeries {
    samples: Vec<Sample>,
    capacity: usize,
    stride: usize,
    pushed: usize,
}

impl BoundedSeries {
    /// An empty series that will hold at most `capacity` samples (at least 2).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(2);
        Self {
            samples: Vec::with_capacity(capacity.min(1 << 16)),
            capacity,
            stride: 1,
            pushed: 0,
        }
    }

    /// Offers one sample (in time order).
    pub fn push(&mut self, sample: Sample) {
        let index = self.pushed;
        self.pushed += 1;
        if !index.is_multiple_of(self.stride) {
            return;
        }
        if self.samples.len() == self.capacity {
            // Keep the even ones: the kept indices become multiples of 2 * stride.
            let mut i = 0;
            self.samples.retain(|_| {
                let keep = i % 2 == 0;
                i += 1;
                keep
            });
            self.stride *= 2;
            if !index.is_multiple_of(self.stride) {
                return;
            }
        }
        self.samples.push(sample);
    }

    /// The samples kept, in time order.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    /// One kept sample for every this many pushed.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Samples pushed so far.
    pub fn pushed(&self) -> usize {
        self.pushed
    }
}

fn csv_error(error: csv::Error, path: &Path, header: Option<&csv::StringRecord>) -> ReadError {
    let line = error.position().map_or(0, csv::Position::line);
    let path = path.to_owned();
    match error.into_kind() {
        csv::ErrorKind::Io(error) => ReadError::Io { path, error },
        csv::ErrorKind::Deserialize { err, .. } => match err.field() {
            Some(index) => ReadError::Cell {
                path,
                line,
                column: index + 1,
                name: header
                    .and_then(|h| h.get(usize::try_from(index).unwrap_or(usize::MAX)))
                    .unwrap_or("?")
                    .to_owned(),
                message: err.kind().to_string(),
            },
            None => ReadError::Line {
                path,
                line,
                message: err.kind().to_string(),
            },
        },
        csv::ErrorKind::UnequalLengths { expected_len, len, .. } => ReadError::Line {
            path,
            line,
            message: format!("{len} fields, the header has {expected_len}"),
        },
        other => ReadError::Line {
            path,
            line,
            message: match other {
                csv::ErrorKind::Utf8 { err, .. } => format!("not UTF-8: {err}"),
                other => format!("{other:?}"),
            },
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The header as other tools read it. Renaming or reordering a column must
    /// change this line on purpose.
    const HEADER: &str = "t_s,ref_x_m,ref_y_m,ref_z_m,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,roll_rad,pitch_rad,yaw_rad,\
p_radps,q_radps,r_radps,thrust_n,moment_x_nm,moment_y_nm,moment_z_nm,rotor1_thrust_n,rotor2_thrust_n,\
rotor3_thrust_n,rotor4_thrust_n,wind_x_mps,wind_y_mps,wind_z_mps,error_x_m,error_y_m,error_z_m,error_norm_m,saturated,\
rotor_floor,rotor_ceiling,tilt_limit,thrust_boost_cap";

    fn sample(k: u32) -> Sample {
        let x = f64::from(k);
        Sample {
            t_s: x * 1e-3,
            reference_position_m: [1.0 + x, 2.0, 3.0],
            position_m: [1.0 + x, 2.0 - 1e-17 * x, 2.5],
            velocity_mps: [0.1 * x, -0.0, 1e300],
            attitude_rad: [std::f64::consts::PI, -1e-300, 5e-324],
            body_rates_radps: [0.0, f64::MIN_POSITIVE, f64::MAX],
            thrust_n: 19.62 / 3.0,
            moment_nm: [0.0; 3],
            rotor_thrusts_n: [4.905, 4.905000000000001, 0.1 + 0.2, 1.0 / 3.0],
            wind_mps: [6.0, 0.0, -0.0],
            error_m: 0.5,
            saturated: k % 2 == 1,
            limits: BindingLimits {
                rotor_floor: k % 3 == 1,
                rotor_ceiling: k % 5 == 1,
                tilt: k % 2 == 1,
                thrust_boost: k % 7 == 1,
            },
            lyapunov: None,
        }
    }

    fn to_bytes(samples: &[Sample]) -> Vec<u8> {
        let mut sink = CsvSink::new(Vec::new()).expect("memory");
        for s in samples {
            sink.write(s).expect("memory");
        }
        assert_eq!(sink.rows(), samples.len() as u64);
        sink.finish().expect("memory")
    }

    fn bits(s: &Sample) -> Vec<u64> {
        s.values().into_iter().map(f64::to_bits).collect()
    }

    fn read(bytes: &[u8]) -> Result<Vec<Sample>, ReadError> {
        read_samples_from(bytes, Path::new("test.csv"))
    }

    #[test]
    fn the_header_is_exactly_the_documented_columns_in_order() {
        assert_eq!(CSV_COLUMNS.join(","), HEADER);
        let text = String::from_utf8(to_bytes(&[])).expect("utf8");
        assert_eq!(text, format!("{HEADER}\n"), "a run with no sample still has the header");
    }

    #[test]
    fn the_row_struct_has_the_columns_in_the_order_of_the_header() {
        // Serialised with serde's own header: the field names and order of `Row`.
        let mut writer = csv::Writer::from_writer(Vec::new());
        writer.serialize(Row::from(&sample(0))).expect("memory");
        let text = String::from_utf8(writer.into_inner().expect("memory")).expect("utf8");
        assert_eq!(text.lines().next(), Some(HEADER));
    }

    #[test]
    fn samples_read_back_bit_for_bit() {
        let mut samples: Vec<Sample> = (0..50).map(sample).collect();
        samples[3].position_m = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        samples[4].error_m = f64::NAN;
        let back = read(&to_bytes(&samples)).expect("reads");
        assert_eq!(back.len(), samples.len());
        for (a, b) in samples.iter().zip(&back) {
            assert_eq!(bits(a), bits(b), "{a:?}\n{b:?}");
            assert_eq!(a.saturated, b.saturated);
            assert_eq!(a.limits, b.limits);
            assert_eq!(b.lyapunov, None);
        }
        assert!(back[3].position_m[0].is_nan() && back[4].error_m.is_nan());
    }

    #[test]
    fn the_bytes_are_those_of_the_format_before_the_csv_crate() {
        // The format as the hand-written writer produced it: each value's `Display`,
        // joined by commas, `\n` after each line.
        let samples: Vec<Sample> = (0..5).map(sample).collect();
        let mut expected = format!("{HEADER}\n");
        for s in &samples {
            // `values` ends in the error norm; the per-axis errors stand before it.
            let values = s.values();
            let (measured, error_norm) = values.split_at(values.len() - 1);
            let mut row: Vec<String> = measured.iter().map(f64::to_string).collect();
            row.extend((0..3).map(|i| (s.reference_position_m[i] - s.position_m[i]).to_string()));
            row.extend(error_norm.iter().map(f64::to_string));
            row.push(u8::from(s.saturated).to_string());
            // The limit columns, added at the end.
            for flag in [
                s.limits.rotor_floor,
                s.limits.rotor_ceiling,
                s.limits.tilt,
                s.limits.thrust_boost,
            ] {
                row.push(u8::from(flag).to_string());
            }
            expected.push_str(&row.join(","));
            expected.push('\n');
        }
        assert_eq!(String::from_utf8(to_bytes(&samples)).expect("utf8"), expected);
    }

    #[test]
    fn columns_are_found_by_name() {
        let text = String::from_utf8(to_bytes(&[sample(1)])).expect("utf8");
        // Swap the first two columns and append one the schema does not have.
        let swapped: String = text
            .lines()
            .map(|l| {
                let mut cells: Vec<&str> = l.split(',').collect();
                cells.swap(0, 1);
                format!("{},extra\n", cells.join(","))
            })
            .collect();
        let back = read(swapped.as_bytes()).expect("reads");
        assert_eq!(bits(&back[0]), bits(&sample(1)));
    }

    #[test]
    fn a_missing_column_is_named() {
        let text = HEADER.replace(",thrust_n", ",thrust") + "\n";
        let err = read(text.as_bytes()).expect_err("no thrust_n");
        assert!(matches!(&err, ReadError::MissingColumns { columns, .. } if columns == &["thrust_n"]));
        assert_eq!(err.to_string(), "test.csv: line 1: no column `thrust_n`");
        assert!(matches!(read(b""), Err(ReadError::Empty { .. })));
    }

    /// Replaces cells of line 3 of `lines` (`(index, text)`), keeping the change,
    /// and reads the file back: the error, which `why` expects.
    fn refused_with_line_3(lines: &mut [String], changes: &[(usize, &str)], why: &str) -> ReadError {
        let mut cells: Vec<&str> = lines[2].split(',').collect();
        for &(index, text) in changes {
            cells[index] = text;
        }
        lines[2] = cells.join(",");
        read(lines.join("\n").as_bytes()).expect_err(why)
    }

    #[test]
    fn a_bad_cell_names_line_and_column() {
        let text = String::from_utf8(to_bytes(&[sample(0), sample(1), sample(2)])).expect("utf8");
        let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
        let err = refused_with_line_3(&mut lines, &[(16, "fast")], "not a number");
        assert!(
            matches!(&err, ReadError::Cell { line: 3, column: 17, name, .. } if name == "thrust_n"),
            "{err:?}"
        );
        assert!(
            err.to_string().starts_with("test.csv: line 3, column 17 `thrust_n`: "),
            "{err}"
        );

        let err = refused_with_line_3(&mut lines, &[(16, "1"), (31, "2")], "not a flag");
        assert!(
            err.to_string()
                .contains("column 32 `saturated`: expected 0 or 1, found 2"),
            "{err}"
        );

        lines[3].push_str(",1");
        let err = refused_with_line_3(&mut lines, &[(31, "1"), (34, "x")], "not a number");
        assert!(err.to_string().contains("column 35 `tilt_limit`"), "{err}");
        let err = refused_with_line_3(&mut lines, &[(34, "3")], "not a flag");
        assert!(
            err.to_string()
                .contains("column 35 `tilt_limit`: expected 0 or 1, found 3"),
            "{err}"
        );

        lines[2] = text.lines().nth(2).expect("line 3").to_owned();
        let err = read(lines.join("\n").as_bytes()).expect_err("a field too many");
        assert_eq!(err.to_string(), "test.csv: line 4: 37 fields, the header has 36");
    }

    #[test]
    fn a_file_of_the_format_before_the_limit_columns_reads_as_no_limit_bound() {
        let text = String::from_utf8(to_bytes(&[sample(1), sample(2)])).expect("utf8");
        let old: String = text
            .lines()
            .map(|l| format!("{}\n", l.split(',').take(32).collect::<Vec<_>>().join(",")))
            .collect();
        let back = read(old.as_bytes()).expect("reads");
        assert!(back[0].saturated && back[0].limits == BindingLimits::default());
        assert_eq!(bits(&back[1]), bits(&sample(2)));
    }

    #[test]
    fn a_bounded_series_keeps_evenly_spaced_samples_of_the_whole_run() {
        let mut series = BoundedSeries::new(10);
        for k in 0..9 {
            series.push(sample(k));
        }
        assert_eq!(series.samples().len(), 9, "below capacity every sample is kept");
        for k in 9..1000 {
            series.push(sample(k));
        }
        let times: Vec<f64> = series.samples().iter().map(|s| s.t_s).collect();
        assert!(times.len() <= 10 && times.len() >= 5, "{times:?}");
        assert_eq!(series.stride(), 128);
        // Every kept sample is a multiple of the stride, in order, from the first.
        let expected: Vec<f64> = (0..1000).step_by(128).map(|k| f64::from(k) * 1e-3).collect();
        assert_eq!(times, expected);
        assert_eq!(series.pushed(), 1000);
    }

    #[test]
    fn a_missing_file_is_an_io_error_naming_it() {
        let err = read_samples(Path::new("/nonexistent/dir/pid.csv")).expect_err("no file");
        assert!(matches!(err, ReadError::Io { .. }));
        assert!(
            err.to_string().starts_with("cannot read /nonexistent/dir/pid.csv: "),
            "{err}"
        );
    }

    #[test]
    fn a_write_error_is_reported_with_the_path() {
        let err = CsvSink::create(Path::new("/nonexistent/dir/pid.csv")).expect_err("no dir");
        assert!(
            err.to_string().starts_with("cannot write /nonexistent/dir/pid.csv: "),
            "{err}"
        );

        /// Accepts the header, then fails.
        #[derive(Debug)]
        struct Full(usize);
        impl Write for Full {
            fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
                if self.0 < buf.len() {
                    return Err(std::io::Error::new(std::io::ErrorKind::StorageFull, "disk full"));
                }
                self.0 -= buf.len();
                Ok(buf.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let mut sink = CsvSink::new(Full(HEADER.len() + 1)).expect("buffered");
        // The csv writer buffers; the error shows up at the latest at `finish`.
        let result = (0..1000).try_for_each(|k| sink.write(&sample(k)));
        let err = match result {
            Err(e) => e,
            Ok(()) => sink.finish().expect_err("disk full"),
        };
        assert_eq!(err.error.kind(), std::io::ErrorKind::StorageFull);
        assert!(err.to_string().contains("the CSV stream"), "{err}");
    }
}
