//! The closed loop: trajectory -> controller -> mixer -> model under wind, at fixed
//! steps, with the tracking metrics computed as it runs.

use serde::{Deserialize, Serialize};

use quad_control::{
    build_controller, BindingLimits, ControlError, ControlOutput, Controller, ControllerKind, FlightState, Reference,
    Trajectory,
};
use quad_model::attitude::tilt_rad;
use quad_model::{ParamError, Quadrotor, VehicleState, Wind, WindModel};

// Sample lives with Flight::step, which makes it; re-exported here for the
// path `quad_sim::sim::Sample`.
pub use crate::flight::Sample;
use crate::flight::{Actuation, Flight};
use crate::scenario::Scenario;

/// The tracking figures of one run. [`Metric`](crate::Metric) names them one
/// by one. Read from JSON, every field is required and `null` (what serde_json
/// writes for a NaN) reads back as NaN, or `None` for the optional figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// RMS position error after the initial transient, m.
    #[serde(deserialize_with = "crate::metric::number")]
    pub rmse_m: f64,
    /// RMS position error from the transient to the disturbance onset, m
    /// (the whole run after the transient if there is no onset).
    #[serde(deserialize_with = "crate::metric::optional")]
    pub rmse_before_disturbance_m: Option<f64>,
    /// RMS position error after the onset, m (`None` without a disturbance).
    #[serde(deserialize_with = "crate::metric::optional")]
    pub rmse_after_disturbance_m: Option<f64>,
    /// Largest position error after the onset, m.
    #[serde(deserialize_with = "crate::metric::optional")]
    pub max_error_after_disturbance_m: Option<f64>,
    /// Time from the onset until the error stays inside the recovery band, s
    /// (`None` if it never does, or there is no onset).
    #[serde(deserialize_with = "crate::metric::optional")]
    pub recovery_time_s: Option<f64>,
    /// Mean position error over the last steady-state window, m.
    #[serde(deserialize_with = "crate::metric::number")]
    pub steady_state_error_m: f64,
    /// Largest tilt of the body z axis from vertical, rad.
    #[serde(deserialize_with = "crate::metric::number")]
    pub max_tilt_rad: f64,
    /// Fraction of steps on which a limit cut the command (any of the four below).
    #[serde(deserialize_with = "crate::metric::number")]
    pub saturation_fraction: f64,
    /// Fraction of steps on which a rotor was asked for less than 0 N.
    #[serde(deserialize_with = "crate::metric::number")]
    pub rotor_floor_fraction: f64,
    /// Fraction of steps on which a rotor was asked for more than its maximum.
    #[serde(deserialize_with = "crate::metric::number")]
    pub rotor_ceiling_fraction: f64,
    /// Fraction of steps on which the tilt limit cut the position loop's demand.
    #[serde(deserialize_with = "crate::metric::number")]
    pub tilt_limit_fraction: f64,
    /// Fraction of steps on which the thrust law's tilt compensation was capped.
    #[serde(deserialize_with = "crate::metric::number")]
    pub thrust_boost_cap_fraction: f64,
    /// True when the state went non-finite, tilted past 90 degrees, or the error
    /// passed the divergence bound (the run stops there).
    pub diverged: bool,
    /// True when, after the transient, the error stayed above the lost-track
    /// bound for the lost-track time without a break (the vehicle flew on, but
    /// not along the reference); separate from `diverged`.
    pub lost_track: bool,
    /// Number of steps simulated.
    pub steps: usize,
}

/// A run's time series and metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct SimResult {
    /// Which controller flew.
    pub controller: ControllerKind,
    /// Samples, every `record_every` steps (empty when recording is off).
    pub samples: Vec<Sample>,
    /// Tracking figures.
    pub metrics: Metrics,
    /// The final state.
    pub final_state: VehicleState,
}

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario is invalid.
    #[error(transparent)]
    Invalid(#[from] ParamError),
}

/// Options that change what is recorded, not what is simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordOptions {
    /// Keep one sample every this many steps; 0 records nothing.
    pub record_every: usize,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self { record_every: 1 }
    }
}

/// Streaming accumulator for [`Metrics`]: the in-process loop uses it, and so can a
/// run that happens elsewhere (the ROS 2 plant node), so both compute the figures
/// the same way.
#[derive(Debug, Default, Clone)]
pub struct MetricsRecorder {
    acc: MetricsAccumulator,
    onset: Option<f64>,
    steady_from: f64,
    params: crate::scenario::MetricsParams,
    dt_s: f64,
    duration_s: f64,
}

