//! Vehicle parameters with documented defaults (the F450 of the paper's Table 1,
//! completed with the values the paper omits; `docs/paper-errata.md` says where each
//! number comes from).

use serde::{Deserialize, Serialize};

use crate::validate::{all_in_range, all_in_range_open_min, in_range, in_range_open_min, ParamError};

/// Where the rotors sit relative to the body axes (FLU, REP-103).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FrameConfig {
    /// Cross: arms at 45 degrees to the body x axis, so each rotor acts on roll and
    /// pitch with the moment arm `l / sqrt(2)`. The paper's configuration.
    #[default]
    X,
    /// Plus: arms along the body axes, moment arm `l`.
    Plus,
}

/// How the quadratic drag term scales with the air-relative velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum QuadraticDrag {
    /// `k_i |v_i| v_i` on each body axis: a flat plate per axis. The same airspeed
    /// off-axis gives less drag (12 % less at 45 degrees). The paper scenario's
    /// figures were produced with it (docs/paper-errata.md).
    #[default]
    PerAxis,
    /// `k_i |v| v_i` with `|v|` the norm of the air-relative velocity: the
    /// form RotorPy and most models use; the drag of a given airspeed along a
    /// body axis does not depend on where in the horizontal plane it comes from.
    Isotropic,
}

/// Aerodynamic drag on the air-relative velocity, per body axis (FLU).
///
/// `F_body = -(linear ⊙ v_air + quadratic ⊙ s ⊙ v_air)`, with
/// `v_air = R^T (v - wind)` and `s = |v_air|` per axis or the norm of `v_air`
/// ([`QuadraticDrag`]). The linear term stands for rotor (induced) drag, which
/// dominates for multirotors at low airspeed; the quadratic term is the frame's
/// parasitic drag `rho * C_d * A / 2`. Drag acts at the centre of mass (no moment).
/// The paper gives no drag model (it says only that wind *velocity* steps to 6 m/s),
/// so these are chosen for an F450-class frame: see `docs/paper-errata.md`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DragParams {
    /// Linear drag per body axis, N/(m/s). Default [0.25, 0.25, 0.1].
    pub linear_n_per_mps: [f64; 3],
    /// Quadratic drag per body axis, N/(m/s)^2. Default [0.03, 0.03, 0.06]
    /// (`0.5 * 1.225 kg/m^3 * C_d 1.0 * A`, A = 0.05 m^2 side, 0.1 m^2 top).
    pub quadratic_n_per_mps2: [f64; 3],
    /// `per_axis` (default) or `isotropic`: see [`QuadraticDrag`].
    pub quadratic_form: QuadraticDrag,
}

impl Default for DragParams {
    fn default() -> Self {
        Self {
            linear_n_per_mps: [0.25, 0.25, 0.1],
            quadratic_n_per_mps2: [0.03, 0.03, 0.06],
            quadratic_form: QuadraticDrag::PerAxis,
        }
    }
}

/// Physical parameters of the quadrotor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Gravitational acceleration, m/s^2. Default 9.81 (Table 1).
    pub gravity_mps2: f64,
    /// Mass, kg. Default 2.0 (Table 1).
    pub mass_kg: f64,
    /// Principal moments of inertia [Ixx, Iyy, Izz] about the body axes, kg m^2.
    /// Default [0.0035, 0.0035, 0.0050] (Table 1, whose unit "kg/m^2" is a typo).
    pub inertia_kg_m2: [f64; 3],
    /// Distance from the centre of mass to each rotor centre, m. Default 0.225 (Table 1).
    pub arm_length_m: f64,
    /// Rotor layout. Default `x` (the paper's cross configuration).
    pub frame: FrameConfig,
    /// Largest thrust one rotor can give, N. Default 10.0 (about 1 kgf, an F450 with
    /// 10-inch propellers; a thrust-to-weight ratio of 2.0 at 2 kg). Not in the paper.
    pub rotor_max_thrust_n: f64,
    /// Yaw (drag) moment per newton of rotor thrust, m. Default 0.016, the
    /// torque-to-thrust ratio `c_Q / c_T` of a 10x4.5 propeller. Not in the paper.
    pub yaw_moment_per_thrust_m: f64,
    /// First-order motor time constant from commanded to actual rotor thrust, s;
    /// 0 is an ideal (instant) rotor. Default 0.02. Not in the paper.
    pub motor_time_constant_s: f64,
    /// Aerodynamic drag. Not in the paper.
    pub drag: DragParams,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            gravity_mps2: 9.81,
            mass_kg: 2.0,
            inertia_kg_m2: [0.0035, 0.0035, 0.0050],
            arm_length_m: 0.225,
            frame: FrameConfig::X,
            rotor_max_thrust_n: 10.0,
            yaw_moment_per_thrust_m: 0.016,
            motor_time_constant_s: 0.02,
            drag: DragParams::default(),
        }
    }
}

