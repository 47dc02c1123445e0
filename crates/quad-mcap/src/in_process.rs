//! A flight flown in-process, recorded with the topics and messages the nodes
//! use, so one tool reads both: `/scenario` (the resolved scenario, once),
//! `/tf_static` (the rotors, once), then at every control update `/odom`, `/tf`
//! and `/command`, at every step `/reference`, and `/status` every
//! [`STATUS_PERIOD_S`] (the controller node's default `status_period_s`).
//!
//! Log and publish times are the simulated time in ns: the flight has no wall
//! clock, and a viewer's time line is then the flight's.

use std::path::Path;

use quad_control::{ControllerKind, FlightState};
use quad_msgs::step_stamp;
use quad_msgs::{
    odometry_from_state, reference_to_msg, rotor_command_from_output, status_to_msg, Odometry, StatusCounters,
    StringMessage, TFMessage,
};
use quad_sim::{FlightOutcome, Scenario, StreamError};

use crate::write::{Recorder, RecordingSummary, WriteError};

/// Simulated seconds between status messages (the controller node's default).
pub const STATUS_PERIOD_S: f64 = 0.02;

/// Why an in-process recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The scenario is invalid (nothing was flown or written).
    #[error(transparent)]
    Invalid(#[from] quad_sim::SimError),
    /// The recording could not be written (the partial file was removed).
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The scenario does not serialise (cannot happen for a valid one).
    #[error("the scenario does not serialise: {0}")]
    Scenario(#[from] serde_json::Error),
}

/// The resolved scenario as the plant publishes it on `scenario`.
///
/// # Errors
/// None for a valid scenario (serde_json fails only on non-string map keys).
pub fn scenario_message(scenario: &Scenario) -> Result<StringMessage, serde_json::Error> {
    Ok(StringMessage {
        data: serde_json::to_string(scenario)?,
    })
}

/// Flies `scenario` with `kind` in-process and records it to `path` (written
/// whole when the flight is over; nothing under that name if it fails).
///
/// # Errors
/// An invalid scenario, or a file that cannot be written.
pub fn record_flight(
    scenario: &Scenario,
    kind: ControllerKind,
    path: &Path,
) -> Result<(FlightOutcome, RecordingSummary), RecordError> {
    scenario.validate().map_err(quad_sim::SimError::from)?;
    let library = format!("quadsim {} (in-process)", env!("CARGO_PKG_VERSION"));
    let mut recorder = Recorder::create(path, &library)?;
    match fly_into(scenario, kind, &mut recorder) {
        Ok(outcome) => Ok((outcome, recorder.finish()?)),
        Err(e) => {
            recorder.abandon();
            Err(e)
        }
    }
}

fn fly_into(scenario: &Scenario, kind: ControllerKind, recorder: &mut Recorder) -> Result<FlightOutcome, RecordError> {
    let scenario_channel = recorder.channel::<StringMessage>(&format!("/{}", crate::SCENARIO_TOPIC))?;
    let tf_static = recorder.channel::<TFMessage>("/tf_static")?;
    let odom = recorder.channel::<Odometry>("/odom")?;
    let tf = recorder.channel::<TFMessage>("/tf")?;
    let command = recorder.channel::<quad_msgs::RotorCommand>("/command")?;
    let reference = recorder.channel::<quad_msgs::TrajectoryReference>("/reference")?;
    let status = recorder.channel::<quad_msgs::ControllerStatus>("/status")?;
    recorder.metadata(
        crate::replay::METADATA_NAME,
        [(
            crate::replay::FLOWN_BY_KEY.to_owned(),
            crate::replay::FlownBy::InProcess.as_str().to_owned(),
        )]
        .into(),
    )?;
    recorder.write(scenario_channel, 0, 0, &scenario_message(scenario)?)?;
    let rotors = quad_msgs::tf::rotor_transforms(&scenario.vehicle, step_stamp(0, scenario.dt_s), "");
    recorder.write(tf_static, 0, 0, &rotors)?;
    let counters = StatusCounters::default();
    let mut last_status_s = f64::NEG_INFINITY;
    let outcome = quad_sim::simulate_observed(scenario, kind, |view| -> Result<(), WriteError> {
        let stamp = step_stamp(view.step, scenario.dt_s);
        let time_ns = u64::try_from(i64::from(stamp.sec)).unwrap_or(0) * 1_000_000_000 + u64::from(stamp.nanosec);
        recorder.write(reference, time_ns, time_ns, &reference_to_msg(stamp, view.reference))?;
        let Some(output) = view.control else { return Ok(()) };
        let odometry = odometry_from_state(stamp, &FlightState::from(view.state));
        recorder.write(odom, time_ns, time_ns, &odometry)?;
        let transform = quad_msgs::tf::odometry_transform(&odometry, "");
        recorder.write(
            tf,
            time_ns,
            time_ns,
            &TFMessage {
                transforms: vec![transform],
            },
        )?;
        recorder.write(command, time_ns, time_ns, &rotor_command_from_output(stamp, output))?;
        // As the controller node decides when to send its status.
        let t = view.t_s;
        if t - last_status_s >= STATUS_PERIOD_S - 1e-9 {
            last_status_s = t;
            let message = status_to_msg(stamp, view.controller.kind(), &view.controller.status(), &counters);
            recorder.write(status, time_ns, time_ns, &message)?;
        }
        Ok(())
    });
    match outcome {
        Ok(outcome) => Ok(outcome),
        Err(StreamError::Invalid(e)) => Err(e.into()),
        Err(StreamError::Sink(e)) => Err(e.into()),
    }
}
