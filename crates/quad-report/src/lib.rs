//! # quad-report
//!
//! What a person reads after a flight: the PNG figures ([`plot`]) and the summary
//! tables ([`summary_table`] for a terminal, [`markdown_table`] for docs). Input is
//! plain data, a [`FlightRecord`] per controller (its samples, its metrics, its
//! wall time), however the flight was made: in-process by `quad_sim::simulate`,
//! over DDS by the plant node, or read back from the files of either
//! (`quad_sim::record`). Nothing here simulates, and nothing here knows ROS.
//!
//! This crate carries the plotting stack (plotters, png, a vendored font); the
//! ROS 2 nodes do not link it. `quadsim report` draws a DDS flight's figures.

mod axes;
pub mod boxplot;
pub mod plot;
mod tables;

use std::path::PathBuf;

use quad_control::ControllerKind;
use quad_model::{Wind, WindModel, WindParams};
use quad_sim::record::{ControllerMetrics, MetricsFile};
use quad_sim::{Metrics, Sample};

pub use boxplot::{write_box_plot, BoxGroup, BoxPanel};
pub use plot::{write_figures, FIGURES};
pub use tables::{markdown_table, summary_table};

/// One controller's flight, as the figures and tables need it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightRecord<'a> {
    /// Which controller flew (the legend, the colour, the table row).
    pub kind: ControllerKind,
    /// The recorded samples, in time order (may be empty: tables need none).
    pub samples: &'a [Sample],
    /// The tracking figures of the whole flight (every step, not only the samples).
    pub metrics: Metrics,
    /// Wall time of the flight, s.
    pub wall_time_s: f64,
}

impl FlightRecord<'_> {
    /// This flight's entry in `metrics.json`.
    pub fn entry(&self) -> ControllerMetrics {
        ControllerMetrics::new(self.metrics, self.wall_time_s)
    }
}

/// The `metrics.json` of `flights`, in their order.
pub fn metrics_file(scenario: &str, flights: &[FlightRecord<'_>]) -> MetricsFile {
    let mut file = MetricsFile::new(scenario);
    for flight in flights {
        file.insert(flight.kind, flight.entry());
    }
    file
}

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The file could not be created or written.
    #[error("cannot write {}: {error}", .path.display())]
    Io {
        /// The PNG file.
        path: PathBuf,
        /// The OS error.
        error: std::io::Error,
    },
    /// A figure could not be drawn or encoded.
    #[error("cannot draw {}: {message}", .path.display())]
    Draw {
        /// The PNG file.
        path: PathBuf,
        /// What the drawing or encoding library said.
        message: String,
    },
}

/// The disturbance as the figures mark it: when it starts and a short label.
#[derive(Debug, Clone, PartialEq)]
pub struct Disturbance {
    /// Onset, s (the same instant at which the metrics split "before" and "after").
    pub onset_s: f64,
    /// End of a disturbance of finite length (a gust), s.
    pub end_s: Option<f64>,
    /// Legend text, e.g. `wind step 0 -> 6 m/s at 25 s`.
    pub label: String,
}

impl Disturbance {
    /// The disturbance of a wind model, or `None` for still air. The onset is the
    /// wind model's own [`WindModel::onset_s`], so the marks on the plots are where
    /// the core splits its metrics.
    pub fn of(params: &WindParams) -> Option<Self> {
        let onset_s = Wind::new(params.clone()).onset_s()?;
        let norm = |v: &[f64; 3]| v.iter().map(|c| c * c).sum::<f64>().sqrt();
        let (label, end_s) = match params {
            WindParams::None => return None,
            WindParams::Constant { velocity_mps } => (format!("constant wind {:.1} m/s", norm(velocity_mps)), None),
            WindParams::Step {
                initial_speed_mps,
                final_speed_mps,
                ..
            } => (
                format!("wind step {initial_speed_mps} \u{2192} {final_speed_mps} m/s at {onset_s} s"),
                None,
            ),
            WindParams::Gust {
                duration_s,
                peak_velocity_mps,
                ..
            } => (
                format!(
                    "gust {:.1} m/s peak, {onset_s} to {} s",
                    norm(peak_velocity_mps),
                    onset_s + duration_s
                ),
                Some(onset_s + duration_s),
            ),
            WindParams::Turbulence {
                mean_velocity_mps,
                seed,
                ..
            } => (
                format!(
                    "turbulence from {onset_s} s (mean {:.1} m/s, seed {seed})",
                    norm(mean_velocity_mps)
                ),
                None,
            ),
        };
        Some(Self { onset_s, end_s, label })
    }
}