impl VehicleParams {
    /// Checks every field against its physically meaningful range.
    pub fn validate(&self) -> Result<(), ParamError> {
        in_range("gravity_mps2", self.gravity_mps2, 0.0, 30.0)?;
        in_range_open_min("mass_kg", self.mass_kg, 0.0, 1000.0)?;
        all_in_range_open_min("inertia_kg_m2", &self.inertia_kg_m2, 0.0, 1000.0)?;
        let [ixx, iyy, izz] = self.inertia_kg_m2;
        // A rigid body's principal moments obey the triangle inequality.
        if ixx + iyy < izz || iyy + izz < ixx || izz + ixx < iyy {
            return Err(ParamError::new(
                "inertia_kg_m2",
                format!("{:?}", self.inertia_kg_m2),
                "principal moments satisfying the triangle inequality (each <= sum of the other two)",
            ));
        }
        in_range_open_min("arm_length_m", self.arm_length_m, 0.0, 10.0)?;
        in_range_open_min("rotor_max_thrust_n", self.rotor_max_thrust_n, 0.0, 1.0e5)?;
        in_range_open_min("yaw_moment_per_thrust_m", self.yaw_moment_per_thrust_m, 0.0, 1.0)?;
        in_range("motor_time_constant_s", self.motor_time_constant_s, 0.0, 1.0)?;
        all_in_range("drag.linear_n_per_mps", &self.drag.linear_n_per_mps, 0.0, 100.0)?;
        all_in_range("drag.quadratic_n_per_mps2", &self.drag.quadratic_n_per_mps2, 0.0, 100.0)?;
        let weight_n = self.mass_kg * self.gravity_mps2;
        if 4.0 * self.rotor_max_thrust_n <= weight_n {
            return Err(ParamError::new(
                "rotor_max_thrust_n",
                self.rotor_max_thrust_n,
                format!(
                    "> {} (a quarter of the weight, or the vehicle cannot hover)",
                    weight_n / 4.0
                ),
            ));
        }
        Ok(())
    }

    /// Thrust of one rotor in a level hover, N.
    pub fn hover_rotor_thrust_n(&self) -> f64 {
        self.mass_kg * self.gravity_mps2 / 4.0
    }

    /// The default vehicle as the paper's model (7)-(9) and the control laws see
    /// it: ideal (instant) rotors and no drag. The plant the laws' guarantees are
    /// stated for, and the bare rigid body the RotorPy cross-check replays.
    pub fn nominal() -> Self {
        Self {
            motor_time_constant_s: 0.0,
            drag: DragParams {
                linear_n_per_mps: [0.0; 3],
                quadratic_n_per_mps2: [0.0; 3],
                ..DragParams::default()
            },
            ..Self::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        VehicleParams::default().validate().expect("defaults valid");
    }

    #[test]
    fn error_names_field_value_and_range() {
        let params = VehicleParams {
            mass_kg: -1.0,
            ..VehicleParams::default()
        };
        let err = params.validate().expect_err("negative mass refused");
        assert_eq!(err.field, "mass_kg");
        assert_eq!(err.value, "-1");
        assert!(err.allowed.contains("(0"), "{}", err.allowed);
    }

    #[test]
    fn too_weak_rotors_are_refused() {
        let params = VehicleParams {
            rotor_max_thrust_n: 4.0,
            ..VehicleParams::default()
        };
        assert_eq!(params.validate().expect_err("cannot hover").field, "rotor_max_thrust_n");
    }
}
