//! What every controller shares: the measured flight state, the command, the
//! status, the `Controller` trait, and the map from a desired acceleration to
//! collective thrust and desired roll and pitch.

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use quad_model::attitude::{euler_rates_from_body_rates, EulerAngles};
use quad_model::validate::{in_range, in_range_open_min, ParamError};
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
    /// The geometric tracking controller on SE(3) (Lee, Leok & McClamroch 2010).
    Se3,
}

impl ControllerKind {
    /// Every controller, in a fixed order.
    pub const ALL: [Self; 4] = [Self::Pid, Self::Backstepping, Self::IntegralBackstepping, Self::Se3];

    /// The paper's three (its two laws and the PID it compares them with): what
    /// `quadsim compare` flies by default and the paper's figures show.
    pub const PAPER: [Self; 3] = [Self::Pid, Self::Backstepping, Self::IntegralBackstepping];

    /// The snake_case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pid => "pid",
            Self::Backstepping => "backstepping",
            Self::IntegralBackstepping => "integral_backstepping",
            Self::Se3 => "se3",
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
#[error("unknown controller `{0}`: expected one of pid, backstepping, integral_backstepping, se3")]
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

/// Which of the vehicle's limits cut what a control law asked for on one step.
///
/// A step is *saturated* when any of them bound ([`BindingLimits::any`]): the
/// command flown is then not the one the law computed, and the law's guarantees
/// (and its integrators) no longer describe the flight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct BindingLimits {
    /// A rotor was asked for less than 0 N: the law wanted less thrust (or more
    /// moment) than rotors that only push can give (a strong updraft, a fast descent).
    pub rotor_floor: bool,
    /// A rotor was asked for more than its maximum thrust.
    pub rotor_ceiling: bool,
    /// The horizontal acceleration the position loop asked for needed more tilt
    /// than `max_tilt_rad`, so it was scaled down (the direction kept).
    pub tilt: bool,
    /// The thrust law's tilt compensation `1 / (cos(phi) cos(theta))` was capped at
    /// `1 / MIN_TILT_COSINE`: the vehicle is tilted past 60 degrees and got less
    /// thrust than the altitude law asked for.
    pub thrust_boost: bool,
}

impl BindingLimits {
    /// True when any limit bound: the step is saturated.
    pub fn any(&self) -> bool {
        self.rotor_floor || self.rotor_ceiling || self.tilt || self.thrust_boost
    }
}

/// A controller's output for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Collective thrust and body moments the control law asked for (after the
    /// tilt limit and the thrust boost cap, before the rotor limits; the thrust
    /// may be negative: the rotors' floor is the mixer's to apply and report).
    pub requested: Wrench,
    /// Rotor thrusts within the limits, and the wrench they give.
    pub allocation: Allocation,
    /// Which limits bound on this step (the rotor ones as the allocation found them).
    pub limits: BindingLimits,
}

impl ControlOutput {
    /// True when any limit bound on this step.
    pub fn saturated(&self) -> bool {
        self.limits.any()
    }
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
    /// Whether any limit cut the last command (`limits.any()`).
    pub saturated: bool,
    /// Desired roll and pitch from the position loop (before any filter), rad.
    pub desired_roll_pitch_rad: [f64; 2],
    /// Which limits cut the last command.
    pub limits: BindingLimits,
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

/// The collective thrust the altitude law asks for, and what its cap cut.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CollectiveThrust {
    /// Thrust to command, N: `m (a_z + g) / max(c(phi) c(theta), MIN_TILT_COSINE)`.
    /// Negative when the law wants the vehicle pushed down: the rotors' floor is
    /// the mixer's to apply, so that it is seen and reported as a binding limit.
    pub(crate) thrust_n: f64,
    /// How much thrust the cap on the tilt compensation took away, N (>= 0).
    pub(crate) boost_cut_n: f64,
}

/// Collective thrust that gives the desired vertical acceleration `accel_z_mps2` at
/// the vehicle's current tilt: `u1 = m (a_z + g) / (c(phi) c(theta))` (eq. (20)'s
/// altitude law with `b4 = 1/m`), the cosine guarded by [`MIN_TILT_COSINE`]. Every
/// controller ends its altitude law here, so they differ in the desired
/// acceleration, not in this step.
pub(crate) fn collective_thrust_n(
    vehicle: &VehicleParams,
    accel_z_mps2: f64,
    angles: &EulerAngles,
) -> CollectiveThrust {
    let tilt_cosine = angles.roll_rad.cos() * angles.pitch_rad.cos();
    let vertical_n = vehicle.mass_kg * (accel_z_mps2 + vehicle.gravity_mps2);
    let thrust_n = vertical_n / tilt_cosine.max(MIN_TILT_COSINE);
    // Past the cap, the law asked for `vertical / cos`; where cos <= 0 (upside
    // down) no thrust gives the vertical acceleration, and all of it beyond the
    // capped value counts as cut.
    let boost_cut_n = if tilt_cosine < MIN_TILT_COSINE && vertical_n > 0.0 {
        if tilt_cosine > 0.0 {
            vertical_n / tilt_cosine - thrust_n
        } else {
            f64::INFINITY
        }
    } else {
        0.0
    };
    CollectiveThrust { thrust_n, boost_cut_n }
}

