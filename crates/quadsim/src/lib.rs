//! # quadsim
//!
//! The pieces of the `quadsim` command-line tool that are worth testing on their
//! own: what a run writes ([`report`]: `metrics.json`, the CSV time series, the
//! summary tables) and the PNG figures ([`plot`]). The simulation itself is
//! `quad_sim::simulate`; nothing here computes physics or a control law.

pub mod plot;
pub mod report;

use std::path::PathBuf;

use quad_model::{Wind, WindModel, WindParams};

pub use report::{ControllerMetrics, ControllerRun, MetricsFile};

/// Why an output file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The file or directory could not be created or written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A figure could not be drawn or encoded.
    #[error("cannot draw {path}: {message}")]
    Plot {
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
