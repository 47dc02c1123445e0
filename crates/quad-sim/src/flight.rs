//! One flight of a scenario's vehicle, stepped from outside.
//!
//! The in-process loop ([`crate::run_loop`]) and the ROS 2 plant node both advance
//! the physics through [`Flight::step`] and record what they flew with
//! [`crate::MetricsRecorder::record_sample`], so a lock-step flight over DDS
//! computes what the in-process run computes by construction: the same initial
//! state, the same wind sequence, the same integration and the same figures.
//! Only where the rotor thrusts come from differs (a controller in the same
//! process, or a `command` message).

use nalgebra::Vector3;
use serde::Serialize;

use quad_control::{BindingLimits, ControlOutput, Trajectory};
use quad_model::{EulerAngles, Quadrotor, VehicleState, WindModel};

use crate::scenario::Scenario;

/// The state a scenario starts from: hovering at the trajectory's start plus the
/// scenario's offset, facing the scenario's `initial_yaw_rad`, or the
/// trajectory's initial yaw without one.
pub fn initial_state(scenario: &Scenario) -> VehicleState {
    let start = scenario.trajectory.reference(0.0);
    VehicleState::hover(
        &scenario.vehicle,
        start.position_m + Vector3::from(scenario.initial_offset_m),
        scenario.initial_yaw_rad.unwrap_or(start.yaw_rad),
    )
}

/// What the rotors are told to do over one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    /// Per-rotor thrust commands, N.
    pub rotor_thrusts_n: [f64; 4],
    /// Whether a limit cut the command that produced them.
    pub saturated: bool,
    /// Which limits cut it.
    pub limits: BindingLimits,
}

impl Actuation {
    /// The actuation of a controller's output: its allocated rotor thrusts and
    /// the limits that bound.
    pub fn of(output: &ControlOutput) -> Self {
        Self {
            rotor_thrusts_n: output.allocation.rotor_thrusts_n,
            saturated: output.saturated(),
            limits: output.limits,
        }
    }
}

/// The vehicle flying under the scenario's wind at fixed steps.
///
/// The wind model is called once per step, in time order, when the step starts
/// (the turbulence model advances its random state there), exactly as
/// [`WindModel::velocity_mps`] requires.
#[derive(Debug, Clone)]
pub struct Flight<W: WindModel> {
    model: Quadrotor,
    wind: W,
    dt_s: f64,
    planned_steps: usize,
    k: usize,
    state: VehicleState,
    wind_mps: Vector3<f64>,
}

impl<W: WindModel> Flight<W> {
    /// A flight of `scenario` with this model and wind, at step 0.
    pub fn new(scenario: &Scenario, model: Quadrotor, mut wind: W) -> Self {
        let wind_mps = wind.velocity_mps(0.0, scenario.dt_s);
        Self {
            model,
            wind,
            dt_s: scenario.dt_s,
            planned_steps: scenario.steps(),
            k: 0,
            state: initial_state(scenario),
            wind_mps,
        }
    }

    /// Index of the step about to be flown (the number flown so far).
    pub fn step_index(&self) -> usize {
        self.k
    }

    /// Time at the start of the step about to be flown, s.
    pub fn t_s(&self) -> f64 {
        self.k as f64 * self.dt_s
    }

    /// The fixed step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The scenario's number of steps.
    pub fn planned_steps(&self) -> usize {
        self.planned_steps
    }

    /// True once every planned step has been flown.
    pub fn is_over(&self) -> bool {
        self.k >= self.planned_steps
    }

    /// The vehicle's state at the start of the current step.
    pub fn state(&self) -> &VehicleState {
        &self.state
    }

    /// The wind over the current step, world ENU, m/s.
    pub fn wind_mps(&self) -> Vector3<f64> {
        self.wind_mps
    }

    /// When the disturbance starts, s (the metrics split there).
    pub fn onset_s(&self) -> Option<f64> {
        self.wind.onset_s()
    }

    /// The vehicle model.
    pub fn model(&self) -> &Quadrotor {
        &self.model
    }

    /// Flies the current step with `actuation` and returns what was flown: the
    /// state at the step's start, the wrench the rotor thrusts give, the wind.
    /// The sample's reference and error are NaN: the caller knows the reference
    /// (the in-process loop at once, the plant node when its message arrives).
    pub fn step(&mut self, actuation: &Actuation) -> Sample {
        let t_s = self.t_s();
        let angles = EulerAngles::from_quaternion(&self.state.attitude);
        let wrench = self.model.mixer().wrench(&actuation.rotor_thrusts_n);
        let sample = Sample {
            t_s,
            reference_position_m: [f64::NAN; 3],
            position_m: self.state.position_m.into(),
            velocity_mps: self.state.velocity_mps.into(),
            attitude_rad: [angles.roll_rad, angles.pitch_rad, angles.yaw_rad],
            body_rates_radps: self.state.body_rates_radps.into(),
            thrust_n: wrench.thrust_n,
            moment_nm: wrench.moment_nm.into(),
            rotor_thrusts_n: actuation.rotor_thrusts_n,
            wind_mps: self.wind_mps.into(),
            error_m: f64::NAN,
            saturated: actuation.saturated,
            limits: actuation.limits,
            lyapunov: None,
        };
        self.state = self
            .model
            .step(&self.state, &actuation.rotor_thrusts_n, &self.wind_mps, self.dt_s);
        self.k += 1;
        self.wind_mps = self.wind.velocity_mps(self.t_s(), self.dt_s);
        sample
    }
}