/// Anti-windup by conditional integration, the same rule for every controller
/// with integral action (docs/controllers.md): an integrator component is held on
/// a step when a limit cut, on the previous step, the demand it drives, in the
/// direction in which integrating its error would push that demand further.
///
/// Each integral enters its demand with a positive sign (PID: `+ki chi`; integral
/// backstepping: `+c_{i+1} lambda chi`), so integrating `e` moves the demand by
/// the sign of `e`; "further past the limit" is `e * cut > 0`, with `cut` what the
/// law asked for minus what it got. The demands are:
///
/// - x, y, z: the acceleration, cut by the tilt limit, a cone
///   `|a_xy| <= (a_z + g) tan(max_tilt)` (`cut` its world x and y parts): all
///   three are held while it binds, whatever the direction (a norm, not a box:
///   see `Integrators::integrate_position`); x and y are also held while a rotor
///   limit binds, because the horizontal acceleration goes through the attitude
///   and the thrust the rotors could not give;
/// - z: the collective thrust, cut by the rotor floor or ceiling and by the
///   thrust boost cap (the sign test);
/// - roll, pitch, yaw: the body moments, cut by the rotors (the mixer gives way on
///   yaw first).
///
/// The one-step delay is the sampled form of the rule: the limits of a step are
/// known only once its command is computed from the integrals.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct WindupGuard {
    position_cut: Vector3<f64>,
    attitude_cut: Vector3<f64>,
    hold_horizontal: bool,
}

impl WindupGuard {
    /// The guard for the next step from what this step's limits cut.
    pub(crate) fn after(
        tilt_cut_mps2: Vector2<f64>,
        thrust: &CollectiveThrust,
        requested: &Wrench,
        allocation: &Allocation,
    ) -> Self {
        // The mixer's achieved wrench is recomputed from the rotor thrusts when it
        // saturates, so axes it did not cut differ from the request by rounding:
        // such differences are not cuts.
        let cut = |asked: f64, got: f64| {
            let d = asked - got;
            if d.abs() <= 1e-9 * (1.0 + asked.abs()) {
                0.0
            } else {
                d
            }
        };
        let achieved = &allocation.achieved;
        Self {
            position_cut: Vector3::new(
                tilt_cut_mps2.x,
                tilt_cut_mps2.y,
                cut(requested.thrust_n, achieved.thrust_n) + thrust.boost_cut_n,
            ),
            attitude_cut: Vector3::new(
                cut(requested.moment_nm.x, achieved.moment_nm.x),
                cut(requested.moment_nm.y, achieved.moment_nm.y),
                cut(requested.moment_nm.z, achieved.moment_nm.z),
            ),
            hold_horizontal: allocation.rotor_floor || allocation.rotor_ceiling,
        }
    }
}

/// Which limits bound on a step, from what each stage of the law cut.
pub(crate) fn binding_limits(
    desired: &DesiredAttitude,
    thrust: &CollectiveThrust,
    allocation: &Allocation,
) -> BindingLimits {
    BindingLimits {
        rotor_floor: allocation.rotor_floor,
        rotor_ceiling: allocation.rotor_ceiling,
        tilt: desired.tilt_limited,
        thrust_boost: thrust.boost_cut_n > 0.0,
    }
}

