//! # quad-sim
//!
//! The closed loop of `quad-model` and `quad-control` in-process: fast,
//! deterministic, for batch runs, plots and tuning. Scenarios come from YAML files
//! in `config/` ([`scenario`]); [`simulate`] runs one and returns the time series
//! and the tracking metrics; [`record`] writes and reads them (CSV, `metrics.json`).

pub mod flight;
pub mod metric;
pub mod record;
pub mod scenario;
pub mod sim;
pub mod sweep;

pub use flight::{initial_state, Actuation, Flight, Sample};
pub use metric::{Metric, MetricValue};
pub use scenario::{
    load_gains, load_scenario, load_vehicle, ConfigError, MetricsParams, ModelErrors, ResolvedScenarioError, Scenario,
};
pub use sim::{
    run_loop, run_loop_into, run_loop_observed, simulate, simulate_into, simulate_observed, FlightOutcome,
    LostTrackMonitor, Metrics, MetricsRecorder, RecordOptions, SimError, SimResult, StepView, StreamError,
};
pub use sweep::{load_sweep, Sweep};

/// The error of the one parameter-file reader, inside [`ConfigError::File`].
pub use ros2_common::ParamFileError;
