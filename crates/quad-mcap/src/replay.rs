//! Re-flying a recording in-process, and how far the recorded flight is from it.
//!
//! The recording brings its own scenario (the plant's `scenario` topic) and its
//! law (the `active_controller` of the first `status`); either can be given
//! instead. The replay flies that scenario in-process and, for every recorded
//! odometry, compares the recorded state with the in-process state at the same
//! stamp: position, velocity (in `base_link`, as odometry carries it), attitude
//! (the angle between the two orientations) and body rates. Recorded commands
//! are compared rotor by rotor the same way.
//!
//! The controller node sees the state through `nav_msgs/Odometry` (the velocity
//! in `base_link`, the quaternion normalised again), which rounds it in the last
//! bit; the replay of a recording of the nodes feeds its law the same way
//! ([`FlownBy::Nodes`]), that of an in-process recording (its metadata says so)
//! the state itself. Either way, a lock-step flight replays bit for bit: every
//! difference is 0. A real-time flight differs (its commands answer late, its
//! failsafe may fly), and so does a flight whose law or gains were changed live
//! or set on the controller's command line: the replay knows only the scenario.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};
use quad_control::{
    build_controller, ControlError, ControlOutput, Controller, ControllerKind, FlightState, Handover, Reference,
};
use quad_model::{Quadrotor, Wind};
use quad_msgs::{
    flight_state_from_odometry, odometry_from_state, rotor_command_from_output, ControllerStatus, Odometry,
    RotorCommand, StateLimits, StringMessage, Time,
};
use quad_msgs::{stamp_key, step_stamp};
use quad_sim::Scenario;

use crate::read::{ReadError, Recording};

/// Who flew a recording, and so how its law saw the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlownBy {
    /// `quadsim run --mcap` (metadata `quadrotor`: `flown_by: in-process`): the
    /// law saw the simulator's state.
    InProcess,
    /// The ROS 2 nodes (any other recording): the law saw the odometry message.
    Nodes,
}

impl FlownBy {
    /// `in-process` or `nodes`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::InProcess => "in-process",
            Self::Nodes => "nodes",
        }
    }
}

/// The metadata record that says who flew a recording.
pub const METADATA_NAME: &str = "quadrotor";
/// Its key.
pub const FLOWN_BY_KEY: &str = "flown_by";

/// A law that sees the state as the controller node does: through the
/// odometry message it converts back (`quad_msgs::flight_state_from_odometry`).
struct AsTheNodeSeesIt {
    law: Box<dyn Controller>,
    limits: StateLimits,
}

impl Controller for AsTheNodeSeesIt {
    fn kind(&self) -> ControllerKind {
        self.law.kind()
    }
    fn update(&mut self, state: &FlightState, reference: &Reference, dt_s: f64) -> Result<ControlOutput, ControlError> {
        let odometry = odometry_from_state(Time::default(), state);
        // The node refuses such an odometry and answers nothing; the loop's
        // closest outcome is a state it cannot use.
        let seen = flight_state_from_odometry(&odometry, &self.limits).map_err(|_| ControlError::NonFiniteState)?;
        self.law.update(&seen, reference, dt_s)
    }
    fn reset(&mut self) {
        self.law.reset();
    }
    fn status(&self) -> quad_control::ControllerStatus {
        self.law.status()
    }
    fn handover(&self) -> Handover {
        self.law.handover()
    }
    fn take_over(&mut self, from: &Handover) {
        self.law.take_over(from);
    }
}

/// What a replay may be told instead of what the recording says.
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// The scenario to fly (default: the recording's `scenario` topic).
    pub scenario: Option<Scenario>,
    /// The law to fly (default: the first recorded status's `active_controller`).
    pub controller: Option<ControllerKind>,
    /// The odometry topic (needed only when the recording has several).
    pub odometry_topic: Option<String>,
}

/// The largest difference of one quantity, and where it was.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LargestDifference {
    /// The difference (its unit is the quantity's).
    pub value: f64,
    /// The stamp where it was, s.
    pub t_s: f64,
}

impl LargestDifference {
    fn observe(&mut self, value: f64, t_s: f64) {
        // NaN (a recorded non-finite value) counts as the largest.
        if value > self.value || (value.is_nan() && !self.value.is_nan()) {
            *self = Self { value, t_s };
        }
    }
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// The scenario flown.
    pub scenario_name: String,
    /// The law flown.
    pub controller: ControllerKind,
    /// Where the scenario came from (`recording` or `given`).
    pub scenario_from: &'static str,
    /// Who flew the recording (how the replay's law sees the state).
    pub flown_by: FlownBy,
    /// The odometry topic compared.
    pub odometry_topic: String,
    /// Odometry messages in the recording (re-sends included).
    pub recorded_odometries: usize,
    /// Of those, compared with an in-process state of the same stamp.
    pub compared_odometries: usize,
    /// Recorded odometries whose stamp the in-process flight never reached.
    pub unmatched_odometries: usize,
    /// In-process control updates without a recorded odometry (a recorder that
    /// started late or dropped some).
    pub missing_odometries: usize,
    /// Recorded commands compared with the in-process command of their stamp.
    pub compared_commands: usize,
    /// Position, m.
    pub position_m: LargestDifference,
    /// Velocity in `base_link`, m/s.
    pub velocity_mps: LargestDifference,
    /// Attitude (angle between the orientations), rad.
    pub attitude_rad: LargestDifference,
    /// Body rates, rad/s.
    pub body_rates_radps: LargestDifference,
    /// Rotor thrust commands, N.
    pub rotor_thrust_n: LargestDifference,
}

