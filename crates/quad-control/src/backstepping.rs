//! The paper's backstepping controller, corrected, and its integral variant.
//!
//! # The laws, and where they differ from the paper
//!
//! With the paper's errors `e_i = x_ir - x_i` (eq. 12) and
//! `e_{i+1} = x_{i+1} - x'_ir - c_i e_i` (eq. 16), the equality case of eq. (19)
//! asks each second-order subsystem (angle or position, and its rate) for
//!
//! ```text
//! x''_des = x''_r + c_i e_i' + e_i - c_{i+1} e_{i+1}            (the bracket of (20))
//! ```
//!
//! which makes `V = (e_i^2 + e_{i+1}^2) / 2` decrease as `V' = -c_i e_i^2 - c_{i+1} e_{i+1}^2`.
//! Eq. (20) as printed has two typos, fixed here: the pitch law uses `- c4 e4`
//! (the paper prints `- c5 e5`) and the altitude law ends in `+ e7` (printed `+ z7`).
//!
//! - **Altitude** (eq. 20, `u1`): `u1 = m (z''_des + g) / (c(phi) c(theta))` with
//!   `b4 = 1/m` (the paper uses `b4` without defining it); the cosine is guarded
//!   from below by [`MIN_TILT_COSINE`](crate::common::MIN_TILT_COSINE).
//! - **Attitude** (eq. 20, `u2, u3, u4`): the paper divides by `b_i = 1/I_i` and
//!   subtracts `a_i` times products of Euler rates, which is the inverse of its
//!   model (7)-(9), itself the small-angle form of the rigid-body equations (with
//!   `a1 = (Iyy - Izz)/Ixx`, corrected from the printed `(Iyy - Ixx)/Ixx`). Here the
//!   exact map is inverted instead: body rates `w = E(eta) eta'` (the inverse of
//!   eq. (1)'s Euler-rate matrix), so `w' = E eta''_des + E' eta'` and
//!   `u = I w' + w x (I w)`. At hover (`E = 1`, `E' = 0`) this is exactly (20); away
//!   from hover it keeps `V' <= 0` along the true dynamics, not only along (7)-(9).
//! - **Position** (x, y: not in the paper): the same two-step law as altitude gives
//!   a desired horizontal acceleration, turned into desired roll and pitch by
//!   [`desired_roll_pitch`](crate::common::desired_roll_pitch). The attitude laws need the first and second derivatives
//!   of those desired angles; differentiating the outer loop analytically needs the
//!   vehicle's jerk, so they come from a critically damped second-order command
//!   filter instead (command-filtered backstepping, Farrell et al., IEEE TAC 2009):
//!   its state gives the filtered angle, its rate and its acceleration, consistent
//!   with each other by construction. Yaw's derivatives come from the trajectory.
//!
//! # Integral backstepping
//!
//! The fix the paper suggests (section 4) and Bouabdallah & Siegwart (IROS 2007)
//! use: with `chi = integral of e_i`, the virtual control becomes
//! `x'_des = x'_r + c_i e_i + lambda_i chi` and the law
//! `x''_des = x''_r + c_i e_i' + lambda_i e_i + e_i - c_{i+1} e_{i+1}`; then
//! `V = (e_i^2 + lambda_i chi^2 + e_{i+1}^2) / 2` has `V' = -c_i e_i^2 - c_{i+1} e_{i+1}^2`,
//! and a constant disturbance leaves no steady-state error. Integrators are clamped
//! (`integral_limit_*`) and, by conditional integration, held while a limit (rotor
//! floor or ceiling, tilt limit, thrust boost cap) cuts the demand they drive in
//! the direction they would push it (`common::WindupGuard`, the PID's rule too).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use quad_model::validate::{all_in_range, all_in_range_open_min, in_range_open_min, ParamError};
use quad_model::{Mixer, VehicleParams, Wrench};

use crate::common::{
    binding_limits, check_inputs, collective_thrust_n, desired_attitude, euler_state, validate_max_tilt, wrap_angle,
    ControlError, ControlOutput, Controller, ControllerKind, ControllerStatus, FlightState, Handover, Integrators,
    WindupGuard,
};
use crate::trajectory::Reference;

