//! The plant's flight report: everything the plant knows about a flight at its
//! end, as one JSON document (the `report_file` parameter, and `report.json` in
//! `output_dir`). It is the machine-readable record of a flight; the lines the
//! plant prints on stdout say the same for people and are not parsed.
//!
//! The JSON object has the keys of [`FlightReport`] with the fields of
//! [`FlightSummary`] at its top level (`steps`, `metrics`, ...). Numbers JSON
//! cannot hold (a NaN figure of a flight too short to measure) are written as
//! `null` and read back as NaN; docs/nodes.md ("The flight report") lists every
//! key with its unit.

use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use quad_control::ControllerKind;
use quad_model::VehicleState;
use quad_sim::record::MetricsFile;
use quad_sim::Metrics;

use crate::plant::{FlightSummary, Timing, LATE_PERIOD};

/// The value of [`FlightReport::format`].
pub const REPORT_FORMAT: &str = "quadrotor-flight-report";

/// The value of [`FlightReport::version`]: raised when a key changes meaning or
/// goes away (a new key does not raise it; readers ignore keys they do not know).
pub const REPORT_VERSION: u32 = 1;

/// One flight of the plant, as it ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlightReport {
    /// Always [`REPORT_FORMAT`]: what the file is.
    pub format: String,
    /// [`REPORT_VERSION`] of the plant that wrote it.
    pub version: u32,
    /// The scenario's name.
    pub scenario: String,
    /// `lockstep` or `realtime` (the `timing_mode` parameter).
    pub timing_mode: Timing,
    /// The flight stopped before its last step: SIGINT/SIGTERM, or the DDS
    /// threads stopped.
    pub interrupted: bool,
    /// Wall time from the start of the flight (discovery included) to its last
    /// step, s.
    pub wall_time_s: f64,
    /// Wall time from the first step flown to the last, s: the closed loop
    /// alone, discovery left out (0 with fewer than one step).
    pub flight_wall_time_s: f64,
    /// The core's figures and counters.
    #[serde(flatten)]
    pub summary: FlightSummary,
    /// What the plant's writers could not deliver.
    pub delivery: Delivery,
}

/// What the plant's writers dropped or replaced (a reader that stopped
/// acknowledging: docs/nodes.md, "A reader that stops acknowledging").
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Delivery {
    /// Odometry samples dropped on a full window (real time only).
    pub dropped_odometry: u64,
    /// Times the odometry writer was replaced.
    pub odometry_writer_replacements: u64,
    /// `/clock` samples dropped on a full window.
    pub dropped_clock: u64,
    /// Times the `/clock` writer was replaced.
    pub clock_writer_replacements: u64,
    /// `/tf` transforms dropped on a full window.
    pub dropped_tf: u64,
}

/// A report that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The file could not be read or written.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        error: std::io::Error,
    },
    /// Not JSON, or not the report's layout.
    #[error("{path}: not a flight report: {error}")]
    Json {
        /// The file.
        path: String,
        /// Where and why.
        error: serde_json::Error,
    },
    /// A report, but of another format or version.
    #[error("{path}: format `{format}` version {version}, expected `{REPORT_FORMAT}` version {REPORT_VERSION}")]
    Version {
        /// The file.
        path: String,
        /// Its `format`.
        format: String,
        /// Its `version`.
        version: u32,
    },
}

impl FlightReport {
    /// The report of a flight of `scenario`, of this format and version.
    pub fn new(
        scenario: &str,
        timing_mode: Timing,
        summary: FlightSummary,
        run: RunFigures,
        delivery: Delivery,
    ) -> Self {
        Self {
            format: REPORT_FORMAT.to_owned(),
            version: REPORT_VERSION,
            scenario: scenario.to_owned(),
            timing_mode,
            interrupted: run.interrupted,
            wall_time_s: run.wall_time_s,
            flight_wall_time_s: run.flight_wall_time_s,
            summary,
            delivery,
        }
    }

    /// Pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        // Numbers, strings and bools into a String: serde_json cannot fail here
        // (a non-finite number becomes null).
        let mut text = serde_json::to_string_pretty(self).unwrap_or_default();
        text.push('\n');
        text
    }

    /// Parses a report; `source` names it in errors. Refuses another format or
    /// version.
    pub fn from_json(text: &str, source: &str) -> Result<Self, ReportError> {
        let report: Self = serde_json::from_str(text).map_err(|error| ReportError::Json {
            path: source.to_owned(),
            error,
        })?;
        if report.format != REPORT_FORMAT || report.version != REPORT_VERSION {
            return Err(ReportError::Version {
                path: source.to_owned(),
                format: report.format,
                version: report.version,
            });
        }
        Ok(report)
    }

    /// Reads a report file.
    pub fn read(path: &Path) -> Result<Self, ReportError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|error| ReportError::Io {
            path: shown.clone(),
            error,
        })?;
        Self::from_json(&text, &shown)
    }
}