impl ReplayReport {
    /// The largest of the state differences (position, velocity, attitude,
    /// body rates; each in its own unit): 0 when the recorded flight is the
    /// in-process one.
    pub fn largest_state_difference(&self) -> f64 {
        [
            self.position_m.value,
            self.velocity_mps.value,
            self.attitude_rad.value,
            self.body_rates_radps.value,
        ]
        .into_iter()
        .fold(0.0, |a: f64, b| if b.is_nan() { f64::NAN } else { a.max(b) })
    }
}

/// Why a recording could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// No scenario in the recording, and none given.
    #[error("{0}: no `scenario` topic (the plant publishes it; record it too), and no scenario given (--scenario)")]
    NoScenario(String),
    /// A scenario that does not read.
    #[error(transparent)]
    Scenario(#[from] quad_sim::ResolvedScenarioError),
    /// No status to tell the law, and none given.
    #[error("{0}: no controller status recorded to tell the law from, and none given (--controller)")]
    NoController(String),
    /// A status naming an unknown law.
    #[error("{path}: status names the law {name:?}, which this build does not know")]
    UnknownController {
        /// The file.
        path: String,
        /// The name.
        name: String,
    },
    /// No odometry, or several topics and none chosen.
    #[error("{path}: {what}")]
    Odometry {
        /// The file.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// The scenario does not fly.
    #[error(transparent)]
    Invalid(#[from] quad_sim::SimError),
}

/// Re-flies the recording at `path` in-process (see the module docs).
///
/// # Errors
/// A file that does not read, or a recording without what a replay needs.
pub fn replay(path: &Path, options: &ReplayOptions) -> Result<ReplayReport, ReplayError> {
    let recording = Recording::open(path)?;
    let shown = path.display().to_string();
    let flown_by = match recording
        .metadata()?
        .get(METADATA_NAME)
        .and_then(|m| m.get(FLOWN_BY_KEY))
        .map(String::as_str)
    {
        Some("in-process") => FlownBy::InProcess,
        _ => FlownBy::Nodes,
    };
    let topics = recording.topics()?;
    let odometry_topic = match &options.odometry_topic {
        Some(t) => {
            if topics.get(t).is_none_or(|i| i.type_name != "nav_msgs/msg/Odometry") {
                return Err(ReplayError::Odometry {
                    path: shown,
                    what: format!("no nav_msgs/msg/Odometry topic {t}"),
                });
            }
            t.clone()
        }
        None => {
            let odometry: Vec<&String> = topics
                .iter()
                .filter(|(_, i)| i.type_name == "nav_msgs/msg/Odometry")
                .map(|(t, _)| t)
                .collect();
            match odometry.as_slice() {
                [one] => (*one).clone(),
                [] => {
                    return Err(ReplayError::Odometry {
                        path: shown,
                        what: "no nav_msgs/msg/Odometry topic: nothing to compare".into(),
                    })
                }
                several => {
                    return Err(ReplayError::Odometry {
                        path: shown,
                        what: format!("several odometry topics {several:?}: choose one (--odom-topic)"),
                    })
                }
            }
        }
    };
    // The other topics of the same vehicle: beside the odometry.
    let namespace = odometry_topic.rsplit_once('/').map_or("", |(ns, _)| ns).to_owned();
    let sibling = |name: &str| format!("{namespace}/{name}");

    let mut recorded_scenario: Option<String> = None;
    let mut first_status: Option<String> = None;
    let mut odometries: BTreeMap<(i32, u32), Vec<Odometry>> = BTreeMap::new();
    let mut commands: BTreeMap<(i32, u32), Vec<RotorCommand>> = BTreeMap::new();
    let mut recorded_odometries = 0;
    let (scenario_topic, status_topic, command_topic) =
        (sibling(crate::SCENARIO_TOPIC), sibling("status"), sibling("command"));
    recording.each_message(|m| {
        if m.topic == odometry_topic {
            let odometry: Odometry = m.decode()?;
            recorded_odometries += 1;
            odometries
                .entry(stamp_key(&odometry.header.stamp))
                .or_default()
                .push(odometry);
        } else if m.topic == command_topic && m.type_name == "quadrotor_msgs/msg/RotorCommand" {
            let command: RotorCommand = m.decode()?;
            commands
                .entry(stamp_key(&command.header.stamp))
                .or_default()
                .push(command);
        } else if m.topic == scenario_topic && recorded_scenario.is_none() && m.type_name == "std_msgs/msg/String" {
            recorded_scenario = Some(m.decode::<StringMessage>()?.data);
        } else if m.topic == status_topic
            && first_status.is_none()
            && m.type_name == "quadrotor_msgs/msg/ControllerStatus"
        {
            first_status = Some(m.decode::<ControllerStatus>()?.active_controller);
        }
        Ok(())
    })?;

    let (scenario, scenario_from) = match (&options.scenario, recorded_scenario) {
        (Some(s), _) => (s.clone(), "given"),
        (None, Some(text)) => (
            Scenario::from_resolved_json(&text, &format!("{shown}: topic {scenario_topic}"))?,
            "recording",
        ),
        (None, None) => return Err(ReplayError::NoScenario(shown)),
    };
    let controller = match (options.controller, first_status) {
        (Some(k), _) => k,
        (None, Some(name)) => name.parse().map_err(|_| ReplayError::UnknownController {
            path: shown.clone(),
            name,
        })?,
        (None, None) => return Err(ReplayError::NoController(shown)),
    };

    let mut report = ReplayReport {
        scenario_name: scenario.name.clone(),
        controller,
        scenario_from,
        flown_by,
        odometry_topic: odometry_topic.clone(),
        recorded_odometries,
        compared_odometries: 0,
        unmatched_odometries: 0,
        missing_odometries: 0,
        compared_commands: 0,
        position_m: LargestDifference::default(),
        velocity_mps: LargestDifference::default(),
        attitude_rad: LargestDifference::default(),
        body_rates_radps: LargestDifference::default(),
        rotor_thrust_n: LargestDifference::default(),
    };
    scenario.validate().map_err(quad_sim::SimError::from)?;
    let model = Quadrotor::new(scenario.vehicle.clone()).map_err(quad_sim::SimError::from)?;
    let law = build_controller(controller, &scenario.gains, scenario.controller_vehicle())
        .map_err(quad_sim::SimError::from)?;
    let mut law: Box<dyn Controller> = match flown_by {
        FlownBy::InProcess => law,
        FlownBy::Nodes => Box::new(AsTheNodeSeesIt {
            law,
            limits: StateLimits::default(),
        }),
    };
    let mut wind = Wind::new(scenario.wind.clone());
    let mut observe = |view: &quad_sim::StepView<'_>| -> Result<(), std::convert::Infallible> {
        let Some(output) = view.control else { return Ok(()) };
        let stamp = step_stamp(view.step, scenario.dt_s);
        let key = stamp_key(&stamp);
        let t = view.t_s;
        match odometries.remove(&key) {
            None => report.missing_odometries += 1,
            Some(recorded) => {
                let expected = odometry_from_state(stamp, &FlightState::from(view.state));
                for odometry in &recorded {
                    compare_odometry(&mut report, &expected, odometry, t);
                }
            }
        }
        if let Some(recorded) = commands.remove(&key) {
            let expected = rotor_command_from_output(stamp, output);
            for command in &recorded {
                report.compared_commands += 1;
                let worst = expected
                    .rotor_thrusts_n
                    .iter()
                    .zip(&command.rotor_thrusts_n)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, |a: f64, b| if b.is_nan() { f64::NAN } else { a.max(b) });
                report.rotor_thrust_n.observe(worst, t);
            }
        }
        Ok(())
    };
    let outcome = match quad_sim::run_loop_observed(&scenario, &model, law.as_mut(), &mut wind, &mut observe) {
        Ok(outcome) => outcome,
        Err(never) => match never {},
    };
    // The plant also sends the state the last step left (stamped at the end of
    // the flight), which no control update answers.
    let end = step_stamp(outcome.metrics.steps, scenario.dt_s);
    if let Some(recorded) = odometries.remove(&stamp_key(&end)) {
        let expected = odometry_from_state(end, &FlightState::from(&outcome.final_state));
        for odometry in &recorded {
            compare_odometry(&mut report, &expected, odometry, end.as_seconds());
        }
    }
    report.unmatched_odometries = odometries.values().map(Vec::len).sum();
    Ok(report)
}

fn compare_odometry(report: &mut ReplayReport, expected: &Odometry, recorded: &Odometry, t_s: f64) {
    report.compared_odometries += 1;
    let (e, r) = (&expected.pose.pose, &recorded.pose.pose);
    let position = Vector3::from(e.position) - Vector3::from(r.position);
    report.position_m.observe(position.norm(), t_s);
    let (ev, rv) = (&expected.twist.twist, &recorded.twist.twist);
    let velocity = Vector3::from(ev.linear) - Vector3::from(rv.linear);
    report.velocity_mps.observe(velocity.norm(), t_s);
    let rates = Vector3::from(ev.angular) - Vector3::from(rv.angular);
    report.body_rates_radps.observe(rates.norm(), t_s);
    let attitude = if e.orientation == r.orientation {
        // Bit-identical orientations: exactly 0 (the angle's arithmetic would
        // leave a rounding residue).
        0.0
    } else {
        let q =
            |o: &quad_msgs::Quaternion| UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(o.w, o.x, o.y, o.z));
        q(&e.orientation).angle_to(&q(&r.orientation))
    };
    report.attitude_rad.observe(attitude, t_s);
}