impl MetricsRecorder {
    /// A recorder for `scenario`, whose disturbance starts at `onset_s`.
    pub fn new(scenario: &Scenario, onset_s: Option<f64>) -> Self {
        Self {
            acc: MetricsAccumulator::default(),
            onset: onset_s,
            steady_from: scenario.duration_s - scenario.metrics.steady_state_window_s,
            params: scenario.metrics.clone(),
            dt_s: scenario.dt_s,
            duration_s: scenario.duration_s,
        }
    }

    /// Adds one step: its time, position error, tilt, whether it saturated and
    /// which limits bound.
    pub fn record(&mut self, t_s: f64, error_m: f64, tilt_rad: f64, saturated: bool, limits: &BindingLimits) {
        accumulate(
            &mut self.acc,
            &Step {
                t: t_s,
                error_m,
                tilt: tilt_rad,
                saturated,
                limits,
            },
            self.onset,
            &self.params,
            self.steady_from,
            self.dt_s,
        );
    }

    /// Adds one flown step (its reference filled in): a sample whose error is
    /// not finite (no reference known for it) is left out of the figures.
    pub fn record_sample(&mut self, sample: &Sample) {
        if sample.error_m.is_finite() {
            self.record(
                sample.t_s,
                sample.error_m,
                sample.tilt_rad(),
                sample.saturated,
                &sample.limits,
            );
        }
    }

    /// Whether the vehicle has lost the reference so far (see [`Metrics::lost_track`]).
    pub fn lost_track(&self) -> bool {
        self.acc.track.lost_track()
    }

    /// True when this state ends the run as diverged (non-finite, tilted past 90
    /// degrees, or farther than the divergence bound).
    pub fn diverges(&self, state: &VehicleState, error_m: f64) -> bool {
        !state.is_finite()
            || tilt_rad(&state.attitude) > std::f64::consts::FRAC_PI_2
            || error_m > self.params.divergence_error_m
    }

    /// The metrics of the `steps` recorded steps.
    pub fn finish(&self, steps: usize, diverged: bool) -> Metrics {
        finish_metrics(&self.acc, steps, diverged, self.onset, self.dt_s, self.duration_s)
    }
}

/// The lost-track verdict of [`Metrics::lost_track`] as a running check: after the
/// transient, the position error stayed above `lost_track_error_m` for
/// `lost_track_time_s` without a break. Once lost, a flight stays lost (the verdict
/// is about the flight, not the moment). The recorder feeds it every step; the
/// controller node feeds it every answered odometry, so its `status` says what the
/// plant's metrics.json will say.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct LostTrackMonitor {
    /// Time with the error above the bound, without a break, s.
    time_outside_s: f64,
    lost: bool,
}

impl LostTrackMonitor {
    /// Adds an observation at `t_s` standing for the `dt_s` since the previous one
    /// (the recorder's fixed step, or the stamp gap of a controller's answers).
    /// Before the transient it counts nothing, and neither does an error that is
    /// not a number (no reference known for the step). The time bound has half a
    /// step of slack, so that a sum of steps that rounds a little short of
    /// `lost_track_time_s` still gives the verdict.
    pub fn observe(&mut self, t_s: f64, error_m: f64, dt_s: f64, m: &crate::scenario::MetricsParams) {
        if t_s < m.transient_s || error_m.is_nan() {
            return;
        }
        if error_m > m.lost_track_error_m {
            let dt_s = dt_s.max(0.0);
            self.time_outside_s += dt_s;
            if self.time_outside_s >= m.lost_track_time_s - 0.5 * dt_s {
                self.lost = true;
            }
        } else {
            self.time_outside_s = 0.0;
        }
    }

    /// Whether the flight has lost the reference so far.
    pub fn lost_track(&self) -> bool {
        self.lost
    }

    /// How long the error has been above the bound without a break, s (the
    /// controller's running sum; 0 inside the bound).
    pub fn time_outside_s(&self) -> f64 {
        self.time_outside_s
    }
}

