//! The geometric tracking controller on SE(3) of Lee, Leok and McClamroch
//! (*Geometric tracking control of a quadrotor UAV on SE(3)*, IEEE CDC 2010):
//! the baseline that RotorPy (`SE3Control`) and RotorS fly. No Euler angles: the
//! attitude error is measured on the rotation group, so there is no singularity
//! at any attitude. In this project's frames (world ENU, z up; body FLU, thrust
//! along +z; REP-103), so the paper's NED signs flip:
//!
//! ```text
//! e_x = x - x_d,  e_v = v - v_d                                   (Lee eq. 6, 7)
//! F_d = m (-k_x e_x - k_v e_v + a_d + g e_3)                      (Lee eq. 12, z up)
//! f   = F_d . R e_3                                               (Lee eq. 15)
//! b_3d = F_d / |F_d|,  b_2d = b_3d x b_1c / |b_3d x b_1c|,  b_1d = b_2d x b_3d,
//!     b_1c = (cos psi_d, sin psi_d, 0)                            (Lee eq. 13, 14 as RotorPy)
//! e_R = (R_d^T R - R^T R_d)^v / 2,  e_W = W - W_d                 (Lee eq. 10, 11)
//! M   = J (-k_R e_R - k_W e_W) + W x J W                          (Lee eq. 16, see below)
//! ```
//!
//! Deviations from the paper, all as RotorPy 3.0.0's `SE3Control` makes them, so
//! the cross-check (tests/crosscheck) compares like with like:
//!
//! - eq. (11), (16): the desired body rate is `W_d = (0, 0, psi_d')` and its
//!   derivative is taken as zero, so `e_W = W - W_d` and the feed-forward term
//!   `-J (W^ R^T R_d W_d - R^T R_d W_d')` is left out (it needs the reference's
//!   jerk and snap through the desired attitude);
//! - eq. (14): `b_2d` from `b_3d x b_1c`, then `b_1d = b_2d x b_3d` (the paper
//!   projects `b_1c` onto the plane normal to `b_3d`; the two are the same frame);
//! - eq. (16): the gains `k_R`, `k_W` are per unit inertia and per axis
//!   (`M = J (...)`), as the PID's attitude gains are here.
//!
//! Shared with the other laws: the tilt limit on the desired acceleration (the
//! paper has none), the mixer's allocation and its limits. With the default gains
//! the linearised loops have the poles of plain backstepping
//! ([`Se3Gains::matching`]), so the comparison is of the laws, not of the tuning.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use quad_model::attitude::EulerAngles;
use quad_model::validate::{all_in_range_open_min, ParamError};
use quad_model::{Mixer, VehicleParams, Wrench};

use crate::backstepping::BacksteppingGains;
use crate::common::{
    check_inputs, desired_attitude, validate_max_tilt, wrap_angle, BindingLimits, ControlError, ControlOutput,
    Controller, ControllerKind, ControllerStatus, FlightState,
};
use crate::pid::{matched_kd, matched_kp};
use crate::trajectory::Reference;

/// Gains of the SE(3) controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Se3Gains {
    /// `k_x` on the x, y, z position error, per unit mass, 1/s^2.
    pub position_kp: [f64; 3],
    /// `k_v` on the x, y, z velocity error, per unit mass, 1/s.
    pub position_kd: [f64; 3],
    /// `k_R` on the attitude error about body x, y, z, per unit inertia, 1/s^2.
    pub attitude_kp: [f64; 3],
    /// `k_W` on the body-rate error, per unit inertia, 1/s.
    pub attitude_kd: [f64; 3],
    /// Largest tilt the position loop may ask for, rad (as the other laws).
    pub max_tilt_rad: f64,
}

impl Default for Se3Gains {
    /// The gains with plain backstepping's linearised poles.
    fn default() -> Self {
        Self::matching(&BacksteppingGains::default())
    }
}