/// The integrated position and attitude errors of a controller with integral
/// action, with their anti-windup: each component is clamped to its limit, and
/// held while a limit cuts its demand ([`WindupGuard`]). What a controller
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

    /// Adds `error dt_s` to the position integral, each component unless `guard`
    /// holds it, then clamps. Returns the integral's rate on this step (`error`
    /// where it ran, 0 where it was held, less where the clamp stopped it).
    pub(crate) fn integrate_position(&mut self, error: &Vector3<f64>, dt_s: f64, guard: &WindupGuard) -> Vector3<f64> {
        // The tilt limit is a cone on the whole acceleration demand,
        // |a_xy| <= (a_z + g) tan(max_tilt): x, y and z all enter it, so all three
        // are held while it binds, whatever the error's direction. An error
        // "against" the cut would shorten the demand back inside the cone, but on
        // a reference out of reach that only makes the integral absorb the part
        // of the demand the limit removes (and fly it once the limit lets go).
        let tilt_binds = guard.position_cut.xy() != Vector2::zeros();
        let hold_xy = guard.hold_horizontal || tilt_binds;
        let hold = [hold_xy, hold_xy, tilt_binds];
        integrate_clamped(
            &mut self.position_m_s,
            error,
            dt_s,
            &guard.position_cut,
            hold,
            [false, false, true],
            self.limit_position_m_s,
        )
    }

    /// Adds `error dt_s` to the attitude integral, each component unless `guard`
    /// holds it, then clamps. Returns the integral's rate, as
    /// [`integrate_position`](Self::integrate_position).
    pub(crate) fn integrate_attitude(&mut self, error: &Vector3<f64>, dt_s: f64, guard: &WindupGuard) -> Vector3<f64> {
        integrate_clamped(
            &mut self.attitude_rad_s,
            error,
            dt_s,
            &guard.attitude_cut,
            [false; 3],
            [true; 3],
            self.limit_attitude_rad_s,
        )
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

fn integrate_clamped(
    integral: &mut Vector3<f64>,
    error: &Vector3<f64>,
    dt_s: f64,
    cut: &Vector3<f64>,
    hold: [bool; 3],
    cut_per_axis: [bool; 3],
    limit: f64,
) -> Vector3<f64> {
    let mut rate = Vector3::zeros();
    for axis in 0..3 {
        // Integrating pushes the demand by the sign of the error: held when that
        // is the direction the limit cut (see `WindupGuard`).
        if hold[axis] || (cut_per_axis[axis] && error[axis] * cut[axis] > 0.0) {
            continue;
        }
        let before = integral[axis];
        let after = (before + error[axis] * dt_s).clamp(-limit, limit);
        integral[axis] = after;
        // The error itself unless the clamp stopped it (so that the law's terms
        // are those of before this anti-windup, bit for bit, when nothing binds).
        rate[axis] = if after == before + error[axis] * dt_s {
            error[axis]
        } else {
            (after - before) / dt_s
        };
    }
    rate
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

/// Largest `max_tilt_rad` a law accepts, rad (80 degrees).
pub const MAX_TILT_LIMIT_RAD: f64 = 1.4;

/// Checks a law's `max_tilt_rad` (the limit [`desired_attitude`] applies):
/// positive and at most [`MAX_TILT_LIMIT_RAD`]. One check for every law, so
/// that a tilt limit a gains file gives one law is accepted by all of them.
pub(crate) fn validate_max_tilt(max_tilt_rad: f64) -> Result<(), ParamError> {
    in_range_open_min("max_tilt_rad", max_tilt_rad, 0.0, MAX_TILT_LIMIT_RAD)
}

/// Desired roll and pitch that point the thrust along a desired acceleration, and
/// whether the tilt limit cut that acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesiredAttitude {
    /// Desired roll, rad.
    pub roll_rad: f64,
    /// Desired pitch, rad.
    pub pitch_rad: f64,
    /// True when the horizontal acceleration asked for needed more tilt than the
    /// limit and was scaled down to it.
    pub tilt_limited: bool,
    /// Horizontal acceleration asked for minus the one kept, world x and y, m/s^2
    /// (zero when the limit did not bind).
    pub tilt_cut_mps2: Vector2<f64>,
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
pub fn desired_attitude(
    acceleration_mps2: &Vector3<f64>,
    gravity_mps2: f64,
    yaw_rad: f64,
    max_tilt_rad: f64,
    min_vertical_mps2: f64,
) -> DesiredAttitude {
    let fz = (acceleration_mps2.z + gravity_mps2).max(min_vertical_mps2);
    let asked = acceleration_mps2.xy();
    let mut horizontal = asked;
    let limit = fz * max_tilt_rad.tan();
    let norm = horizontal.norm();
    let tilt_limited = norm > limit;
    if tilt_limited {
        horizontal *= limit / norm;
    }
    let (s, c) = yaw_rad.sin_cos();
    let forward = c * horizontal.x + s * horizontal.y;
    let left = s * horizontal.x - c * horizontal.y;
    let pitch = forward.atan2(fz);
    let roll = left.atan2((forward * forward + fz * fz).sqrt());
    DesiredAttitude {
        roll_rad: roll,
        pitch_rad: pitch,
        tilt_limited,
        tilt_cut_mps2: asked - horizontal,
    }
}

/// [`desired_attitude`]'s roll and pitch only.
pub fn desired_roll_pitch(
    acceleration_mps2: &Vector3<f64>,
    gravity_mps2: f64,
    yaw_rad: f64,
    max_tilt_rad: f64,
    min_vertical_mps2: f64,
) -> (f64, f64) {
    let d = desired_attitude(
        acceleration_mps2,
        gravity_mps2,
        yaw_rad,
        max_tilt_rad,
        min_vertical_mps2,
    );
    (d.roll_rad, d.pitch_rad)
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
    fn tilt_is_limited_and_says_so() {
        let d = desired_attitude(&Vector3::new(100.0, 0.0, 0.0), 9.81, 0.0, 0.5, 1.0);
        assert!((d.pitch_rad - 0.5).abs() < 1e-12 && d.roll_rad.abs() < 1e-12);
        assert!(d.tilt_limited);
        // What was cut: 100 m/s^2 asked, g tan(0.5) kept.
        assert!((d.tilt_cut_mps2.x - (100.0 - 9.81 * 0.5_f64.tan())).abs() < 1e-9);
        let inside = desired_attitude(&Vector3::new(1.0, -1.0, 0.0), 9.81, 0.3, 0.5, 1.0);
        assert!(!inside.tilt_limited && inside.tilt_cut_mps2 == Vector2::zeros());
    }

    #[test]
    fn the_thrust_law_leaves_the_floor_to_the_rotors_and_reports_its_cap() {
        let vehicle = VehicleParams::default();
        let level = EulerAngles::default();
        // Asked to accelerate down faster than gravity: a negative request, not 0 N.
        let down = collective_thrust_n(&vehicle, -15.0, &level);
        assert!((down.thrust_n - 2.0 * (-15.0 + 9.81)).abs() < 1e-12);
        assert_eq!(down.boost_cut_n, 0.0);
        // At 70 degrees of roll the compensation is capped at 2x.
        let tilted = EulerAngles {
            roll_rad: 70f64.to_radians(),
            ..EulerAngles::default()
        };
        let capped = collective_thrust_n(&vehicle, 0.0, &tilted);
        let weight = 2.0 * 9.81;
        assert!((capped.thrust_n - 2.0 * weight).abs() < 1e-9);
        assert!((capped.boost_cut_n - (weight / 70f64.to_radians().cos() - 2.0 * weight)).abs() < 1e-9);
    }

    #[test]
    fn integrators_are_held_while_their_limit_binds() {
        let error = Vector3::new(1.0, 1.0, 1.0);
        // A box limit (thrust, moments): held only where integrating pushes the
        // demand further past it. z: cut upward, error upward: held. Roll: not
        // cut. Pitch: cut downward, error upward: integrating unwinds it.
        let mut integrators = Integrators::new(10.0, 10.0);
        let boxes = WindupGuard {
            position_cut: Vector3::new(0.0, 0.0, 2.0),
            attitude_cut: Vector3::new(0.0, -0.5, 0.3),
            hold_horizontal: false,
        };
        let rate = integrators.integrate_position(&error, 0.1, &boxes);
        assert_eq!(integrators.position_m_s, Vector3::new(0.1, 0.1, 0.0));
        assert_eq!(
            rate,
            Vector3::new(1.0, 1.0, 0.0),
            "the rate the law uses is 0 where held"
        );
        integrators.integrate_attitude(&error, 0.1, &boxes);
        assert_eq!(integrators.attitude_rad_s, Vector3::new(0.1, 0.1, 0.0));
        integrators.integrate_position(&-error, 0.1, &boxes);
        assert_eq!(integrators.position_m_s.z, -0.1, "an error against the cut unwinds");

        // The tilt cone: x, y and z held whatever the error's direction.
        let mut integrators = Integrators::new(10.0, 10.0);
        let tilt = WindupGuard {
            position_cut: Vector3::new(1.0, -0.5, 0.0),
            ..WindupGuard::default()
        };
        for e in [error, -error] {
            assert_eq!(integrators.integrate_position(&e, 0.1, &tilt), Vector3::zeros());
        }
        assert_eq!(integrators.position_m_s, Vector3::zeros());

        // The rotors: x and y held, z by its own sign test only.
        let rotors = WindupGuard {
            hold_horizontal: true,
            ..WindupGuard::default()
        };
        integrators.integrate_position(&error, 0.1, &rotors);
        assert_eq!(integrators.position_m_s, Vector3::new(0.0, 0.0, 0.1));

        // The clamp stops an integral: the rate is what it moved.
        let mut integrators = Integrators::new(0.15, 10.0);
        integrators.integrate_position(&error, 0.1, &WindupGuard::default());
        let rate = integrators.integrate_position(&error, 0.1, &WindupGuard::default());
        assert!((rate.x - 0.5).abs() < 1e-12, "{rate:?}");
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
