//! What every controller shares: the measured flight state, the command, the
//! status, the `Controller` trait, and the map from a desired acceleration to
//! collective thrust and desired roll and pitch.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use quad_model::attitude::{euler_rates_from_body_rates, EulerAngles};
use quad_model::validate::{in_range, ParamError};
use quad_model::{Allocation, VehicleParams, VehicleState, Wrench};

use crate::trajectory::Reference;

/// What a controller measures: the contents of an odometry message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightState {
    /// Position, world ENU (`odom`), m.
    pub position_m: Vector3<f64>,
    /// Velocity, world ENU, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Attitude, body (FLU, `base_link`) to world.
    pub attitude: UnitQuaternion<f64>,
    /// Body angular velocity [p, q, r], rad/s.
    pub body_rates_radps: Vector3<f64>,
}

impl From<&VehicleState> for FlightState {
    fn from(s: &VehicleState) -> Self {
        Self {
            position_m: s.position_m,
            velocity_mps: s.velocity_mps,
            attitude: s.attitude,
            body_rates_radps: s.body_rates_radps,
        }
    }
}

impl FlightState {
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.position_m.iter().all(|v| v.is_finite())
            && self.velocity_mps.iter().all(|v| v.is_finite())
            && self.attitude.coords.iter().all(|v| v.is_finite())
            && self.body_rates_radps.iter().all(|v| v.is_finite())
    }
}

/// Which controller: the names used in YAML, on the command line and in the
/// ROS 2 `controller_type` parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Cascaded PID baseline.
    Pid,
    /// The paper's backstepping laws (20), corrected, with a position outer loop.
    Backstepping,
    /// Backstepping with integral action (Bouabdallah & Siegwart 2007).
    IntegralBackstepping,
}

impl ControllerKind {
    /// Every controller, in a fixed order.
    pub const ALL: [Self; 3] = [Self::Pid, Self::Backstepping, Self::IntegralBackstepping];

    /// The snake_case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pid => "pid",
            Self::Backstepping => "backstepping",
            Self::IntegralBackstepping => "integral_backstepping",
        }
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A name that is not a controller.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown controller `{0}`: expected one of pid, backstepping, integral_backstepping")]
pub struct UnknownController(pub String);

impl std::str::FromStr for ControllerKind {
    type Err = UnknownController;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| UnknownController(s.to_owned()))
    }
}

/// Why a controller refused to compute a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A NaN or infinity in the measured state.
    #[error("non-finite flight state")]
    NonFiniteState,
    /// A NaN or infinity in the reference.
    #[error("non-finite reference")]
    NonFiniteReference,
    /// The step size is not a positive finite number.
    #[error("invalid time step {0} s")]
    InvalidTimeStep(f64),
}

/// A controller's output for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Collective thrust and body moments the control law asked for.
    pub requested: Wrench,
    /// Rotor thrusts within the limits, and the wrench they give.
    pub allocation: Allocation,
}

/// Telemetry of the last step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerStatus {
    /// Reference minus measured position, world ENU, m.
    pub position_error_m: Vector3<f64>,
    /// Reference minus measured [roll, pitch, yaw], rad (yaw wrapped to [-pi, pi]).
    pub attitude_error_rad: Vector3<f64>,
    /// Lyapunov function of each backstepping subsystem: x, y, z (altitude), roll,
    /// pitch, yaw. `None` for controllers without one (PID).
    pub lyapunov: Option<[f64; 6]>,
    /// Whether the last command had to be changed to fit the rotor limits.
    pub saturated: bool,
    /// Desired roll and pitch from the position loop (before any filter), rad.
    pub desired_roll_pitch_rad: [f64; 2],
}

/// What one controller hands to the next when they are swapped mid-flight: the
/// integrated errors. With the default gains a PID's `ki chi` and integral
/// backstepping's `c_{i+1} lambda chi` are equal term by term (docs/controllers.md),
/// so handing `chi` over keeps the disturbance estimate and the swap is bumpless.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Handover {
    /// Integrated x, y, z position error, m s.
    pub position_integral_m_s: Vector3<f64>,
    /// Integrated roll, pitch, yaw error, rad s.
    pub attitude_integral_rad_s: Vector3<f64>,
}

/// One small contract for every controller: state, reference and dt in, command out.
pub trait Controller {
    /// Which controller this is.
    fn kind(&self) -> ControllerKind;
    /// Computes the command for the current state; `dt_s` is the time since the
    /// previous call (the controller's integrators and filters advance by it).
    fn update(&mut self, state: &FlightState, reference: &Reference, dt_s: f64) -> Result<ControlOutput, ControlError>;
    /// Forgets integrators and filters.
    fn reset(&mut self);
    /// Telemetry of the last successful update.
    fn status(&self) -> ControllerStatus;
    /// The state to hand to a successor (see [`Handover`]).
    fn handover(&self) -> Handover {
        Handover::default()
    }
    /// Takes over from a predecessor (integrators clamped to this controller's limits).
    fn take_over(&mut self, _from: &Handover) {}
}

