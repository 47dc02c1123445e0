//! What a run writes besides the figures: `metrics.json`, one CSV time series per
//! controller, and the summary tables (plain text for stdout, Markdown for docs).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};

use quad_control::ControllerKind;
use quad_sim::{Metrics, Sample, SimResult};

use crate::OutputError;

/// One controller's run as the CLI made it.
#[derive(Debug, Clone)]
pub struct ControllerRun {
    /// Which controller flew.
    pub kind: ControllerKind,
    /// What `quad_sim::simulate` returned.
    pub result: SimResult,
    /// Wall-clock time of the `simulate` call, s (measured by the caller: the core
    /// library reads no clock).
    pub wall_time_s: f64,
}

/// One controller's entry in `metrics.json`: the core's [`Metrics`] (its keys, in
/// its order) followed by `wall_time_s`. Non-finite numbers (e.g. an RMSE with no
/// sample after the transient) are written as `null`, as are the `Option`s that
/// are `None`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ControllerMetrics {
    /// The tracking figures, as the core computed them.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Wall time of the `simulate` call, s.
    pub wall_time_s: f64,
}

/// The keys of one controller's entry in `metrics.json`, in the order written: the
/// contract the README documents, which the tests hold the serialised
/// [`ControllerMetrics`] to (a field added to [`Metrics`] must be added here, and
/// to the README, on purpose).
pub const METRICS_JSON_KEYS: [&str; 11] = [
    "rmse_m",
    "rmse_before_disturbance_m",
    "rmse_after_disturbance_m",
    "max_error_after_disturbance_m",
    "recovery_time_s",
    "steady_state_error_m",
    "max_tilt_rad",
    "saturation_fraction",
    "diverged",
    "steps",
    "wall_time_s",
];

impl ControllerMetrics {
    /// The core's metrics plus the wall time measured around the call.
    pub fn new(m: &Metrics, wall_time_s: f64) -> Self {
        Self {
            metrics: *m,
            wall_time_s,
        }
    }
}

impl std::ops::Deref for ControllerMetrics {
    type Target = Metrics;
    fn deref(&self) -> &Metrics {
        &self.metrics
    }
}

impl From<&ControllerRun> for ControllerMetrics {
    fn from(run: &ControllerRun) -> Self {
        Self::new(&run.result.metrics, run.wall_time_s)
    }
}

/// The whole of `metrics.json`: `{"scenario": "...", "controllers": {"<name>": {...}}}`,
/// the controllers in the order they were run.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsFile {
    /// Scenario name.
    pub scenario: String,
    /// Controller name and its metrics.
    pub controllers: Vec<(ControllerKind, ControllerMetrics)>,
}

impl MetricsFile {
    /// From the runs of one scenario.
    pub fn new(scenario: &str, runs: &[ControllerRun]) -> Self {
        Self {
            scenario: scenario.to_owned(),
            controllers: runs.iter().map(|r| (r.kind, ControllerMetrics::from(r))).collect(),
        }
    }

    /// Pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        // Serialising plain numbers, bools and strings into a String cannot fail.
        let mut text = serde_json::to_string_pretty(self).unwrap_or_default();
        text.push('\n');
        text
    }
}

struct Controllers<'a>(&'a [(ControllerKind, ControllerMetrics)]);

impl Serialize for Controllers<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (kind, metrics) in self.0 {
            map.serialize_entry(kind.as_str(), metrics)?;
        }
        map.end()
    }
}

impl Serialize for MetricsFile {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(2))?;
        map.serialize_entry("scenario", &self.scenario)?;
        map.serialize_entry("controllers", &Controllers(&self.controllers))?;
        map.end()
    }
}

/// Writes `text` to `path`.
pub fn write_text(path: &Path, text: &str) -> Result<(), OutputError> {
    std::fs::write(path, text).map_err(|source| OutputError::Io {
        path: path.to_owned(),
        source,
    })
}