impl Se3Gains {
    /// Gains whose linearised loops (about hover, each axis a double integrator
    /// `s^2 + k_d s + k_p`) have the poles of plain backstepping with `b`:
    /// `k_p = 1 + c_i c_{i+1}`, `k_d = c_i + c_{i+1}` (docs/controllers.md).
    pub fn matching(b: &BacksteppingGains) -> Self {
        Self {
            position_kp: matched_kp(b.position, b.velocity, [0.0; 3]),
            position_kd: matched_kd(b.position, b.velocity),
            attitude_kp: matched_kp(b.attitude, b.rate, [0.0; 3]),
            attitude_kd: matched_kd(b.attitude, b.rate),
            max_tilt_rad: b.max_tilt_rad,
        }
    }

    /// Checks ranges: every gain positive (Lee et al.'s condition for the
    /// exponential stability of their Proposition 3 asks positive gains, and
    /// `k_R`, `k_W` large enough against the initial attitude error; the ranges
    /// here keep them positive and finite).
    pub fn validate(&self) -> Result<(), ParamError> {
        all_in_range_open_min("position_kp", &self.position_kp, 0.0, 1.0e5)?;
        all_in_range_open_min("position_kd", &self.position_kd, 0.0, 1.0e5)?;
        all_in_range_open_min("attitude_kp", &self.attitude_kp, 0.0, 1.0e5)?;
        all_in_range_open_min("attitude_kd", &self.attitude_kd, 0.0, 1.0e5)?;
        validate_max_tilt(self.max_tilt_rad)
    }
}

/// The inverse of the hat map: the vector of a skew-symmetric matrix.
fn vee(s: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(-s[(1, 2)], s[(0, 2)], -s[(0, 1)])
}

/// What the SE(3) law asks for on one step, before any limit of the rotors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Se3Command {
    /// Collective thrust `f = F_d . R e_3`, N (negative when the vehicle points
    /// away from the force it needs; the rotors' floor is the mixer's).
    pub thrust_n: f64,
    /// Body moments `M`, N m.
    pub moment_nm: Vector3<f64>,
    /// The desired attitude `R_d` (body to world).
    pub desired_rotation: Matrix3<f64>,
    /// The attitude error `e_R`.
    pub attitude_error: Vector3<f64>,
    /// Whether the tilt limit cut the desired acceleration.
    pub tilt_limited: bool,
}

/// The law itself, a pure function: thrust and moments for a state and a
/// reference (the tilt limit applied to the desired acceleration).
pub fn se3_command(
    gains: &Se3Gains,
    vehicle: &VehicleParams,
    state: &FlightState,
    reference: &Reference,
) -> Se3Command {
    let g = vehicle.gravity_mps2;
    let kp = Vector3::from(gains.position_kp);
    let kd = Vector3::from(gains.position_kd);
    let e_x = state.position_m - reference.position_m;
    let e_v = state.velocity_mps - reference.velocity_mps;
    let accel = -kp.component_mul(&e_x) - kd.component_mul(&e_v) + reference.acceleration_mps2;
    // The tilt limit (not in the paper): the horizontal part scaled down, as for
    // every law here (`desired_attitude`); the vertical part kept above 0.2 g.
    let limited = desired_attitude(&accel, g, reference.yaw_rad, gains.max_tilt_rad, 0.2 * g);
    let horizontal = accel.xy() - limited.tilt_cut_mps2;
    // The thrust is the whole force along body z, negative if need be (the
    // rotors' floor is the mixer's to apply and report, as for the other laws);
    // the desired thrust axis keeps a vertical part of at least 0.2 g, so that a
    // demand to be pushed down (an updraft) does not turn the vehicle over.
    // RotorPy's `SE3Control` has neither guard: where neither acts (every state
    // of the cross-check) the two are the same law.
    let force = vehicle.mass_kg * Vector3::new(horizontal.x, horizontal.y, accel.z + g);
    let r = state.attitude.to_rotation_matrix().into_inner();
    let b3 = r.column(2).into_owned();
    let thrust_n = force.dot(&b3);
    let b3_d = Vector3::new(horizontal.x, horizontal.y, (accel.z + g).max(0.2 * g)).normalize();
    let (s, c) = reference.yaw_rad.sin_cos();
    let b1_c = Vector3::new(c, s, 0.0);
    let b2_d = b3_d.cross(&b1_c).normalize();
    let b1_d = b2_d.cross(&b3_d);
    let r_d = Matrix3::from_columns(&[b1_d, b2_d, b3_d]);
    let attitude_error = vee(&(0.5 * (r_d.transpose() * r - r.transpose() * r_d)));
    let w = state.body_rates_radps;
    let rate_error = w - Vector3::new(0.0, 0.0, reference.yaw_rate_radps);
    let inertia = Matrix3::from_diagonal(&Vector3::from(vehicle.inertia_kg_m2));
    let angular = -Vector3::from(gains.attitude_kp).component_mul(&attitude_error)
        - Vector3::from(gains.attitude_kd).component_mul(&rate_error);
    let moment_nm = inertia * angular + w.cross(&(inertia * w));
    Se3Command {
        thrust_n,
        moment_nm,
        desired_rotation: r_d,
        attitude_error,
        tilt_limited: limited.tilt_limited,
    }
}