/// Checks the inputs every controller needs finite.
pub(crate) fn check_inputs(state: &FlightState, reference: &Reference, dt_s: f64) -> Result<(), ControlError> {
    if !state.is_finite() {
        return Err(ControlError::NonFiniteState);
    }
    if !reference.is_finite() {
        return Err(ControlError::NonFiniteReference);
    }
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(ControlError::InvalidTimeStep(dt_s));
    }
    Ok(())
}

/// Euler angles and Euler-angle rates of a flight state, with the rate map's
/// singularity at pitch +-90 degrees guarded: there the rates fall back to the body
/// rates (a controller only gets there if it has already lost the vehicle).
pub(crate) fn euler_state(state: &FlightState) -> (EulerAngles, Vector3<f64>) {
    let angles = EulerAngles::from_quaternion(&state.attitude);
    let rates = euler_rates_from_body_rates(angles, &state.body_rates_radps).unwrap_or(state.body_rates_radps);
    (angles, rates)
}

/// Smallest `cos(phi) cos(theta)` a thrust law divides by: guards the singularity
/// of eq. (20)'s `u1 = ... / (b4 c(phi) c(theta))` when the vehicle tilts toward
/// 90 degrees (at most a 2x thrust boost, reached at 60 degrees of tilt).
pub const MIN_TILT_COSINE: f64 = 0.5;

/// Collective thrust that gives the desired vertical acceleration `accel_z_mps2` at
/// the vehicle's current tilt: `u1 = m (a_z + g) / (c(phi) c(theta))` (eq. (20)'s
/// altitude law with `b4 = 1/m`), the cosine guarded by [`MIN_TILT_COSINE`] and the
/// thrust never negative (rotors only push). Every controller ends its altitude law
/// here, so they differ in the desired acceleration, not in this step.
pub(crate) fn collective_thrust_n(vehicle: &VehicleParams, accel_z_mps2: f64, angles: &EulerAngles) -> f64 {
    let tilt_cosine = (angles.roll_rad.cos() * angles.pitch_rad.cos()).max(MIN_TILT_COSINE);
    (vehicle.mass_kg * (accel_z_mps2 + vehicle.gravity_mps2) / tilt_cosine).max(0.0)
}

/// The integrated position and attitude errors of a controller with integral
/// action, with their anti-windup: each component is clamped to its limit, and
/// nothing is integrated on a step after the rotors saturated. What a controller
/// hands over ([`Handover`]) and takes over, clamped to its own limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Integrators {
    /// Integrated x, y, z position error, m s.
    pub(crate) position_m_s: Vector3<f64>,
    /// Integrated roll, pitch, yaw error, rad s.
    pub(crate) attitude_rad_s: Vector3<f64>,
    limit_position_m_s: f64,
    limit_attitude_rad_s: f64,
}

impl Integrators {
    /// Zero integrals with these clamps (clamps of zero: no integral action).
    pub(crate) fn new(limit_position_m_s: f64, limit_attitude_rad_s: f64) -> Self {
        Self {
            position_m_s: Vector3::zeros(),
            attitude_rad_s: Vector3::zeros(),
            limit_position_m_s,
            limit_attitude_rad_s,
        }
    }

    /// Checks the clamps, under the names every gain section gives them.
    pub(crate) fn validate_limits(limit_position_m_s: f64, limit_attitude_rad_s: f64) -> Result<(), ParamError> {
        in_range("integral_limit_position_m_s", limit_position_m_s, 0.0, 1000.0)?;
        in_range("integral_limit_attitude_rad_s", limit_attitude_rad_s, 0.0, 1000.0)
    }

    /// Adds `error dt_s` to the position integral unless `saturated`, then clamps.
    pub(crate) fn integrate_position(&mut self, error: &Vector3<f64>, dt_s: f64, saturated: bool) {
        integrate_clamped(&mut self.position_m_s, error, dt_s, saturated, self.limit_position_m_s);
    }

    /// Adds `error dt_s` to the attitude integral unless `saturated`, then clamps.
    pub(crate) fn integrate_attitude(&mut self, error: &Vector3<f64>, dt_s: f64, saturated: bool) {
        integrate_clamped(
            &mut self.attitude_rad_s,
            error,
            dt_s,
            saturated,
            self.limit_attitude_rad_s,
        );
    }

    /// Back to zero (the clamps stay).
    pub(crate) fn clear(&mut self) {
        self.position_m_s = Vector3::zeros();
        self.attitude_rad_s = Vector3::zeros();
    }