/// Columns of the CSV time series. Frames: world ENU for positions, velocities and
/// wind; body FLU for rates and moments; Euler angles ZYX (roll, pitch, yaw).
/// `error_*` is reference minus actual position; `saturated` is 1 on steps where
/// the allocation had to change the command to fit the rotor limits.
pub const CSV_COLUMNS: [&str; 32] = [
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
];

/// Writes one CSV row per sample (numbers in Rust's shortest round-trip form).
pub fn write_csv_to<W: Write>(mut out: W, samples: &[Sample]) -> std::io::Result<()> {
    writeln!(out, "{}", CSV_COLUMNS.join(","))?;
    for s in samples {
        let mut row: Vec<String> = Vec::with_capacity(CSV_COLUMNS.len());
        row.push(s.t_s.to_string());
        row.extend(s.reference_position_m.iter().map(f64::to_string));
        row.extend(s.position_m.iter().map(f64::to_string));
        row.extend(s.velocity_mps.iter().map(f64::to_string));
        row.extend(s.attitude_rad.iter().map(f64::to_string));
        row.extend(s.body_rates_radps.iter().map(f64::to_string));
        row.push(s.thrust_n.to_string());
        row.extend(s.moment_nm.iter().map(f64::to_string));
        row.extend(s.rotor_thrusts_n.iter().map(f64::to_string));
        row.extend(s.wind_mps.iter().map(f64::to_string));
        row.extend((0..3).map(|i| (s.reference_position_m[i] - s.position_m[i]).to_string()));
        row.push(s.error_m.to_string());
        row.push(u8::from(s.saturated).to_string());
        writeln!(out, "{}", row.join(","))?;
    }
    out.flush()
}

/// Writes the CSV time series of one run to `path`.
pub fn write_csv(path: &Path, samples: &[Sample]) -> Result<(), OutputError> {
    let io_err = |source| OutputError::Io {
        path: path.to_owned(),
        source,
    };
    let file = File::create(path).map_err(io_err)?;
    write_csv_to(BufWriter::new(file), samples).map_err(io_err)
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.decimals$}"),
        Some(_) => "NaN".to_owned(),
        None => "-".to_owned(),
    }
}

/// The stdout summary: one row per controller (`-` where a figure does not apply,
/// `never` for a recovery that did not happen).
pub fn summary_table(runs: &[ControllerRun]) -> String {
    let mut out = format!(
        "{:<22} {:>8} {:>9} {:>9} {:>12} {:>11} {:>9} {:>13} {:>10} {:>9} {:>8} {:>8}\n",
        "controller",
        "rmse_m",
        "before_m",
        "after_m",
        "max_after_m",
        "recovery_s",
        "steady_m",
        "max_tilt_deg",
        "saturated",
        "diverged",
        "steps",
        "wall_ms"
    );
    for run in runs {
        let m = ControllerMetrics::from(run);
        let recovery = match (m.recovery_time_s, m.rmse_after_disturbance_m) {
            (Some(t), _) => format!("{t:.3}"),
            (None, Some(_)) => "never".to_owned(),
            (None, None) => "-".to_owned(),
        };
        out.push_str(&format!(
            "{:<22} {:>8} {:>9} {:>9} {:>12} {:>11} {:>9} {:>13.2} {:>9.1}% {:>9} {:>8} {:>8.1}\n",
            run.kind.as_str(),
            opt(Some(m.rmse_m), 4),
            opt(m.rmse_before_disturbance_m, 4),
            opt(m.rmse_after_disturbance_m, 4),
            opt(m.max_error_after_disturbance_m, 4),
            recovery,
            opt(Some(m.steady_state_error_m), 4),
            m.max_tilt_rad.to_degrees(),
            100.0 * m.saturation_fraction,
            if m.diverged { "yes" } else { "no" },
            m.steps,
            1e3 * m.wall_time_s,
        ));
    }
    out
}

