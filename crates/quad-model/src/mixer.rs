//! Rotor geometry and the mixer: rotor thrusts <-> collective thrust and body moments.
//!
//! # Rotor numbering and spin (body frame FLU: x forward, y left, z up)
//!
//! Cross (X), the numbering of PX4's "Quadrotor X" airframe:
//!
//! ```text
//!         x (forward)
//!     3 (CW)   1 (CCW)
//!          \ /
//!   y <--   +
//!          / \
//!     2 (CCW)  4 (CW)
//! ```
//!
//! | rotor | position (x, y)   | spin seen from above |
//! |-------|-------------------|----------------------|
//! | 1     | front right (+d, -d) | counter-clockwise |
//! | 2     | rear left   (-d, +d) | counter-clockwise |
//! | 3     | front left  (+d, +d) | clockwise         |
//! | 4     | rear right  (-d, -d) | clockwise         |
//!
//! with `d = l / sqrt(2)`: the cross configuration's moment arm (paper, section 1).
//! Plus (+): rotor 1 front (+l, 0), 2 rear (-l, 0), 3 left (0, +l), 4 right (0, -l),
//! with the same spin directions.
//!
//! A rotor spinning counter-clockwise (angular velocity +z) is braked by air drag;
//! the reaction on the body is a yaw moment `-k T` (k = `yaw_moment_per_thrust_m`),
//! and `+k T` for a clockwise rotor.

use nalgebra::{Matrix4, Vector3, Vector4};

use crate::params::{FrameConfig, VehicleParams};

/// Collective thrust along body +z and moments about the body axes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    /// Collective thrust along body +z, N.
    pub thrust_n: f64,
    /// Body moments about x (roll), y (pitch), z (yaw), N m.
    pub moment_nm: Vector3<f64>,
}

impl Wrench {
    fn as_vector(&self) -> Vector4<f64> {
        Vector4::new(self.thrust_n, self.moment_nm.x, self.moment_nm.y, self.moment_nm.z)
    }

    fn from_vector(v: &Vector4<f64>) -> Self {
        Self {
            thrust_n: v[0],
            moment_nm: Vector3::new(v[1], v[2], v[3]),
        }
    }
}

/// Rotor thrusts that the rotors can actually give for a requested wrench.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    /// Per-rotor thrust command inside [0, max], N, in the numbering above.
    pub rotor_thrusts_n: [f64; 4],
    /// The wrench those rotor thrusts produce (equal to the request unless saturated).
    pub achieved: Wrench,
    /// True when the request had to be changed to fit the rotor limits
    /// (`rotor_floor || rotor_ceiling`, or a request that is not a number).
    pub saturated: bool,
    /// True when the exact solution asked a rotor for less than 0 N (rotors only
    /// push: the law asked for less thrust, or more moment, than they can give).
    pub rotor_floor: bool,
    /// True when the exact solution asked a rotor for more than its maximum thrust.
    pub rotor_ceiling: bool,
}

/// The linear map between the four rotor thrusts and the wrench, with its inverse.
#[derive(Debug, Clone, PartialEq)]
pub struct Mixer {
    /// Rows: thrust, roll, pitch, yaw moment; columns: rotors 1..4.
    allocation: Matrix4<f64>,
    inverse: Matrix4<f64>,
    max_thrust_n: f64,
}

/// The rotor centres (x, y) in the body frame (FLU), m, rotors 1..4 in the
/// numbering above; every rotor is in the body's x-y plane.
pub fn rotor_positions_m(params: &VehicleParams) -> [(f64, f64); 4] {
    let l = params.arm_length_m;
    match params.frame {
        FrameConfig::X => {
            let d = l / std::f64::consts::SQRT_2;
            [(d, -d), (-d, d), (d, d), (-d, -d)]
        }
        FrameConfig::Plus => [(l, 0.0), (-l, 0.0), (0.0, l), (0.0, -l)],
    }
}

impl Mixer {
    /// Builds the mixer for the vehicle's frame configuration.
    pub fn new(params: &VehicleParams) -> Self {
        let positions = rotor_positions_m(params);
        // +1: counter-clockwise from above (reaction moment -k T); -1: clockwise.
        let spin = [1.0, 1.0, -1.0, -1.0];
        let k = params.yaw_moment_per_thrust_m;
        let mut allocation = Matrix4::zeros();
        for (i, ((x, y), s)) in positions.iter().zip(spin).enumerate() {
            // Moment of a force (0, 0, T) applied at (x, y, 0): r x F = (y T, -x T, 0).
            allocation[(0, i)] = 1.0;
            allocation[(1, i)] = *y;
            allocation[(2, i)] = -*x;
            allocation[(3, i)] = -s * k;
        }
        // The matrix is invertible for any l > 0, k > 0 (validated parameters), and
        // a zero fallback would silently disable the vehicle, so fail loudly instead.
        let inverse = allocation
            .try_inverse()
            .unwrap_or_else(|| panic!("mixer matrix is singular for {params:?}; validate() the parameters first"));
        Self {
            allocation,
            inverse,
            max_thrust_n: params.rotor_max_thrust_n,
        }
    }