#[derive(Debug, Default, Clone)]
struct MetricsAccumulator {
    sum_sq_all: f64,
    n_all: usize,
    sum_sq_before: f64,
    n_before: usize,
    sum_sq_after: f64,
    n_after: usize,
    max_after: f64,
    last_outside_band_s: Option<f64>,
    sum_steady: f64,
    n_steady: usize,
    max_tilt: f64,
    saturated_steps: usize,
    rotor_floor_steps: usize,
    rotor_ceiling_steps: usize,
    tilt_limit_steps: usize,
    thrust_boost_cap_steps: usize,
    track: LostTrackMonitor,
}

/// One recorded step, as the accumulator needs it.
struct Step<'a> {
    t: f64,
    error_m: f64,
    tilt: f64,
    saturated: bool,
    limits: &'a BindingLimits,
}

/// Runs `scenario` with the controller `kind`, keeping the samples in memory
/// (see [`simulate_into`] to stream them instead).
pub fn simulate(scenario: &Scenario, kind: ControllerKind, options: RecordOptions) -> Result<SimResult, SimError> {
    let mut samples = Vec::new();
    let outcome = simulate_into(scenario, kind, options, |s| {
        samples.push(*s);
        Ok::<(), std::convert::Infallible>(())
    })
    .map_err(|e| match e {
        StreamError::Invalid(e) => e,
        StreamError::Sink(never) => match never {},
    })?;
    Ok(outcome.with_samples(samples))
}

/// What a flight leaves besides its samples.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightOutcome {
    /// Which controller flew.
    pub controller: ControllerKind,
    /// Tracking figures (of every step, whatever was recorded).
    pub metrics: Metrics,
    /// The final state.
    pub final_state: VehicleState,
}

impl FlightOutcome {
    /// The [`SimResult`] of this outcome with `samples`.
    pub fn with_samples(self, samples: Vec<Sample>) -> SimResult {
        SimResult {
            controller: self.controller,
            samples,
            metrics: self.metrics,
            final_state: self.final_state,
        }
    }
}

/// Why a streamed run did not complete.
#[derive(Debug, thiserror::Error)]
pub enum StreamError<E> {
    /// The scenario is invalid (nothing was flown).
    #[error(transparent)]
    Invalid(#[from] SimError),
    /// The sink refused a sample; the flight stopped there.
    #[error(transparent)]
    Sink(E),
}

/// Runs `scenario` with the controller `kind`, handing every recorded sample
/// (every `options.record_every` steps) to `sink` as it is flown, so memory does
/// not grow with the run. The first error of `sink` stops the flight.
pub fn simulate_into<E>(
    scenario: &Scenario,
    kind: ControllerKind,
    options: RecordOptions,
    mut sink: impl FnMut(&Sample) -> Result<(), E>,
) -> Result<FlightOutcome, StreamError<E>> {
    let (model, mut controller, mut wind) = flight_parts(scenario, kind)?;
    run_loop_into(scenario, &model, controller.as_mut(), &mut wind, options, &mut sink).map_err(StreamError::Sink)
}

/// What a scenario flies with `kind`: its model, the controller, the wind
/// (after checking the scenario).
fn flight_parts(scenario: &Scenario, kind: ControllerKind) -> Result<(Quadrotor, Box<dyn Controller>, Wind), SimError> {
    scenario.validate()?;
    let model = Quadrotor::new(scenario.vehicle.clone())?;
    let controller = build_controller(kind, &scenario.gains, scenario.controller_vehicle())?;
    Ok((model, controller, Wind::new(scenario.wind.clone())))
}

/// What the loop sees at one physics step, before flying it: what a recording of
/// the flight holds (`quad-mcap` turns it into the nodes' messages).
pub struct StepView<'a> {
    /// The step's index (0 first).
    pub step: usize,
    /// Time at the start of the step, s.
    pub t_s: f64,
    /// The vehicle's state at the start of the step.
    pub state: &'a VehicleState,
    /// The reference for this step.
    pub reference: &'a Reference,
    /// The controller's output, on the steps where it ran (`None` on the steps
    /// between control updates, which hold the last one).
    pub control: Option<&'a ControlOutput>,
    /// The controller, after this step's update (for its status).
    pub controller: &'a dyn Controller,
}