/// The metrics as a Markdown table, one column per controller and one row per
/// `metrics.json` key (the doc pages embed it).
pub fn markdown_table(runs: &[ControllerRun]) -> String {
    let metrics: Vec<ControllerMetrics> = runs.iter().map(ControllerMetrics::from).collect();
    let mut out = String::from("| metric |");
    for run in runs {
        out.push_str(&format!(" `{}` |", run.kind));
    }
    out.push_str("\n|---|");
    out.push_str(&"---:|".repeat(runs.len()));
    out.push('\n');
    type Row = (&'static str, fn(&ControllerMetrics) -> String);
    let rows: [Row; 11] = [
        ("`rmse_m`", |m| opt(Some(m.rmse_m), 4)),
        ("`rmse_before_disturbance_m`", |m| opt(m.rmse_before_disturbance_m, 4)),
        ("`rmse_after_disturbance_m`", |m| opt(m.rmse_after_disturbance_m, 4)),
        ("`max_error_after_disturbance_m`", |m| {
            opt(m.max_error_after_disturbance_m, 4)
        }),
        ("`recovery_time_s`", |m| match m.recovery_time_s {
            Some(t) => format!("{t:.3}"),
            None => "never (null)".to_owned(),
        }),
        ("`steady_state_error_m`", |m| opt(Some(m.steady_state_error_m), 4)),
        ("`max_tilt_rad`", |m| {
            format!("{:.4} ({:.1} deg)", m.max_tilt_rad, m.max_tilt_rad.to_degrees())
        }),
        ("`saturation_fraction`", |m| format!("{:.4}", m.saturation_fraction)),
        ("`diverged`", |m| m.diverged.to_string()),
        ("`steps`", |m| m.steps.to_string()),
        ("`wall_time_s`", |m| format!("{:.3}", m.wall_time_s)),
    ];
    for (name, cell) in rows {
        out.push_str(&format!("| {name} |"));
        for m in &metrics {
            out.push_str(&format!(" {} |", cell(m)));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics() -> Metrics {
        Metrics {
            rmse_m: 0.5,
            rmse_before_disturbance_m: Some(0.1),
            rmse_after_disturbance_m: None,
            max_error_after_disturbance_m: None,
            recovery_time_s: None,
            steady_state_error_m: f64::NAN,
            max_tilt_rad: 0.2,
            saturation_fraction: 0.0,
            diverged: false,
            steps: 10,
        }
    }

    #[test]
    fn metrics_json_has_exactly_the_documented_keys_and_nulls_for_missing_values() {
        let file = MetricsFile {
            scenario: "s".into(),
            controllers: vec![(ControllerKind::Pid, ControllerMetrics::new(&metrics(), 0.01))],
        };
        let value: serde_json::Value = serde_json::from_str(&file.to_json()).expect("valid JSON");
        let pid = &value["controllers"]["pid"];
        let keys: Vec<&str> = pid.as_object().expect("object").keys().map(String::as_str).collect();
        let mut expected = METRICS_JSON_KEYS.to_vec();
        expected.sort_unstable();
        assert_eq!(keys, expected);
        assert!(pid["recovery_time_s"].is_null());
        assert!(pid["steady_state_error_m"].is_null(), "NaN is written as null");
        assert_eq!(value["scenario"], "s");
    }

    #[test]
    fn csv_header_and_rows_have_the_same_number_of_fields() {
        let sample = Sample {
            t_s: 0.0,
            reference_position_m: [1.0, 2.0, 3.0],
            position_m: [1.0, 2.0, 2.5],
            velocity_mps: [0.0; 3],
            attitude_rad: [0.0; 3],
            body_rates_radps: [0.0; 3],
            thrust_n: 19.62,
            moment_nm: [0.0; 3],
            rotor_thrusts_n: [4.905; 4],
            wind_mps: [0.0; 3],
            error_m: 0.5,
            saturated: false,
            lyapunov: None,
        };
        let mut buf = Vec::new();
        write_csv_to(&mut buf, &[sample]).expect("write to memory");
        let text = String::from_utf8(buf).expect("utf8");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0].split(',').count(), CSV_COLUMNS.len());
        assert_eq!(lines[1].split(',').count(), CSV_COLUMNS.len());
        assert!(lines[1].ends_with(",0.5,0"), "{}", lines[1]);
    }
}