/// One recorded step (all world ENU / body FLU, SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// Time at the start of the step, s.
    pub t_s: f64,
    /// Reference position, m.
    pub reference_position_m: [f64; 3],
    /// Vehicle position, m.
    pub position_m: [f64; 3],
    /// Vehicle velocity, m/s.
    pub velocity_mps: [f64; 3],
    /// Roll, pitch, yaw, rad.
    pub attitude_rad: [f64; 3],
    /// Body rates p, q, r, rad/s.
    pub body_rates_radps: [f64; 3],
    /// Collective thrust the rotors were commanded to give (after allocation), N.
    pub thrust_n: f64,
    /// Body moments commanded (after allocation), N m.
    pub moment_nm: [f64; 3],
    /// Per-rotor thrust commands, N.
    pub rotor_thrusts_n: [f64; 4],
    /// Wind velocity, m/s.
    pub wind_mps: [f64; 3],
    /// Norm of the position error, m.
    pub error_m: f64,
    /// Whether a limit cut the command: in-process `limits.any()`; from a
    /// `command` message, the sender's flag.
    pub saturated: bool,
    /// Which limits cut the command (rotor floor and ceiling, tilt limit, thrust
    /// boost cap).
    pub limits: BindingLimits,
    /// Lyapunov values x, y, z, roll, pitch, yaw (backstepping only).
    pub lyapunov: Option<[f64; 6]>,
}

impl Sample {
    /// Fills in the reference this step flew towards, and the error to it.
    pub fn with_reference(mut self, reference_position_m: [f64; 3]) -> Self {
        self.reference_position_m = reference_position_m;
        self.error_m = (Vector3::from(reference_position_m) - Vector3::from(self.position_m)).norm();
        self
    }

    /// The sample's numbers in the order of the columns of its CSV row, less the
    /// three per-axis error columns (they derive from the reference and the
    /// position): time, reference, position, velocity, attitude, body rates,
    /// thrust, moment, rotor thrusts, wind, error norm. The flags stand apart.
    pub fn values(&self) -> Vec<f64> {
        let mut v = vec![self.t_s];
        for a in [
            self.reference_position_m,
            self.position_m,
            self.velocity_mps,
            self.attitude_rad,
            self.body_rates_radps,
        ] {
            v.extend(a);
        }
        v.push(self.thrust_n);
        v.extend(self.moment_nm);
        v.extend(self.rotor_thrusts_n);
        v.extend(self.wind_mps);
        v.push(self.error_m);
        v
    }

    /// Tilt of the body z axis from vertical, rad, from the sample's roll and
    /// pitch. For Z-Y-X Euler angles body z is, before the yaw turns it about the
    /// vertical, (cos(roll) sin(pitch), -sin(roll), cos(roll) cos(pitch)); the
    /// atan2 of its horizontal and vertical parts stays accurate near level,
    /// where an arc cosine of the vertical part loses half its digits.
    pub fn tilt_rad(&self) -> f64 {
        let (roll, pitch) = (self.attitude_rad[0], self.attitude_rad[1]);
        let horizontal = (roll.cos() * pitch.sin()).hypot(roll.sin());
        horizontal.atan2(roll.cos() * pitch.cos())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_model::attitude::tilt_rad;
    use quad_model::Wind;

    #[test]
    fn a_sample_tilt_is_the_state_tilt() {
        let scenario = Scenario::paper();
        let model = Quadrotor::new(scenario.vehicle.clone()).expect("valid");
        let mut flight = Flight::new(&scenario, model, Wind::new(scenario.wind.clone()));
        // Roll the vehicle with an asymmetric thrust for a while.
        let hover = scenario.vehicle.hover_rotor_thrust_n();
        for _ in 0..200 {
            let before = *flight.state();
            let sample = flight.step(&Actuation {
                rotor_thrusts_n: [hover * 1.05, hover * 0.95, hover, hover],
                saturated: false,
                limits: BindingLimits::default(),
            });
            // The state's tilt is an arc cosine, good to about 1e-8 rad near level.
            assert!((sample.tilt_rad() - tilt_rad(&before.attitude)).abs() < 1e-7);
            assert_eq!(sample.position_m, <[f64; 3]>::from(before.position_m));
        }
        assert!(flight.state().attitude.angle() > 0.01, "the vehicle tilted");
        assert_eq!(flight.step_index(), 200);
    }

    #[test]
    fn the_wind_is_sampled_once_per_step_in_time_order() {
        let mut scenario = Scenario::paper();
        scenario.duration_s = 0.01;
        let model = Quadrotor::new(scenario.vehicle.clone()).expect("valid");
        let mut flight = Flight::new(&scenario, model, Wind::new(scenario.wind.clone()));
        let mut reference_wind = Wind::new(scenario.wind.clone());
        let hover = scenario.vehicle.hover_rotor_thrust_n();
        while !flight.is_over() {
            let expected = reference_wind.velocity_mps(flight.t_s(), scenario.dt_s);
            assert_eq!(flight.wind_mps(), expected);
            flight.step(&Actuation {
                rotor_thrusts_n: [hover; 4],
                saturated: false,
                limits: BindingLimits::default(),
            });
        }
        assert_eq!(flight.step_index(), 10);
    }
}
