//! ZYX Euler angles (roll phi, pitch theta, yaw psi) and the paper's kinematics.
//!
//! Rotations map body (FLU, `base_link`) vectors into the world (ENU, `odom`):
//! `R = Rz(psi) Ry(theta) Rx(phi)`, which is what `nalgebra`'s
//! `UnitQuaternion::from_euler_angles(roll, pitch, yaw)` builds.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Roll, pitch and yaw, rad (ZYX convention).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EulerAngles {
    /// Roll about body x, rad.
    pub roll_rad: f64,
    /// Pitch about the intermediate y axis, rad.
    pub pitch_rad: f64,
    /// Yaw about world z, rad.
    pub yaw_rad: f64,
}

impl EulerAngles {
    /// Angles of an attitude quaternion (pitch in [-pi/2, pi/2]).
    pub fn from_quaternion(q: &UnitQuaternion<f64>) -> Self {
        let (roll_rad, pitch_rad, yaw_rad) = q.euler_angles();
        Self {
            roll_rad,
            pitch_rad,
            yaw_rad,
        }
    }

    /// The attitude quaternion of these angles.
    pub fn to_quaternion(self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(self.roll_rad, self.pitch_rad, self.yaw_rad)
    }
}

/// The rotation matrix of eq. (4), **corrected**: the paper prints
/// R(1,2) = `s(phi)s(theta)c(psi) - c(phi)c(psi)` and R(2,3) =
/// `c(phi)s(theta)s(psi) - s(phi)s(psi)`; the orthonormal matrix (and the one that
/// eq. (1) uses) has `... - c(phi)s(psi)` and `... - s(phi)c(psi)` there.
pub fn rotation_matrix_eq4(angles: EulerAngles) -> Matrix3<f64> {
    let (sf, cf) = angles.roll_rad.sin_cos();
    let (st, ct) = angles.pitch_rad.sin_cos();
    let (sp, cp) = angles.yaw_rad.sin_cos();
    Matrix3::new(
        ct * cp,
        sf * st * cp - cf * sp,
        cf * st * cp + sf * sp,
        ct * sp,
        cf * cp + sf * st * sp,
        cf * st * sp - sf * cp,
        -st,
        sf * ct,
        cf * ct,
    )
}

/// Euler-angle rates from body rates, the last three rows of eq. (1):
/// `[phi', theta', psi'] = W(phi, theta) [p, q, r]`.
/// Singular at `cos(theta) = 0`: returns `None` when |cos(theta)| < `1e-6`.
pub fn euler_rates_from_body_rates(angles: EulerAngles, body_rates_radps: &Vector3<f64>) -> Option<Vector3<f64>> {
    euler_rate_matrix(angles).map(|w| w * body_rates_radps)
}

/// The matrix `W` of eq. (1) mapping body rates to Euler-angle rates.
pub fn euler_rate_matrix(angles: EulerAngles) -> Option<Matrix3<f64>> {
    let (sf, cf) = angles.roll_rad.sin_cos();
    let (st, ct) = angles.pitch_rad.sin_cos();
    if ct.abs() < 1e-6 {
        return None;
    }
    let tt = st / ct;
    Some(Matrix3::new(1.0, sf * tt, cf * tt, 0.0, cf, -sf, 0.0, sf / ct, cf / ct))
}

/// Tilt of the body z axis from the world z axis, rad, in [0, pi].
pub fn tilt_rad(q: &UnitQuaternion<f64>) -> f64 {
    let body_z = q * Vector3::z();
    body_z.z.clamp(-1.0, 1.0).acos()
}
