//! Rigid-body dynamics (Newton-Euler, eqs. (2)-(3) corrected), rotor lag, drag, and
//! a fixed-step RK4 integrator.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

use crate::mixer::{Mixer, Wrench};
use crate::params::{QuadraticDrag, VehicleParams};
use crate::validate::ParamError;

/// Full state of the simulated vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Position of the centre of mass in the world frame (ENU, `odom`), m.
    pub position_m: Vector3<f64>,
    /// Velocity in the world frame, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Attitude: rotation from body (FLU, `base_link`) to world.
    pub attitude: UnitQuaternion<f64>,
    /// Angular velocity in the body frame [p, q, r], rad/s.
    pub body_rates_radps: Vector3<f64>,
    /// Thrust each rotor gives now, N (lags the command by the motor time constant).
    pub rotor_thrusts_n: [f64; 4],
}

impl VehicleState {
    /// At rest at `position_m`, level, yaw `yaw_rad`, rotors at hover thrust.
    pub fn hover(params: &VehicleParams, position_m: Vector3<f64>, yaw_rad: f64) -> Self {
        Self {
            position_m,
            velocity_mps: Vector3::zeros(),
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad),
            body_rates_radps: Vector3::zeros(),
            rotor_thrusts_n: [params.hover_rotor_thrust_n(); 4],
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.position_m.iter().all(|v| v.is_finite())
            && self.velocity_mps.iter().all(|v| v.is_finite())
            && self.attitude.coords.iter().all(|v| v.is_finite())
            && self.body_rates_radps.iter().all(|v| v.is_finite())
            && self.rotor_thrusts_n.iter().all(|v| v.is_finite())
    }
}

/// Time derivative of [`VehicleState`]; the quaternion derivative is kept raw
/// (not unit) for the integrator.
#[derive(Debug, Clone, Copy)]
struct Derivative {
    velocity_mps: Vector3<f64>,
    acceleration_mps2: Vector3<f64>,
    quaternion_rate: Quaternion<f64>,
    angular_acceleration_radps2: Vector3<f64>,
    rotor_thrust_rate_nps: [f64; 4],
}

/// The paper's quadrotor (corrected), ready to integrate.
#[derive(Debug, Clone, PartialEq)]
pub struct Quadrotor {
    params: VehicleParams,
    mixer: Mixer,
    inertia: Matrix3<f64>,
    inertia_inv: Matrix3<f64>,
}

impl Quadrotor {
    /// Validates the parameters and precomputes the mixer and inertia.
    pub fn new(params: VehicleParams) -> Result<Self, ParamError> {
        params.validate()?;
        let inertia = Matrix3::from_diagonal(&Vector3::from(params.inertia_kg_m2));
        let inertia_inv = Matrix3::from_diagonal(&Vector3::from(params.inertia_kg_m2).map(|i| 1.0 / i));
        Ok(Self {
            mixer: Mixer::new(&params),
            params,
            inertia,
            inertia_inv,
        })
    }

    /// Vehicle parameters.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// The mixer of this vehicle's rotor layout.
    pub fn mixer(&self) -> &Mixer {
        &self.mixer
    }

    /// Drag force on the vehicle in the world frame, N, for the air-relative
    /// velocity `velocity - wind` (see [`crate::params::DragParams`]).
    pub fn drag_force_n(
        &self,
        attitude: &UnitQuaternion<f64>,
        velocity_mps: &Vector3<f64>,
        wind_mps: &Vector3<f64>,
    ) -> Vector3<f64> {
        let air_body = attitude.inverse_transform_vector(&(velocity_mps - wind_mps));
        let lin = Vector3::from(self.params.drag.linear_n_per_mps);
        let quad = Vector3::from(self.params.drag.quadratic_n_per_mps2);
        let speed = match self.params.drag.quadratic_form {
            QuadraticDrag::PerAxis => air_body.abs(),
            QuadraticDrag::Isotropic => Vector3::repeat(air_body.norm()),
        };
        let force_body = -(lin.component_mul(&air_body) + quad.component_mul(&speed).component_mul(&air_body));
        attitude.transform_vector(&force_body)
    }

    /// World-frame angular momentum `R I w`, kg m^2/s.
    pub fn angular_momentum_world(&self, state: &VehicleState) -> Vector3<f64> {
        state
            .attitude
            .transform_vector(&(self.inertia * state.body_rates_radps))
    }

    /// Rotor thrusts that act, given the commands: clamped to [0, max], and with an
    /// ideal motor (time constant 0) equal to the clamped command.
    fn acting_rotor_thrusts(&self, state: &VehicleState, command_n: &[f64; 4]) -> [f64; 4] {
        if self.params.motor_time_constant_s > 0.0 {
            state.rotor_thrusts_n
        } else {
            command_n.map(|c| self.clamp_rotor(c))
        }
    }

    fn clamp_rotor(&self, thrust_n: f64) -> f64 {
        // A NaN command must not reach the state: treat it as "rotor off".
        if thrust_n.is_nan() {
            0.0
        } else {
            thrust_n.clamp(0.0, self.params.rotor_max_thrust_n)
        }
    }

