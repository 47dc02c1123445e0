//! The PID baseline: a cascade of per-axis PIDs, as a "traditional PID" is usually
//! flown (the paper does not describe its own).
//!
//! - Outer loop, per axis x, y, z: `a_des = kp e + ki integral(e) + kd e'` with
//!   `e = p_r - p`, `e' = v_r - v`. No feed-forward of the reference acceleration:
//!   that is what makes it a traditional PID, and the main structural difference to
//!   backstepping, whose law contains `x''_r`.
//! - Thrust `u1 = m (a_des_z + g) / (c(phi) c(theta))` and desired roll and pitch from
//!   `a_des` exactly as for backstepping ([`desired_roll_pitch`](crate::common::desired_roll_pitch)), so the two
//!   controllers differ in their laws, not in their plumbing.
//! - Inner loop, per axis roll, pitch, yaw, on Euler angles:
//!   `M_i = I_i (kp e + ki integral(e) + kd (eta'_d - eta'))`, with `eta'_d` zero for
//!   roll and pitch (the PID does not know how its set-point moves) and the
//!   reference yaw rate for yaw. Gains are per unit inertia (1/s^2, 1/s^3, 1/s).
//! - Anti-windup: each integrator is clamped and, by conditional integration, held
//!   while a limit cuts its demand in the direction it would push it (the rule of
//!   integral backstepping too: `common::WindupGuard`).
//!
//! # Fair tuning
//!
//! On the linearised hover model, per axis, PID and integral backstepping have the
//! same closed-loop characteristic polynomial when `kd = c_i + c_{i+1}`,
//! `kp = 1 + lambda + c_i c_{i+1}` and `ki = c_{i+1} lambda` (derivation in
//! `docs/controllers.md`). The default gains here are those of the default integral
//! backstepping gains: the same poles, so the comparison measures the laws' nonlinear
//! terms and feed-forward, not a difference in how hard each was tuned.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use quad_model::validate::{all_in_range, all_in_range_open_min, ParamError};
use quad_model::{Mixer, VehicleParams, Wrench};

use crate::backstepping::IntegralBacksteppingGains;
use crate::common::{
    binding_limits, check_inputs, collective_thrust_n, desired_attitude, euler_state, validate_max_tilt, wrap_angle,
    ControlError, ControlOutput, Controller, ControllerKind, ControllerStatus, FlightState, Handover, Integrators,
    WindupGuard,
};
use crate::trajectory::Reference;

/// Gains of the cascaded PID.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidGains {
    /// Proportional gain on the x, y, z position errors, 1/s^2.
    pub position_kp: [f64; 3],
    /// Integral gain on the x, y, z position errors, 1/s^3.
    pub position_ki: [f64; 3],
    /// Derivative gain on the x, y, z position errors, 1/s.
    pub position_kd: [f64; 3],
    /// Proportional gain on the roll, pitch, yaw errors, per unit inertia, 1/s^2.
    pub attitude_kp: [f64; 3],
    /// Integral gain on the roll, pitch, yaw errors, per unit inertia, 1/s^3.
    pub attitude_ki: [f64; 3],
    /// Derivative gain on the roll, pitch, yaw rates, per unit inertia, 1/s.
    pub attitude_kd: [f64; 3],
    /// Largest desired tilt, rad. Default 0.6.
    pub max_tilt_rad: f64,
    /// Clamp on each integrated position error, m s. Default 2.0.
    pub integral_limit_position_m_s: f64,
    /// Clamp on each integrated attitude error, rad s. Default 0.5.
    pub integral_limit_attitude_rad_s: f64,
}

impl Default for PidGains {
    /// The gains with the same linearised poles as the default integral backstepping.
    fn default() -> Self {
        Self::matching(&IntegralBacksteppingGains::default())
    }
}

impl PidGains {
    /// PID gains whose linearised closed loop has the same poles, axis by axis, as
    /// integral backstepping with `ib` (see the module documentation).
    pub fn matching(ib: &IntegralBacksteppingGains) -> Self {
        let b = &ib.backstepping;
        Self {
            position_kp: matched_kp(b.position, b.velocity, ib.integral_position),
            position_ki: matched_ki(b.velocity, ib.integral_position),
            position_kd: matched_kd(b.position, b.velocity),
            attitude_kp: matched_kp(b.attitude, b.rate, ib.integral_attitude),
            attitude_ki: matched_ki(b.rate, ib.integral_attitude),
            attitude_kd: matched_kd(b.attitude, b.rate),
            max_tilt_rad: b.max_tilt_rad,
            integral_limit_position_m_s: ib.integral_limit_position_m_s,
            integral_limit_attitude_rad_s: ib.integral_limit_attitude_rad_s,
        }
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        all_in_range_open_min("position_kp", &self.position_kp, 0.0, 1.0e5)?;
        all_in_range_open_min("position_kd", &self.position_kd, 0.0, 1.0e5)?;
        all_in_range_open_min("attitude_kp", &self.attitude_kp, 0.0, 1.0e5)?;
        all_in_range_open_min("attitude_kd", &self.attitude_kd, 0.0, 1.0e5)?;
        all_in_range("position_ki", &self.position_ki, 0.0, 1.0e5)?;
        all_in_range("attitude_ki", &self.attitude_ki, 0.0, 1.0e5)?;
        validate_max_tilt(self.max_tilt_rad)?;
        Integrators::validate_limits(self.integral_limit_position_m_s, self.integral_limit_attitude_rad_s)
    }
}