/// Runs `scenario` with the controller `kind`, showing `observer` every step
/// before it is flown; the first error of `observer` stops the flight. Flies
/// exactly what [`simulate`] flies.
pub fn simulate_observed<E>(
    scenario: &Scenario,
    kind: ControllerKind,
    mut observer: impl FnMut(&StepView<'_>) -> Result<(), E>,
) -> Result<FlightOutcome, StreamError<E>> {
    let (model, mut controller, mut wind) = flight_parts(scenario, kind)?;
    run_loop_observed(scenario, &model, controller.as_mut(), &mut wind, &mut observer).map_err(StreamError::Sink)
}

/// [`simulate_observed`] with the caller's controller and wind model (e.g. a
/// controller that sees the state as a node does, through its messages).
pub fn run_loop_observed<E>(
    scenario: &Scenario,
    model: &Quadrotor,
    controller: &mut dyn Controller,
    wind: &mut dyn WindModel,
    observer: &mut dyn FnMut(&StepView<'_>) -> Result<(), E>,
) -> Result<FlightOutcome, E> {
    let outputs = Outputs {
        options: RecordOptions { record_every: 0 },
        sink: &mut |_: &Sample| Ok(()),
        observer: Some(observer),
    };
    fly(scenario, model, controller, wind, outputs)
}

/// The loop itself, for callers that bring their own controller or wind model.
pub fn run_loop(
    scenario: &Scenario,
    model: &Quadrotor,
    controller: &mut dyn Controller,
    wind: &mut dyn WindModel,
    options: RecordOptions,
) -> SimResult {
    let capacity = scenario.steps().checked_div(options.record_every).map_or(0, |n| n + 1);
    let mut samples = Vec::with_capacity(capacity);
    let outcome = run_loop_into(scenario, model, controller, wind, options, &mut |s: &Sample| {
        samples.push(*s);
        Ok::<(), std::convert::Infallible>(())
    });
    match outcome {
        Ok(outcome) => outcome.with_samples(samples),
        Err(never) => match never {},
    }
}

/// [`run_loop`] handing each recorded sample to `sink` instead of keeping it.
pub fn run_loop_into<E>(
    scenario: &Scenario,
    model: &Quadrotor,
    controller: &mut dyn Controller,
    wind: &mut dyn WindModel,
    options: RecordOptions,
    sink: &mut dyn FnMut(&Sample) -> Result<(), E>,
) -> Result<FlightOutcome, E> {
    let outputs = Outputs {
        options,
        sink,
        observer: None,
    };
    fly(scenario, model, controller, wind, outputs)
}

/// Where [`fly`] hands what it flies: a sample every `options.record_every`
/// steps to `sink`, and every step, before it is flown, to `observer` (that of
/// [`simulate_observed`]), if any.
struct Outputs<'o, E> {
    options: RecordOptions,
    sink: &'o mut dyn FnMut(&Sample) -> Result<(), E>,
    observer: Option<Observer<'o, E>>,
}

/// The observer of [`simulate_observed`].
type Observer<'o, E> = &'o mut dyn FnMut(&StepView<'_>) -> Result<(), E>;

fn fly<E>(
    scenario: &Scenario,
    model: &Quadrotor,
    controller: &mut dyn Controller,
    wind: &mut dyn WindModel,
    outputs: Outputs<'_, E>,
) -> Result<FlightOutcome, E> {
    let Outputs {
        options,
        sink,
        mut observer,
    } = outputs;
    // The controller runs every `hold` physics steps, with the time since its
    // last run as its step, and its command is held in between (zero-order hold).
    let hold = scenario.control_hold_steps();
    let control_dt = hold as f64 * scenario.dt_s;
    let trajectory = &scenario.trajectory;
    let mut flight = Flight::new(scenario, model.clone(), wind);
    let mut recorder = MetricsRecorder::new(scenario, flight.onset_s());
    let mut diverged = false;
    let mut actuation = None;
    while !flight.is_over() {
        let k = flight.step_index();
        let t = flight.t_s();
        let reference = trajectory.reference(t);
        let mut control = None;
        if k.is_multiple_of(hold) {
            match controller.update(&FlightState::from(flight.state()), &reference, control_dt) {
                Ok(output) => {
                    actuation = Some(Actuation::of(&output));
                    control = Some(output);
                }
                Err(
                    ControlError::NonFiniteState | ControlError::NonFiniteReference | ControlError::InvalidTimeStep(_),
                ) => {
                    diverged = true;
                    break;
                }
            }
        }
        let Some(held) = actuation else {
            // Step 0 is a multiple of every hold, so a command exists by now.
            diverged = true;
            break;
        };
        if let Some(observe) = observer.as_mut() {
            observe(&StepView {
                step: k,
                t_s: t,
                state: flight.state(),
                reference: &reference,
                control: control.as_ref(),
                controller: &*controller,
            })?;
        }
        let error_m = (reference.position_m - flight.state().position_m).norm();
        if recorder.diverges(flight.state(), error_m) {
            diverged = true;
            break;
        }
        let sample = flight.step(&held).with_reference(reference.position_m.into());
        recorder.record_sample(&sample);
        if options.record_every > 0 && k.is_multiple_of(options.record_every) {
            sink(&Sample {
                lyapunov: controller.status().lyapunov,
                ..sample
            })?;
        }
    }
    Ok(FlightOutcome {
        controller: controller.kind(),
        metrics: recorder.finish(flight.step_index(), diverged),
        final_state: *flight.state(),
    })
}

fn accumulate(
    acc: &mut MetricsAccumulator,
    step: &Step<'_>,
    onset: Option<f64>,
    m: &crate::scenario::MetricsParams,
    steady_from: f64,
    dt_s: f64,
) {
    let (t, error_m) = (step.t, step.error_m);
    let e2 = error_m * error_m;
    acc.max_tilt = acc.max_tilt.max(step.tilt);
    acc.saturated_steps += usize::from(step.saturated);
    acc.rotor_floor_steps += usize::from(step.limits.rotor_floor);
    acc.rotor_ceiling_steps += usize::from(step.limits.rotor_ceiling);
    acc.tilt_limit_steps += usize::from(step.limits.tilt);
    acc.thrust_boost_cap_steps += usize::from(step.limits.thrust_boost);
    if t >= steady_from {
        acc.sum_steady += error_m;
        acc.n_steady += 1;
    }
    let after_onset = onset.is_some_and(|o| t >= o);
    if after_onset {
        acc.sum_sq_after += e2;
        acc.n_after += 1;
        acc.max_after = acc.max_after.max(error_m);
        if error_m > m.recovery_band_m {
            acc.last_outside_band_s = Some(t);
        }
    }
    if t >= m.transient_s {
        acc.sum_sq_all += e2;
        acc.n_all += 1;
        if !after_onset {
            acc.sum_sq_before += e2;
            acc.n_before += 1;
        }
        acc.track.observe(t, error_m, dt_s, m);
    }
}

fn finish_metrics(
    acc: &MetricsAccumulator,
    steps: usize,
    diverged: bool,
    onset: Option<f64>,
    dt_s: f64,
    duration_s: f64,
) -> Metrics {
    let rms = |sum: f64, n: usize| (n > 0).then(|| (sum / n as f64).sqrt());
    let fraction = |n: usize| if steps > 0 { n as f64 / steps as f64 } else { 0.0 };
    let recovery_time_s = match (onset, diverged) {
        (Some(o), false) if acc.n_after > 0 => match acc.last_outside_band_s {
            None => Some(0.0),
            // Still outside the band at the last step: it never recovered.
            Some(last) if last + dt_s >= duration_s - 0.5 * dt_s => None,
            Some(last) => Some(last + dt_s - o),
        },
        _ => None,
    };
    Metrics {
        rmse_m: rms(acc.sum_sq_all, acc.n_all).unwrap_or(f64::NAN),
        rmse_before_disturbance_m: rms(acc.sum_sq_before, acc.n_before),
        rmse_after_disturbance_m: rms(acc.sum_sq_after, acc.n_after),
        max_error_after_disturbance_m: (acc.n_after > 0).then_some(acc.max_after),
        recovery_time_s,
        steady_state_error_m: if acc.n_steady > 0 {
            acc.sum_steady / acc.n_steady as f64
        } else {
            f64::NAN
        },
        max_tilt_rad: acc.max_tilt,
        saturation_fraction: fraction(acc.saturated_steps),
        rotor_floor_fraction: fraction(acc.rotor_floor_steps),
        rotor_ceiling_fraction: fraction(acc.rotor_ceiling_steps),
        tilt_limit_fraction: fraction(acc.tilt_limit_steps),
        thrust_boost_cap_fraction: fraction(acc.thrust_boost_cap_steps),
        diverged,
        lost_track: acc.track.lost_track(),
        steps,
    }
}