    /// Equations of motion.
    ///
    /// - Translation, eq. (2) plus drag: `m r'' = -m g e_z + R [0 0 u1]^T + F_drag`.
    /// - Rotation, eq. (3) **corrected**: the paper writes `I [p q r]^T = u2 - w x I w`
    ///   and calls `[p q r]` the angular acceleration; the Newton-Euler equation is
    ///   `I w' = u2 - w x (I w)` with `w = [p q r]` the body angular **velocity**, and
    ///   the full gyroscopic term is kept.
    /// - Attitude kinematics as a quaternion, `q' = q (0, w) / 2` (eq. (1) in Euler
    ///   angles is singular at pitch +-90 degrees; the quaternion is not).
    /// - Motors: `T' = (clamp(T_cmd) - T) / tau`.
    fn derivative(&self, state: &VehicleState, command_n: &[f64; 4], wind_mps: &Vector3<f64>) -> Derivative {
        let thrusts = self.acting_rotor_thrusts(state, command_n);
        let Wrench { thrust_n, moment_nm } = self.mixer.wrench(&thrusts);
        let m = self.params.mass_kg;
        let thrust_world = state.attitude.transform_vector(&Vector3::new(0.0, 0.0, thrust_n));
        let drag = self.drag_force_n(&state.attitude, &state.velocity_mps, wind_mps);
        let acceleration_mps2 = (thrust_world + drag) / m - Vector3::new(0.0, 0.0, self.params.gravity_mps2);
        let w = state.body_rates_radps;
        let angular_acceleration_radps2 = self.inertia_inv * (moment_nm - w.cross(&(self.inertia * w)));
        let quaternion_rate = state.attitude.quaternion() * Quaternion::from_imag(w) * 0.5;
        let tau = self.params.motor_time_constant_s;
        let rotor_thrust_rate_nps = if tau > 0.0 {
            let mut rate = [0.0; 4];
            for ((r, c), t) in rate.iter_mut().zip(command_n).zip(state.rotor_thrusts_n) {
                *r = (self.clamp_rotor(*c) - t) / tau;
            }
            rate
        } else {
            [0.0; 4]
        };
        Derivative {
            velocity_mps: state.velocity_mps,
            acceleration_mps2,
            quaternion_rate,
            angular_acceleration_radps2,
            rotor_thrust_rate_nps,
        }
    }

    /// One fixed RK4 step of `dt_s` with the rotor commands and wind held constant.
    /// The quaternion is renormalised after the step.
    pub fn step(
        &self,
        state: &VehicleState,
        rotor_command_n: &[f64; 4],
        wind_mps: &Vector3<f64>,
        dt_s: f64,
    ) -> VehicleState {
        let k1 = self.derivative(state, rotor_command_n, wind_mps);
        let s2 = advance(state, &k1, 0.5 * dt_s);
        let k2 = self.derivative(&s2, rotor_command_n, wind_mps);
        let s3 = advance(state, &k2, 0.5 * dt_s);
        let k3 = self.derivative(&s3, rotor_command_n, wind_mps);
        let s4 = advance(state, &k3, dt_s);
        let k4 = self.derivative(&s4, rotor_command_n, wind_mps);
        let h = dt_s / 6.0;
        let mut rotor_thrusts_n = state.rotor_thrusts_n;
        if self.params.motor_time_constant_s > 0.0 {
            for (i, t) in rotor_thrusts_n.iter_mut().enumerate() {
                *t += h
                    * (k1.rotor_thrust_rate_nps[i]
                        + 2.0 * k2.rotor_thrust_rate_nps[i]
                        + 2.0 * k3.rotor_thrust_rate_nps[i]
                        + k4.rotor_thrust_rate_nps[i]);
            }
        } else {
            rotor_thrusts_n = self.acting_rotor_thrusts(state, rotor_command_n);
        }
        let q = state.attitude.quaternion()
            + (k1.quaternion_rate + k2.quaternion_rate * 2.0 + k3.quaternion_rate * 2.0 + k4.quaternion_rate) * h;
        VehicleState {
            position_m: state.position_m
                + (k1.velocity_mps + 2.0 * k2.velocity_mps + 2.0 * k3.velocity_mps + k4.velocity_mps) * h,
            velocity_mps: state.velocity_mps
                + (k1.acceleration_mps2
                    + 2.0 * k2.acceleration_mps2
                    + 2.0 * k3.acceleration_mps2
                    + k4.acceleration_mps2)
                    * h,
            attitude: UnitQuaternion::new_normalize(q),
            body_rates_radps: state.body_rates_radps
                + (k1.angular_acceleration_radps2
                    + 2.0 * k2.angular_acceleration_radps2
                    + 2.0 * k3.angular_acceleration_radps2
                    + k4.angular_acceleration_radps2)
                    * h,
            rotor_thrusts_n,
        }
    }

    /// Linear acceleration (world, m/s^2) of `state` under `command_n` and wind: what
    /// an accelerometer-free observer would compute; used by tests and telemetry.
    pub fn acceleration_mps2(
        &self,
        state: &VehicleState,
        command_n: &[f64; 4],
        wind_mps: &Vector3<f64>,
    ) -> Vector3<f64> {
        self.derivative(state, command_n, wind_mps).acceleration_mps2
    }
}

/// `state + h * d`, for the RK4 stages (quaternion not renormalised in between).
fn advance(state: &VehicleState, d: &Derivative, h: f64) -> VehicleState {
    let mut rotor_thrusts_n = state.rotor_thrusts_n;
    for (t, r) in rotor_thrusts_n.iter_mut().zip(d.rotor_thrust_rate_nps) {
        *t += h * r;
    }
    VehicleState {
        position_m: state.position_m + d.velocity_mps * h,
        velocity_mps: state.velocity_mps + d.acceleration_mps2 * h,
        attitude: UnitQuaternion::new_unchecked(state.attitude.quaternion() + d.quaternion_rate * h),
        body_rates_radps: state.body_rates_radps + d.angular_acceleration_radps2 * h,
        rotor_thrusts_n,
    }
}