/// Declares [`BacksteppingGains`] and [`IntegralBacksteppingGains`] as written
/// in its invocation, and `IntegralBacksteppingFields`, the serde form of the
/// integral gains, with the conversions both ways: every field is named once,
/// in its struct, and the mirror and the conversions follow from that list.
macro_rules! backstepping_gains_with_flat_integral_form {
    (
        $(#[$plain_meta:meta])*
        pub struct BacksteppingGains {
            $($(#[$gain_meta:meta])* pub $gain:ident: $gain_type:ty,)*
        }

        $(#[$integral_meta:meta])*
        pub struct IntegralBacksteppingGains {
            $(#[$nested_meta:meta])*
            pub backstepping: BacksteppingGains,
            $($(#[$integral_field_meta:meta])* pub $integral:ident: $integral_type:ty,)*
        }
    ) => {
        $(#[$plain_meta])*
        pub struct BacksteppingGains {
            $($(#[$gain_meta])* pub $gain: $gain_type,)*
        }

        $(#[$integral_meta])*
        pub struct IntegralBacksteppingGains {
            $(#[$nested_meta])*
            pub backstepping: BacksteppingGains,
            $($(#[$integral_field_meta])* pub $integral: $integral_type,)*
        }

        /// The serde form of [`IntegralBacksteppingGains`]: all its gains at one level,
        /// the backstepping ones first, as the parameter files and the node parameters
        /// have them.
        ///
        /// Not `#[serde(flatten)]`: serde reads a flattened struct through a buffer, so
        /// an unknown key or a value of the wrong type inside `integral_backstepping`
        /// would be reported at the section's first line, without the key's own line
        /// and column, the field's path (`position[2]`) or the list of expected keys.
        #[derive(Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        struct IntegralBacksteppingFields {
            $($gain: $gain_type,)*
            $($integral: $integral_type,)*
        }

        impl Default for IntegralBacksteppingFields {
            fn default() -> Self {
                IntegralBacksteppingGains::default().into()
            }
        }

        impl From<IntegralBacksteppingFields> for IntegralBacksteppingGains {
            fn from(fields: IntegralBacksteppingFields) -> Self {
                let IntegralBacksteppingFields { $($gain,)* $($integral,)* } = fields;
                Self {
                    backstepping: BacksteppingGains { $($gain,)* },
                    $($integral,)*
                }
            }
        }

        impl From<IntegralBacksteppingGains> for IntegralBacksteppingFields {
            fn from(gains: IntegralBacksteppingGains) -> Self {
                let IntegralBacksteppingGains {
                    backstepping: BacksteppingGains { $($gain,)* },
                    $($integral,)*
                } = gains;
                Self { $($gain,)* $($integral,)* }
            }
        }
    };
}

backstepping_gains_with_flat_integral_form! {
    /// Gains of the plain backstepping controller. Each pair `(c_i, c_{i+1})` places
    /// the linearised closed loop of its axis at `s^2 + (c_i + c_{i+1}) s + 1 + c_i c_{i+1}`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    pub struct BacksteppingGains {
        /// `c` on the position errors x, y, z (z: the paper's c7), 1/s. Default [2.5, 2.5, 3.0].
        pub position: [f64; 3],
        /// `c` on the velocity errors x, y, z (z: the paper's c8), 1/s. Default [2.5, 2.5, 3.0].
        pub velocity: [f64; 3],
        /// `c` on the roll, pitch, yaw errors (the paper's c1, c3, c5), 1/s. Default [16, 16, 8].
        pub attitude: [f64; 3],
        /// `c` on the roll, pitch, yaw rate errors (the paper's c2, c4, c6), 1/s. Default [16, 16, 8].
        pub rate: [f64; 3],
        /// Largest desired tilt the position loop asks for, rad. Default 0.6 (34 degrees).
        pub max_tilt_rad: f64,
        /// Natural frequency of the command filter on desired roll and pitch, rad/s. Default 50.
        pub command_filter_radps: f64,
    }

    /// Gains of integral backstepping: the backstepping gains plus integral gains
    /// (`lambda`) and integrator limits.
    ///
    /// In a parameter file and as node parameters the backstepping gains stand
    /// beside the integral ones, not in a group of their own
    /// (`gains.integral_backstepping.position`, `gains.integral_backstepping.integral_position`):
    /// serde reads and writes the struct as that one flat map (through a private
    /// mirror with every field, whose conversions keep the two in step).
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(from = "IntegralBacksteppingFields", into = "IntegralBacksteppingFields")]
    pub struct IntegralBacksteppingGains {
        /// The plain backstepping gains (`position`, `velocity`, `attitude`, `rate`,
        /// `max_tilt_rad`, `command_filter_radps`). Default [`BacksteppingGains::default`].
        pub backstepping: BacksteppingGains,
        /// `lambda` on the integrated position errors x, y, z, 1/s^2. Default [2.0, 2.0, 3.0].
        pub integral_position: [f64; 3],
        /// `lambda` on the integrated roll, pitch, yaw errors, 1/s^2. Default [0, 0, 4]:
        /// the model puts no disturbance moment on roll and pitch (drag acts at the centre
        /// of mass), so integral action there would only add lag; yaw keeps one against
        /// rotor mismatch.
        pub integral_attitude: [f64; 3],
        /// Clamp on each integrated position error, m s. Default 2.0.
        pub integral_limit_position_m_s: f64,
        /// Clamp on each integrated attitude error, rad s. Default 0.5.
        pub integral_limit_attitude_rad_s: f64,
    }
}

impl Default for BacksteppingGains {
    fn default() -> Self {
        Self {
            position: [2.5, 2.5, 3.0],
            velocity: [2.5, 2.5, 3.0],
            attitude: [16.0, 16.0, 8.0],
            rate: [16.0, 16.0, 8.0],
            max_tilt_rad: 0.6,
            command_filter_radps: 50.0,
        }
    }
}

impl BacksteppingGains {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        all_in_range_open_min("position", &self.position, 0.0, 1000.0)?;
        all_in_range_open_min("velocity", &self.velocity, 0.0, 1000.0)?;
        all_in_range_open_min("attitude", &self.attitude, 0.0, 1000.0)?;
        all_in_range_open_min("rate", &self.rate, 0.0, 1000.0)?;
        validate_max_tilt(self.max_tilt_rad)?;
        in_range_open_min("command_filter_radps", self.command_filter_radps, 0.0, 1000.0)
    }
}

impl Default for IntegralBacksteppingGains {
    fn default() -> Self {
        Self {
            backstepping: BacksteppingGains::default(),
            integral_position: [2.0, 2.0, 3.0],
            integral_attitude: [0.0, 0.0, 4.0],
            integral_limit_position_m_s: 2.0,
            integral_limit_attitude_rad_s: 0.5,
        }
    }
}

impl IntegralBacksteppingGains {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.backstepping.validate()?;
        all_in_range("integral_position", &self.integral_position, 0.0, 1000.0)?;
        all_in_range("integral_attitude", &self.integral_attitude, 0.0, 1000.0)?;
        Integrators::validate_limits(self.integral_limit_position_m_s, self.integral_limit_attitude_rad_s)
    }
}

/// A critically damped second-order filter `x'' = w^2 (u - x) - 2 w x'` that
/// yields a smooth signal with its first and second derivatives.
///
/// The input is held over each step and the filter is propagated exactly (closed
/// form), so the value, rate and acceleration handed to the attitude laws are
/// exactly one another's derivatives: the reference is a true C1 signal, as the
/// Lyapunov argument assumes, whatever the step size.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct CommandFilter {
    value: f64,
    rate: f64,
}

impl CommandFilter {
    /// Returns (value, rate, acceleration) now for the held input `input`, then
    /// advances the state by `dt_s`.
    fn sample_and_advance(&mut self, input: f64, natural_radps: f64, dt_s: f64) -> (f64, f64, f64) {
        let w = natural_radps;
        let now = (
            self.value,
            self.rate,
            w * w * (input - self.value) - 2.0 * w * self.rate,
        );
        // y = x - u obeys y'' + 2 w y' + w^2 y = 0: y(t) = (y0 + (v0 + w y0) t) e^{-w t}.
        let y0 = self.value - input;
        let b = self.rate + w * y0;
        let decay = (-w * dt_s).exp();
        self.value = input + (y0 + b * dt_s) * decay;
        self.rate = (self.rate - w * b * dt_s) * decay;
        now
    }
}

/// Integral gains (`lambda`): all zero for plain backstepping.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct IntegralTerms {
    position: Vector3<f64>,
    attitude: Vector3<f64>,
}

/// Plain or integral backstepping (see the module documentation).
#[derive(Debug, Clone)]
pub struct BacksteppingController {
    kind: ControllerKind,
    gains: BacksteppingGains,
    lambda: IntegralTerms,
    vehicle: VehicleParams,
    mixer: Mixer,
    inertia: Matrix3<f64>,
    integrators: Integrators,
    roll_filter: CommandFilter,
    pitch_filter: CommandFilter,
    filters_initialised: bool,
    guard: WindupGuard,
    status: ControllerStatus,
}

impl BacksteppingController {
    /// Plain backstepping for the nominal vehicle `vehicle`.
    pub fn new(gains: BacksteppingGains, vehicle: &VehicleParams) -> Result<Self, ParamError> {
        gains.validate()?;
        // Clamps of zero keep both integrals at zero, so a handed-over integral is
        // dropped rather than acted on.
        Ok(Self::build(
            ControllerKind::Backstepping,
            gains,
            IntegralTerms::default(),
            Integrators::new(0.0, 0.0),
            vehicle,
        ))
    }

    /// Integral backstepping for the nominal vehicle `vehicle`.
    pub fn new_integral(gains: IntegralBacksteppingGains, vehicle: &VehicleParams) -> Result<Self, ParamError> {
        gains.validate()?;
        let lambda = IntegralTerms {
            position: Vector3::from(gains.integral_position),
            attitude: Vector3::from(gains.integral_attitude),
        };
        let integrators = Integrators::new(gains.integral_limit_position_m_s, gains.integral_limit_attitude_rad_s);
        Ok(Self::build(
            ControllerKind::IntegralBackstepping,
            gains.backstepping,
            lambda,
            integrators,
            vehicle,
        ))
    }

    fn build(
        kind: ControllerKind,
        gains: BacksteppingGains,
        lambda: IntegralTerms,
        integrators: Integrators,
        vehicle: &VehicleParams,
    ) -> Self {
        Self {
            kind,
            gains,
            lambda,
            vehicle: vehicle.clone(),
            mixer: Mixer::new(vehicle),
            inertia: Matrix3::from_diagonal(&Vector3::from(vehicle.inertia_kg_m2)),
            integrators,
            roll_filter: CommandFilter::default(),
            pitch_filter: CommandFilter::default(),
            filters_initialised: false,
            guard: WindupGuard::default(),
            status: ControllerStatus::default(),
        }
    }

    /// The gains in use.
    pub fn gains(&self) -> &BacksteppingGains {
        &self.gains
    }
}

/// One backstepping step on a scalar subsystem with `error = x_r - x`,
/// `error_rate = x'_r - x'`: returns (desired second derivative, the rate error
/// `e_{i+1} = x' - x'_r - c_i e_i - lambda chi`, the Lyapunov value).
///
/// `integral_rate` is `chi'` on this step: `e_i` while the integrator runs, 0
/// while the anti-windup holds it (or its clamp stops it). The law's
/// `lambda e_i` term is the derivative of the virtual control's `lambda chi`,
/// so it is `lambda chi'`: with the integrator held, the law is plain
/// backstepping with the held `lambda chi` as an offset, not a stiffer one.
#[allow(clippy::too_many_arguments)] // One scalar per term of the law.
fn backstep_axis(
    error: f64,
    error_rate: f64,
    reference_accel: f64,
    c_i: f64,
    c_next: f64,
    lambda: f64,
    integral: f64,
    integral_rate: f64,
) -> (f64, f64, f64) {
    let e_next = -error_rate - c_i * error - lambda * integral;
    let accel = reference_accel + c_i * error_rate + lambda * integral_rate + error - c_next * e_next;
    let lyapunov = 0.5 * (error * error + lambda * integral * integral + e_next * e_next);
    (accel, e_next, lyapunov)
}

impl Controller for BacksteppingController {
    fn kind(&self) -> ControllerKind {
        self.kind
    }

    fn update(&mut self, state: &FlightState, reference: &Reference, dt_s: f64) -> Result<ControlOutput, ControlError> {
        check_inputs(state, reference, dt_s)?;
        let g = self.vehicle.gravity_mps2;
        let (angles, euler_rates) = euler_state(state);

        // Position and altitude subsystems (x, y: ours; z: eq. (20), u1).
        let position_error = reference.position_m - state.position_m;
        let velocity_error = reference.velocity_mps - state.velocity_mps;
        let position_integral_rate = self.integrators.integrate_position(&position_error, dt_s, &self.guard);
        let mut accel_des = Vector3::zeros();
        let mut lyapunov = [0.0; 6];
        for axis in 0..3 {
            let (a, _, v) = backstep_axis(
                position_error[axis],
                velocity_error[axis],
                reference.acceleration_mps2[axis],
                self.gains.position[axis],
                self.gains.velocity[axis],
                self.lambda.position[axis],
                self.integrators.position_m_s[axis],
                position_integral_rate[axis],
            );
            accel_des[axis] = a;
            lyapunov[axis] = v;
        }
        let thrust = collective_thrust_n(&self.vehicle, accel_des.z, &angles);

        // Desired roll and pitch, smoothed with their derivatives by the command filter.
        let desired = desired_attitude(&accel_des, g, angles.yaw_rad, self.gains.max_tilt_rad, 0.2 * g);
        let (roll_des, pitch_des) = (desired.roll_rad, desired.pitch_rad);
        if !self.filters_initialised {
            // Start the filters at the vehicle's own attitude, at rest, so the
            // commanded attitude leaves from where the vehicle is (no jump at start-up
            // or when this controller takes over from another) and any rotation the
            // vehicle already has is damped rather than carried on.
            self.roll_filter = CommandFilter {
                value: angles.roll_rad,
                rate: 0.0,
            };
            self.pitch_filter = CommandFilter {
                value: angles.pitch_rad,
                rate: 0.0,
            };
            self.filters_initialised = true;
        }
        let wn = self.gains.command_filter_radps;
        let (roll_r, roll_rate_r, roll_accel_r) = self.roll_filter.sample_and_advance(roll_des, wn, dt_s);
        let (pitch_r, pitch_rate_r, pitch_accel_r) = self.pitch_filter.sample_and_advance(pitch_des, wn, dt_s);
        let eta_r = Vector3::new(roll_r, pitch_r, reference.yaw_rad);
        let eta_rate_r = Vector3::new(roll_rate_r, pitch_rate_r, reference.yaw_rate_radps);
        let eta_accel_r = Vector3::new(roll_accel_r, pitch_accel_r, reference.yaw_acceleration_radps2);

        // Attitude subsystems (eq. (20), u2..u4, on the exact kinematics).
        let eta = Vector3::new(angles.roll_rad, angles.pitch_rad, angles.yaw_rad);
        let mut attitude_error = eta_r - eta;
        attitude_error.z = wrap_angle(attitude_error.z);
        let attitude_rate_error = eta_rate_r - euler_rates;
        let attitude_integral_rate = self.integrators.integrate_attitude(&attitude_error, dt_s, &self.guard);
        let mut eta_accel_des = Vector3::zeros();
        for axis in 0..3 {
            let (a, _, v) = backstep_axis(
                attitude_error[axis],
                attitude_rate_error[axis],
                eta_accel_r[axis],
                self.gains.attitude[axis],
                self.gains.rate[axis],
                self.lambda.attitude[axis],
                self.integrators.attitude_rad_s[axis],
                attitude_integral_rate[axis],
            );
            eta_accel_des[axis] = a;
            lyapunov[3 + axis] = v;
        }
        let (sf, cf) = angles.roll_rad.sin_cos();
        let (st, ct) = angles.pitch_rad.sin_cos();
        let (df, dt) = (euler_rates.x, euler_rates.y);
        // w = E eta', E the inverse of eq. (1)'s Euler-rate matrix; w' = E eta'' + E' eta'.
        let e = Matrix3::new(1.0, 0.0, -st, 0.0, cf, sf * ct, 0.0, -sf, cf * ct);
        let e_dot = Matrix3::new(
            0.0,
            0.0,
            -ct * dt,
            0.0,
            -sf * df,
            cf * ct * df - sf * st * dt,
            0.0,
            -cf * df,
            -sf * ct * df - cf * st * dt,
        );
        let w = state.body_rates_radps;
        let angular_accel_des = e * eta_accel_des + e_dot * euler_rates;
        let moment_nm = self.inertia * angular_accel_des + w.cross(&(self.inertia * w));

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
            lyapunov: Some(lyapunov),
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
        self.roll_filter = CommandFilter::default();
        self.pitch_filter = CommandFilter::default();
        self.filters_initialised = false;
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