impl FlightReport {
    /// The report as the plant prints it for people, a line each (each with
    /// the `plant: ` prefix). Not an interface: programs read the JSON.
    pub fn lines(&self) -> Vec<String> {
        let s = &self.summary;
        let mut lines = vec![format!(
            "{} of {} steps in {:.2} s of wall time ({:.0} steps/s){}",
            s.steps,
            s.planned_steps,
            self.wall_time_s,
            s.steps as f64 / self.wall_time_s.max(1e-9),
            if self.interrupted { ", interrupted" } else { "" }
        )];
        if s.steps > 1 && self.flight_wall_time_s > 0.0 {
            lines.push(format!(
                "closed-loop rate after the first step: {:.0} steps/s",
                (s.steps - 1) as f64 / self.flight_wall_time_s
            ));
        }
        lines.push(format!(
            "rejected commands {}, failsafe steps {}, stale-command steps {}, steps without a received reference {}",
            s.rejected_commands, s.failsafe_steps, s.stale_command_steps, s.steps_without_reference
        ));
        lines.push(format!(
            "commands while more than one publisher sent them {}",
            s.duplicate_commands
        ));
        if let Some(l) = s.latency {
            lines.push(format!(
                "odometry-to-command latency over {} answers: p50 {} us, p99 {} us, max {} us; missed periods {}",
                l.answers, l.p50_us, l.p99_us, l.max_us, s.missed_periods
            ));
        }
        // The loop's own latency: before the start-up ends, answers wait for
        // discovery (and, secured, the key exchange), seconds that can make the p99.
        if let (Some(l), Some(from_s)) = (s.latency_after_startup, s.startup_end_s) {
            lines.push(format!(
                "odometry-to-command latency after the start-up (from t = {from_s:.3} s) over {} answers: \
                 p50 {} us, p99 {} us, max {} us",
                l.answers, l.p50_us, l.p99_us, l.max_us
            ));
        }
        if self.timing_mode == Timing::RealTime {
            lines.push(format!(
                "periods late by more than {} us: {} of {}",
                LATE_PERIOD.as_micros(),
                s.late_periods,
                s.periods
            ));
        }
        let d = &self.delivery;
        lines.push(format!(
            "dropped odometry samples {}, odometry writer replacements {}, dropped /clock samples {}, \
             /clock writer replacements {}, dropped /tf samples {}",
            d.dropped_odometry,
            d.odometry_writer_replacements,
            d.dropped_clock,
            d.clock_writer_replacements,
            d.dropped_tf
        ));
        // Numbers and bools only: serde_json cannot fail here.
        let figures = serde_json::to_string(&s.metrics).unwrap_or_default();
        lines.push(format!("tracking figures: {figures}"));
        lines.into_iter().map(|l| format!("plant: {l}")).collect()
    }
}

/// How the flight went on the wall clock, which the core does not read (the
/// node measures it).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunFigures {
    /// See [`FlightReport::interrupted`].
    pub interrupted: bool,
    /// See [`FlightReport::wall_time_s`].
    pub wall_time_s: f64,
    /// See [`FlightReport::flight_wall_time_s`].
    pub flight_wall_time_s: f64,
}

/// `metrics` as written (non-finite figures as `null`), read back through the
/// project's one reader of that format (`quad_sim::record`'s `metrics.json`,
/// which takes `null` back as NaN and requires every key).
pub(crate) fn metrics_with_nulls<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Metrics, D::Error> {
    use serde::de::Error as _;
    let mut entry = serde_json::Map::deserialize(deserializer)?;
    // The one key of a metrics.json entry that is not a figure of the flight.
    entry.insert("wall_time_s".to_owned(), serde_json::Value::Null);
    let file = serde_json::json!({
        "scenario": "",
        "controllers": { ControllerKind::Pid.as_str(): entry },
    });
    let file = MetricsFile::from_json(&file.to_string(), Path::new("metrics")).map_err(D::Error::custom)?;
    file.controllers
        .into_iter()
        .next()
        .map(|(_, e)| e.metrics)
        .ok_or_else(|| D::Error::custom("no metrics"))
}

/// The vehicle's state as the report writes it (`null` when it is not finite:
/// a vehicle lost to a non-finite state).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct ReportedState {
    /// Position, world frame (ENU, `odom`), m.
    position_m: [f64; 3],
    /// Velocity, world frame, m/s.
    velocity_mps: [f64; 3],
    /// Attitude, body (FLU, `base_link`) to world, unit quaternion `[w, x, y, z]`.
    attitude_wxyz: [f64; 4],
    /// Angular velocity, body frame `[p, q, r]`, rad/s.
    body_rates_radps: [f64; 3],
    /// Thrust of each rotor, N.
    rotor_thrusts_n: [f64; 4],
}

/// [`FlightSummary::final_state`] in the report: a [`ReportedState`] or `null`.
pub(crate) mod final_state {
    use super::*;

    pub(crate) fn serialize<S: Serializer>(state: &VehicleState, serializer: S) -> Result<S::Ok, S::Error> {
        let q = state.attitude.quaternion();
        state
            .is_finite()
            .then(|| ReportedState {
                position_m: state.position_m.into(),
                velocity_mps: state.velocity_mps.into(),
                attitude_wxyz: [q.w, q.i, q.j, q.k],
                body_rates_radps: state.body_rates_radps.into(),
                rotor_thrusts_n: state.rotor_thrusts_n,
            })
            .serialize(serializer)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<VehicleState, D::Error> {
        let nan3 = Vector3::repeat(f64::NAN);
        Ok(match Option::<ReportedState>::deserialize(deserializer)? {
            Some(s) => VehicleState {
                position_m: s.position_m.into(),
                velocity_mps: s.velocity_mps.into(),
                // As written: normalising again could change the last bit.
                attitude: UnitQuaternion::new_unchecked(Quaternion::new(
                    s.attitude_wxyz[0],
                    s.attitude_wxyz[1],
                    s.attitude_wxyz[2],
                    s.attitude_wxyz[3],
                )),
                body_rates_radps: s.body_rates_radps.into(),
                rotor_thrusts_n: s.rotor_thrusts_n,
            },
            None => VehicleState {
                position_m: nan3,
                velocity_mps: nan3,
                attitude: UnitQuaternion::new_unchecked(Quaternion::new(f64::NAN, f64::NAN, f64::NAN, f64::NAN)),
                body_rates_radps: nan3,
                rotor_thrusts_n: [f64::NAN; 4],
            },
        })
    }
}

#[cfg(test)]
mod tests;