    /// The wrench produced by four rotor thrusts (no limits applied).
    pub fn wrench(&self, rotor_thrusts_n: &[f64; 4]) -> Wrench {
        Wrench::from_vector(&(self.allocation * Vector4::from_column_slice(rotor_thrusts_n)))
    }

    /// The exact inverse of [`Mixer::wrench`] (no limits applied).
    pub fn rotor_thrusts_unlimited(&self, wrench: &Wrench) -> [f64; 4] {
        let t = self.inverse * wrench.as_vector();
        [t[0], t[1], t[2], t[3]]
    }

    /// Largest thrust of one rotor, N.
    pub fn max_thrust_n(&self) -> f64 {
        self.max_thrust_n
    }

    /// Rotor thrusts for `wrench` within [0, max], giving way in a fixed order when
    /// the request does not fit:
    ///
    /// 1. the **yaw moment** gives way first (it is the weakest and least urgent axis:
    ///    losing heading briefly does not endanger the vehicle);
    /// 2. then the **collective thrust** is shifted as little as possible;
    /// 3. last, **roll and pitch moments** are scaled down together, keeping their
    ///    direction, because attitude control is what keeps the vehicle upright.
    pub fn allocate(&self, wrench: &Wrench) -> Allocation {
        let max = self.max_thrust_n;
        let exact = self.rotor_thrusts_unlimited(wrench);
        if exact.iter().all(|t| (0.0..=max).contains(t)) {
            return Allocation {
                rotor_thrusts_n: exact,
                achieved: *wrench,
                saturated: false,
                rotor_floor: false,
                rotor_ceiling: false,
            };
        }
        let rotor_floor = exact.iter().any(|t| *t < 0.0);
        let rotor_ceiling = exact.iter().any(|t| *t > max);
        let column = |w: Wrench| self.rotor_thrusts_unlimited(&w);
        let roll_pitch = column(Wrench {
            thrust_n: 0.0,
            moment_nm: Vector3::new(wrench.moment_nm.x, wrench.moment_nm.y, 0.0),
        });
        let yaw = column(Wrench {
            thrust_n: 0.0,
            moment_nm: Vector3::new(0.0, 0.0, wrench.moment_nm.z),
        });
        let rp_min = roll_pitch.iter().copied().fold(f64::INFINITY, f64::min);
        let rp_max = roll_pitch.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let rp_scale = if rp_max - rp_min > max {
            max / (rp_max - rp_min)
        } else {
            1.0
        };
        let collective_per_rotor = wrench.thrust_n / 4.0;
        // The per-rotor offset closest to the requested one that keeps every rotor
        // inside [0, max] once the (scaled) roll/pitch part is added.
        let (lowest, highest) = (-rp_min * rp_scale, max - rp_max * rp_scale);
        // After scaling, `lowest <= highest` up to rounding; where rounding inverts
        // them, the only feasible offset is (numerically) their midpoint.
        let offset = if lowest <= highest {
            collective_per_rotor.clamp(lowest, highest)
        } else {
            0.5 * (lowest + highest)
        };
        let mut base = [0.0; 4];
        for (b, rp) in base.iter_mut().zip(roll_pitch) {
            *b = offset + rp * rp_scale;
        }
        // Largest fraction of the yaw request that still fits.
        let mut yaw_scale: f64 = 1.0;
        for (b, y) in base.iter().zip(yaw) {
            if y > 0.0 && b + y > max {
                yaw_scale = yaw_scale.min(((max - b) / y).max(0.0));
            } else if y < 0.0 && b + y < 0.0 {
                yaw_scale = yaw_scale.min((b / -y).max(0.0));
            }
        }
        let mut rotor_thrusts_n = [0.0; 4];
        for ((t, b), y) in rotor_thrusts_n.iter_mut().zip(base).zip(yaw) {
            // The clamp only removes rounding residue: the construction keeps each in range.
            *t = (b + y * yaw_scale).clamp(0.0, max);
        }
        Allocation {
            rotor_thrusts_n,
            achieved: self.wrench(&rotor_thrusts_n),
            // The exact solution did not fit, so something gave way.
            saturated: true,
            rotor_floor,
            rotor_ceiling,
        }
    }
}