    /// The integrals, for a successor.
    pub(crate) fn handover(&self) -> Handover {
        Handover {
            position_integral_m_s: self.position_m_s,
            attitude_integral_rad_s: self.attitude_rad_s,
        }
    }

    /// A predecessor's integrals, clamped to these limits.
    pub(crate) fn take_over(&mut self, from: &Handover) {
        let (lp, la) = (self.limit_position_m_s, self.limit_attitude_rad_s);
        self.position_m_s = from.position_integral_m_s.map(|v| v.clamp(-lp, lp));
        self.attitude_rad_s = from.attitude_integral_rad_s.map(|v| v.clamp(-la, la));
    }
}

fn integrate_clamped(integral: &mut Vector3<f64>, error: &Vector3<f64>, dt_s: f64, saturated: bool, limit: f64) {
    if !saturated {
        *integral += error * dt_s;
    }
    *integral = integral.map(|v| v.clamp(-limit, limit));
}

/// Wraps an angle to [-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w < -std::f64::consts::PI {
        w + std::f64::consts::TAU
    } else {
        w
    }
}

/// Desired roll and pitch that point the thrust along a desired acceleration.
///
/// The paper has no position loop: its laws (20) control roll, pitch, yaw and
/// altitude only. From the corrected eq. (6), with `f = a_des + g e_z` the specific
/// thrust and `u1/m` its magnitude along body z:
/// `cos(psi) f_x + sin(psi) f_y = (u1/m) c(phi) s(theta)`,
/// `sin(psi) f_x - cos(psi) f_y = (u1/m) s(phi)`, `f_z = (u1/m) c(phi) c(theta)`, hence
/// `theta_d = atan2(c(psi) f_x + s(psi) f_y, f_z)` and
/// `phi_d = atan2(s(psi) f_x - c(psi) f_y, sqrt((c(psi) f_x + s(psi) f_y)^2 + f_z^2))`.
/// The horizontal part is limited so the tilt stays below `max_tilt_rad`, and `f_z`
/// is kept above `min_vertical_mps2` (the vehicle never aims its thrust downward).
pub fn desired_roll_pitch(
    acceleration_mps2: &Vector3<f64>,
    gravity_mps2: f64,
    yaw_rad: f64,
    max_tilt_rad: f64,
    min_vertical_mps2: f64,
) -> (f64, f64) {
    let fz = (acceleration_mps2.z + gravity_mps2).max(min_vertical_mps2);
    let mut horizontal = acceleration_mps2.xy();
    let limit = fz * max_tilt_rad.tan();
    let norm = horizontal.norm();
    if norm > limit {
        horizontal *= limit / norm;
    }
    let (s, c) = yaw_rad.sin_cos();
    let forward = c * horizontal.x + s * horizontal.y;
    let left = s * horizontal.x - c * horizontal.y;
    let pitch = forward.atan2(fz);
    let roll = left.atan2((forward * forward + fz * fz).sqrt());
    (roll, pitch)
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_model::attitude::rotation_matrix_eq4;

    #[test]
    fn desired_attitude_points_thrust_along_the_desired_acceleration() {
        let g = 9.81;
        for (ax, ay, az, yaw) in [(1.0, 0.0, 0.0, 0.0), (0.5, -2.0, 1.0, 0.7), (-1.5, 1.0, -2.0, -2.5)] {
            let a = Vector3::new(ax, ay, az);
            let (roll, pitch) = desired_roll_pitch(&a, g, yaw, 1.0, 1.0);
            let r = rotation_matrix_eq4(EulerAngles {
                roll_rad: roll,
                pitch_rad: pitch,
                yaw_rad: yaw,
            });
            let thrust_dir = r.column(2).into_owned();
            let f = (a + Vector3::new(0.0, 0.0, g)).normalize();
            assert!((thrust_dir - f).norm() < 1e-12, "{thrust_dir:?} vs {f:?}");
        }
    }

    #[test]
    fn tilt_is_limited() {
        let (roll, pitch) = desired_roll_pitch(&Vector3::new(100.0, 0.0, 0.0), 9.81, 0.0, 0.5, 1.0);
        assert!((pitch - 0.5).abs() < 1e-12 && roll.abs() < 1e-12);
    }

    #[test]
    fn controller_names_round_trip_and_unknown_is_refused() {
        for k in ControllerKind::ALL {
            assert_eq!(k.as_str().parse::<ControllerKind>(), Ok(k));
        }
        assert!("lqr".parse::<ControllerKind>().is_err());
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        for a in [-10.0, -3.2, 0.0, 3.2, 7.0, std::f64::consts::PI] {
            let w = wrap_angle(a);
            assert!((-std::f64::consts::PI..=std::f64::consts::PI).contains(&w));
            assert!(
                ((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || ((a - w) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9
            );
        }
    }
}