/// Pole matching, axis by axis (docs/controllers.md): a backstepping pair
/// `(c, next)` with integral gain `lambda` has the linearised closed loop of a
/// PID with `k_p = 1 + lambda + c next`, `k_i = next lambda`, `k_d = c + next`
/// (and, with `lambda = 0`, of a PD: the SE(3) law's).
pub(crate) fn matched_kp(c: [f64; 3], next: [f64; 3], lambda: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| 1.0 + lambda[i] + c[i] * next[i])
}

/// `k_i` of [`matched_kp`].
fn matched_ki(next: [f64; 3], lambda: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| next[i] * lambda[i])
}

/// `k_d` of [`matched_kp`].
pub(crate) fn matched_kd(c: [f64; 3], next: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| c[i] + next[i])
}

/// The cascaded PID controller.
#[derive(Debug, Clone)]
pub struct PidController {
    gains: PidGains,
    vehicle: VehicleParams,
    mixer: Mixer,
    inertia: Matrix3<f64>,
    integrators: Integrators,
    guard: WindupGuard,
    status: ControllerStatus,
}

impl PidController {
    /// A PID for the nominal vehicle `vehicle`.
    pub fn new(gains: PidGains, vehicle: &VehicleParams) -> Result<Self, ParamError> {
        gains.validate()?;
        Ok(Self {
            integrators: Integrators::new(gains.integral_limit_position_m_s, gains.integral_limit_attitude_rad_s),
            gains,
            vehicle: vehicle.clone(),
            mixer: Mixer::new(vehicle),
            inertia: Matrix3::from_diagonal(&Vector3::from(vehicle.inertia_kg_m2)),
            guard: WindupGuard::default(),
            status: ControllerStatus::default(),
        })
    }

    /// The gains in use.
    pub fn gains(&self) -> &PidGains {
        &self.gains
    }
}

impl Controller for PidController {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Pid
    }

    fn update(&mut self, state: &FlightState, reference: &Reference, dt_s: f64) -> Result<ControlOutput, ControlError> {
        check_inputs(state, reference, dt_s)?;
        let g = self.vehicle.gravity_mps2;
        let (angles, euler_rates) = euler_state(state);
        let k = &self.gains;

        let position_error = reference.position_m - state.position_m;
        let velocity_error = reference.velocity_mps - state.velocity_mps;
        self.integrators.integrate_position(&position_error, dt_s, &self.guard);
        let accel_des = Vector3::from(k.position_kp).component_mul(&position_error)
            + Vector3::from(k.position_ki).component_mul(&self.integrators.position_m_s)
            + Vector3::from(k.position_kd).component_mul(&velocity_error);
        let thrust = collective_thrust_n(&self.vehicle, accel_des.z, &angles);
        let desired = desired_attitude(&accel_des, g, angles.yaw_rad, k.max_tilt_rad, 0.2 * g);
        let (roll_des, pitch_des) = (desired.roll_rad, desired.pitch_rad);

        let mut attitude_error = Vector3::new(roll_des, pitch_des, reference.yaw_rad)
            - Vector3::new(angles.roll_rad, angles.pitch_rad, angles.yaw_rad);
        attitude_error.z = wrap_angle(attitude_error.z);
        self.integrators.integrate_attitude(&attitude_error, dt_s, &self.guard);
        let rate_error = Vector3::new(0.0, 0.0, reference.yaw_rate_radps) - euler_rates;
        let angular_accel_des = Vector3::from(k.attitude_kp).component_mul(&attitude_error)
            + Vector3::from(k.attitude_ki).component_mul(&self.integrators.attitude_rad_s)
            + Vector3::from(k.attitude_kd).component_mul(&rate_error);
        let moment_nm = self.inertia * angular_accel_des;

        let requested = Wrench {
            thrust_n: thrust.thrust_n,
            moment_nm,
        };
        let allocation = self.mixer.allocate(&requested);
        let limits = binding_limits(&desired, &thrust, &allocation);
        self.guard = WindupGuard::after(desired.tilt_cut_mps2, &thrust, &requested, &allocation);
        self.status = ControllerStatus {
            position_error_m: position_error,
            attitude_error_rad: attitude_error,
            lyapunov: None,
            saturated: limits.any(),
            desired_roll_pitch_rad: [roll_des, pitch_des],
            limits,
        };
        Ok(ControlOutput {
            requested,
            allocation,
            limits,
        })
    }

    fn reset(&mut self) {
        self.integrators.clear();
        self.guard = WindupGuard::default();
        self.status = ControllerStatus::default();
    }

    fn status(&self) -> ControllerStatus {
        self.status
    }

    fn handover(&self) -> Handover {
        self.integrators.handover()
    }

    fn take_over(&mut self, from: &Handover) {
        self.integrators.take_over(from);
    }
}