/// The SE(3) controller behind the [`Controller`] trait.
#[derive(Debug, Clone)]
pub struct Se3Controller {
    gains: Se3Gains,
    vehicle: VehicleParams,
    mixer: Mixer,
    status: ControllerStatus,
}

impl Se3Controller {
    /// An SE(3) controller for the nominal vehicle `vehicle`.
    pub fn new(gains: Se3Gains, vehicle: &VehicleParams) -> Result<Self, ParamError> {
        gains.validate()?;
        Ok(Self {
            gains,
            vehicle: vehicle.clone(),
            mixer: Mixer::new(vehicle),
            status: ControllerStatus::default(),
        })
    }

    /// The gains in use.
    pub fn gains(&self) -> &Se3Gains {
        &self.gains
    }
}

impl Controller for Se3Controller {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Se3
    }

    fn update(&mut self, state: &FlightState, reference: &Reference, dt_s: f64) -> Result<ControlOutput, ControlError> {
        check_inputs(state, reference, dt_s)?;
        let command = se3_command(&self.gains, &self.vehicle, state, reference);
        let requested = Wrench {
            thrust_n: command.thrust_n,
            moment_nm: command.moment_nm,
        };
        let allocation = self.mixer.allocate(&requested);
        let limits = BindingLimits {
            rotor_floor: allocation.rotor_floor,
            rotor_ceiling: allocation.rotor_ceiling,
            tilt: command.tilt_limited,
            // The thrust is a projection, never boosted: no cap to bind.
            thrust_boost: false,
        };
        let desired = EulerAngles::from_quaternion(&UnitQuaternion::from_rotation_matrix(
            &Rotation3::from_matrix_unchecked(command.desired_rotation),
        ));
        let angles = EulerAngles::from_quaternion(&state.attitude);
        let mut attitude_error = Vector3::new(
            desired.roll_rad - angles.roll_rad,
            desired.pitch_rad - angles.pitch_rad,
            reference.yaw_rad - angles.yaw_rad,
        );
        attitude_error.z = wrap_angle(attitude_error.z);
        self.status = ControllerStatus {
            position_error_m: reference.position_m - state.position_m,
            attitude_error_rad: attitude_error,
            lyapunov: None,
            saturated: limits.any(),
            desired_roll_pitch_rad: [desired.roll_rad, desired.pitch_rad],
            limits,
        };
        Ok(ControlOutput {
            requested,
            allocation,
            limits,
        })
    }

    fn reset(&mut self) {
        self.status = ControllerStatus::default();
    }

    fn status(&self) -> ControllerStatus {
        self.status
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hover_state(vehicle: &VehicleParams) -> FlightState {
        FlightState::from(&quad_model::VehicleState::hover(
            vehicle,
            Vector3::new(0.0, 0.0, 1.0),
            0.3,
        ))
    }

    /// The default vehicle (and the law's command for it) hovering at 1 m with
    /// heading 0.3 rad, on a still reference at the same point with heading
    /// `reference_yaw_rad`.
    fn command_at_hover(reference_yaw_rad: f64) -> (VehicleParams, Se3Command) {
        let vehicle = VehicleParams::default();
        let reference = Reference::hold(Vector3::new(0.0, 0.0, 1.0), reference_yaw_rad);
        let command = se3_command(&Se3Gains::default(), &vehicle, &hover_state(&vehicle), &reference);
        (vehicle, command)
    }

    #[test]
    fn hover_on_the_reference_asks_for_the_weight_and_no_moment() {
        let (vehicle, c) = command_at_hover(0.3);
        assert!((c.thrust_n - vehicle.mass_kg * vehicle.gravity_mps2).abs() < 1e-12);
        assert!(c.moment_nm.norm() < 1e-12, "{:?}", c.moment_nm);
        assert!(c.attitude_error.norm() < 1e-12);
    }

    #[test]
    fn a_yaw_error_gives_a_yaw_moment_toward_the_reference() {
        // The reference heading is 0.1 rad further counter-clockwise: a positive moment about z.
        let (vehicle, c) = command_at_hover(0.4);
        assert!(c.moment_nm.z > 0.0 && c.moment_nm.x.abs() < 1e-12 && c.moment_nm.y.abs() < 1e-12);
        // Small angles: e_R about z is -sin(0.1), the moment J_z k_R sin(0.1).
        let expected = vehicle.inertia_kg_m2[2] * Se3Gains::default().attitude_kp[2] * 0.1f64.sin();
        assert!(
            (c.moment_nm.z - expected).abs() < 1e-12,
            "{} vs {expected}",
            c.moment_nm.z
        );
    }

    #[test]
    fn a_position_error_east_tilts_the_desired_thrust_west_and_is_tilt_limited_when_large() {
        let vehicle = VehicleParams::default();
        let mut state = hover_state(&vehicle);
        state.position_m.x = 0.1;
        let reference = Reference::hold(Vector3::new(0.0, 0.0, 1.0), 0.3);
        let c = se3_command(&Se3Gains::default(), &vehicle, &state, &reference);
        assert!(c.desired_rotation.column(2).x < 0.0 && !c.tilt_limited);
        state.position_m.x = 10.0;
        let far = se3_command(&Se3Gains::default(), &vehicle, &state, &reference);
        assert!(far.tilt_limited);
        let tilt = far.desired_rotation[(2, 2)].acos();
        assert!((tilt - 0.6).abs() < 1e-9, "{tilt}");
    }

    #[test]
    fn upside_down_the_law_stays_finite_and_asks_to_turn_back() {
        let vehicle = VehicleParams::default();
        let mut state = hover_state(&vehicle);
        state.attitude = UnitQuaternion::from_euler_angles(3.0, 0.0, 0.0);
        let reference = Reference::hold(Vector3::new(0.0, 0.0, 1.0), 0.0);
        let mut controller = Se3Controller::new(Se3Gains::default(), &vehicle).expect("valid");
        let out = controller.update(&state, &reference, 0.001).expect("finite");
        assert!(out.requested.thrust_n < 0.0, "thrust along the wrong way is negative");
        assert!(out.requested.moment_nm.iter().all(|m| m.is_finite()));
        assert!(out.limits.rotor_floor);
    }

    #[test]
    fn the_default_gains_have_plain_backsteppings_poles() {
        let g = Se3Gains::default();
        assert_eq!(g.position_kp, [7.25, 7.25, 10.0]);
        assert_eq!(g.position_kd, [5.0, 5.0, 6.0]);
        assert_eq!(g.attitude_kp, [257.0, 257.0, 65.0]);
        assert_eq!(g.attitude_kd, [32.0, 32.0, 16.0]);
        let mut bad = g.clone();
        bad.attitude_kd[1] = 0.0;
        assert_eq!(bad.validate().expect_err("zero").field, "attitude_kd[1]");
    }
}
