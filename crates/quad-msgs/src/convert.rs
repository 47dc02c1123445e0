//! Conversions at the node boundary between the wire types of this crate and the
//! flight core's compute types (`quad_control::FlightState`, `Reference`,
//! `ControlOutput`, `ControllerStatus`).
//!
//! Outgoing conversions (`*_to_msg`, `odometry_from_state`,
//! `rotor_command_from_output`) cannot fail: they fill in the frames and copy.
//! Incoming conversions check everything a node must not act on and say which field
//! is wrong and why ([`InputError`]):
//!
//! - every number used must be finite;
//! - magnitudes must lie inside an envelope ([`StateLimits`], [`ReferenceLimits`],
//!   the rotor limit), so that a corrupted or absurd message is refused rather than
//!   flown;
//! - frame ids must be the expected ones, see [`frame_matches`].
//!
//! # Frames (REP-103, REP-105)
//!
//! - `odom` ([`ODOM_FRAME`]): the world frame, ENU (x east, y north, z up).
//! - `base_link` ([`BASE_LINK_FRAME`]): the body frame, FLU (x forward, y left, z up).
//!
//! A `nav_msgs/Odometry` has its pose in `header.frame_id` (`odom`) and its twist in
//! `child_frame_id` (`base_link`): the linear velocity on the wire is the body-frame
//! velocity `R^T v_world`, the angular velocity the body rates `[p, q, r]`.
//!
//! # Frame-id policy
//!
//! An incoming frame id is accepted when it equals the expected name or ends with
//! `/` followed by it (a tf prefix for a namespaced vehicle: `uav1/odom`,
//! `/base_link`). Anything else, **including an empty frame id**, is refused: the
//! meaning of an odometry message's twist depends on `child_frame_id`, and a sender
//! that leaves frames empty has not said what it sends.

use nalgebra::{Quaternion as NaQuaternion, UnitQuaternion, Vector3 as NaVector3};
use serde::{Deserialize, Serialize};

use quad_control::{BindingLimits, ControlOutput, ControllerKind, FlightState, Reference};

// InputError lives in a leaf module (`Time` and the tf2 names return it too);
// re-exported here for the path `quad_msgs::convert::InputError`.
pub use crate::error::InputError;
use crate::quadrotor::{ControllerStatus, RotorCommand, TrajectoryReference};
use crate::std_types::{
    Header, Odometry, Pose, PoseStamped, PoseWithCovariance, Time, Twist, TwistWithCovariance, Vector3,
};

/// The world frame (REP-105 `odom`, ENU).
pub const ODOM_FRAME: &str = "odom";
/// The body frame (REP-105 `base_link`, FLU).
pub const BASE_LINK_FRAME: &str = "base_link";

/// Relative tolerance on the rotor limits in [`rotor_thrusts_from_command`]:
/// a thrust up to `ROTOR_THRUST_TOLERANCE * max(1 N, max_thrust_n)` outside
/// [0, max_thrust_n] counts as rounding and is clamped in.
pub const ROTOR_THRUST_TOLERANCE: f64 = 1e-9;

/// The most characters of a received frame id kept in an [`InputError`]: a
/// frame id can be megabytes long, the error that names it should not be.
pub const MAX_QUOTED_CHARS: usize = 64;

/// True when `frame_id` names the frame `expected`: equal to it, or ending in
/// `/expected` (a tf prefix such as `uav1/odom` or `/odom`). An empty id is not.
pub fn frame_matches(frame_id: &str, expected: &str) -> bool {
    frame_id == expected
        || frame_id
            .strip_suffix(expected)
            .is_some_and(|prefix| prefix.ends_with('/'))
}

/// `text` as an error may quote it: at most [`MAX_QUOTED_CHARS`] characters,
/// and the length in bytes when it was cut.
fn quoted(text: &str) -> String {
    match text.char_indices().nth(MAX_QUOTED_CHARS) {
        None => text.to_owned(),
        Some((cut, _)) => format!("{}... ({} bytes)", &text[..cut], text.len()),
    }
}

fn check_frame(field: &'static str, found: &str, expected: &'static str) -> Result<(), InputError> {
    if frame_matches(found, expected) {
        Ok(())
    } else {
        Err(InputError::WrongFrame {
            field,
            found: quoted(found),
            expected,
        })
    }
}

fn check_limit(name: &'static str, value: f64) -> Result<(), InputError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(InputError::InvalidLimit { name, value })
    }
}

fn finite(field: &'static str, value: f64) -> Result<f64, InputError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(InputError::NonFinite { field })
    }
}

fn finite_vector(field: &'static str, x: f64, y: f64, z: f64) -> Result<NaVector3<f64>, InputError> {
    if x.is_finite() && y.is_finite() && z.is_finite() {
        Ok(NaVector3::new(x, y, z))
    } else {
        Err(InputError::NonFinite { field })
    }
}

/// Refuses a magnitude above `limit` (the comparison also refuses a NaN).
fn at_most(field: &'static str, magnitude: f64, limit: f64) -> Result<(), InputError> {
    if magnitude <= limit {
        Ok(())
    } else {
        Err(InputError::TooLarge {
            field,
            magnitude,
            limit,
        })
    }
}

/// The envelope of a believable measured state (odometry). Anything outside is a
/// corrupted message or a vehicle already lost; the controller must not act on it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StateLimits {
    /// Largest distance from the `odom` origin, m. Default: 10 000.
    pub max_position_m: f64,
    /// Largest speed, m/s. Default: 100.
    pub max_speed_mps: f64,
    /// Largest norm of the body angular velocity, rad/s. Default: 100.
    pub max_body_rate_radps: f64,
    /// Largest accepted `|norm - 1|` of the orientation quaternion (within it the
    /// quaternion is normalised). Default: 1e-3.
    pub quaternion_norm_tolerance: f64,
}

impl Default for StateLimits {
    fn default() -> Self {
        Self {
            max_position_m: 10_000.0,
            max_speed_mps: 100.0,
            max_body_rate_radps: 100.0,
            quaternion_norm_tolerance: 1e-3,
        }
    }
}

impl StateLimits {
    /// Checks that every limit is positive and finite.
    pub fn validate(&self) -> Result<(), InputError> {
        check_limit("max_position_m", self.max_position_m)?;
        check_limit("max_speed_mps", self.max_speed_mps)?;
        check_limit("max_body_rate_radps", self.max_body_rate_radps)?;
        check_limit("quaternion_norm_tolerance", self.quaternion_norm_tolerance)
    }
}

/// The envelope of an acceptable reference: a reference outside it is refused
/// (and the controller keeps its last good one).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceLimits {
    /// Largest distance of the reference position from the `odom` origin, m. Default: 1000.
    pub max_position_m: f64,
    /// Largest reference speed, m/s. Default: 20.
    pub max_speed_mps: f64,
    /// Largest reference acceleration, m/s^2. Default: 20.
    pub max_acceleration_mps2: f64,
    /// Largest reference jerk, m/s^3. Default: 200.
    pub max_jerk_mps3: f64,
    /// Largest |yaw rate|, rad/s. Default: 10.
    pub max_yaw_rate_radps: f64,
    /// Largest |yaw acceleration|, rad/s^2. Default: 100.
    pub max_yaw_acceleration_radps2: f64,
}

impl Default for ReferenceLimits {
    fn default() -> Self {
        Self {
            max_position_m: 1000.0,
            max_speed_mps: 20.0,
            max_acceleration_mps2: 20.0,
            max_jerk_mps3: 200.0,
            max_yaw_rate_radps: 10.0,
            max_yaw_acceleration_radps2: 100.0,
        }
    }
}

impl ReferenceLimits {
    /// Checks that every limit is positive and finite.
    pub fn validate(&self) -> Result<(), InputError> {
        check_limit("max_position_m", self.max_position_m)?;
        check_limit("max_speed_mps", self.max_speed_mps)?;
        check_limit("max_acceleration_mps2", self.max_acceleration_mps2)?;
        check_limit("max_jerk_mps3", self.max_jerk_mps3)?;
        check_limit("max_yaw_rate_radps", self.max_yaw_rate_radps)?;
        check_limit("max_yaw_acceleration_radps2", self.max_yaw_acceleration_radps2)
    }
}

/// The odometry message of a flight state, as REP-105 and `nav_msgs/Odometry` say:
/// `header.frame_id = "odom"`, `child_frame_id = "base_link"`, the pose of
/// `base_link` in `odom`, the twist in `base_link` (linear: `R^T v_world`; angular:
/// the body rates).
///
/// Both covariances are zero: the simulator publishes its exact state (ground
/// truth), and the controller does not read them.
pub fn odometry_from_state(stamp: Time, state: &FlightState) -> Odometry {
    let body_velocity = state.attitude.inverse_transform_vector(&state.velocity_mps);
    Odometry {
        header: Header::new(stamp, ODOM_FRAME),
        child_frame_id: BASE_LINK_FRAME.to_owned(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: state.position_m.into(),
                orientation: state.attitude.into(),
            },
            covariance: [0.0; 36],
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: body_velocity.into(),
                angular: state.body_rates_radps.into(),
            },
            covariance: [0.0; 36],
        },
    }
}

/// The flight state of an odometry message, checked.
///
/// Refuses (in this order): frame ids other than `odom` / `base_link` (see the
/// module docs); a non-finite position, orientation, linear or angular velocity;
/// an orientation quaternion whose norm differs from 1 by more than
/// `limits.quaternion_norm_tolerance` (within it the quaternion is normalised);
/// a position, speed or body rate beyond `limits`; and invalid `limits`.
/// The covariances are not read. The stamp is not checked here (see
/// [`Time::checked_seconds`]).
pub fn flight_state_from_odometry(odometry: &Odometry, limits: &StateLimits) -> Result<FlightState, InputError> {
    limits.validate()?;
    check_frame("header.frame_id", &odometry.header.frame_id, ODOM_FRAME)?;
    check_frame("child_frame_id", &odometry.child_frame_id, BASE_LINK_FRAME)?;

    let pose = &odometry.pose.pose;
    let twist = &odometry.twist.twist;
    let position_m = finite_vector("pose.pose.position", pose.position.x, pose.position.y, pose.position.z)?;
    let o = pose.orientation;
    if !(o.x.is_finite() && o.y.is_finite() && o.z.is_finite() && o.w.is_finite()) {
        return Err(InputError::NonFinite {
            field: "pose.pose.orientation",
        });
    }
    let body_velocity = finite_vector("twist.twist.linear", twist.linear.x, twist.linear.y, twist.linear.z)?;
    let body_rates_radps = finite_vector("twist.twist.angular", twist.angular.x, twist.angular.y, twist.angular.z)?;

    let raw = NaQuaternion::new(o.w, o.x, o.y, o.z);
    let norm = raw.norm();
    // `norm` is not NaN here: every component was checked finite (an overflow gives +inf).
    if (norm - 1.0).abs() > limits.quaternion_norm_tolerance {
        return Err(InputError::NotUnitQuaternion {
            field: "pose.pose.orientation",
            norm,
            tolerance: limits.quaternion_norm_tolerance,
        });
    }
    let attitude = UnitQuaternion::from_quaternion(raw);

    at_most("pose.pose.position", position_m.norm(), limits.max_position_m)?;
    at_most("twist.twist.linear", body_velocity.norm(), limits.max_speed_mps)?;
    at_most(
        "twist.twist.angular",
        body_rates_radps.norm(),
        limits.max_body_rate_radps,
    )?;

    Ok(FlightState {
        position_m,
        velocity_mps: attitude.transform_vector(&body_velocity),
        attitude,
        body_rates_radps,
    })
}

/// The message of a reference, in frame `odom`.
pub fn reference_to_msg(stamp: Time, reference: &Reference) -> TrajectoryReference {
    TrajectoryReference {
        header: Header::new(stamp, ODOM_FRAME),
        position: reference.position_m.into(),
        velocity: reference.velocity_mps.into(),
        acceleration: reference.acceleration_mps2.into(),
        jerk: reference.jerk_mps3.into(),
        yaw: reference.yaw_rad,
        yaw_rate: reference.yaw_rate_radps,
        yaw_acceleration: reference.yaw_acceleration_radps2,
    }
}

/// The reference of a message, checked: `header.frame_id` must be `odom` (see the
/// module docs), every field finite, and the position, speed, acceleration, jerk,
/// yaw rate and yaw acceleration within `limits` (yaw itself may be any finite
/// angle; the controllers wrap it). Invalid `limits` are refused too.
pub fn reference_from_msg(msg: &TrajectoryReference, limits: &ReferenceLimits) -> Result<Reference, InputError> {
    limits.validate()?;
    check_frame("header.frame_id", &msg.header.frame_id, ODOM_FRAME)?;
    let vector = |field, v: &Vector3| finite_vector(field, v.x, v.y, v.z);
    let p = &msg.position;
    let position_m = finite_vector("position", p.x, p.y, p.z)?;
    let velocity_mps = vector("velocity", &msg.velocity)?;
    let acceleration_mps2 = vector("acceleration", &msg.acceleration)?;
    let jerk_mps3 = vector("jerk", &msg.jerk)?;
    let yaw_rad = finite("yaw", msg.yaw)?;
    let yaw_rate_radps = finite("yaw_rate", msg.yaw_rate)?;
    let yaw_acceleration_radps2 = finite("yaw_acceleration", msg.yaw_acceleration)?;

    at_most("position", position_m.norm(), limits.max_position_m)?;
    at_most("velocity", velocity_mps.norm(), limits.max_speed_mps)?;
    at_most("acceleration", acceleration_mps2.norm(), limits.max_acceleration_mps2)?;
    at_most("jerk", jerk_mps3.norm(), limits.max_jerk_mps3)?;
    at_most("yaw_rate", yaw_rate_radps.abs(), limits.max_yaw_rate_radps)?;
    at_most(
        "yaw_acceleration",
        yaw_acceleration_radps2.abs(),
        limits.max_yaw_acceleration_radps2,
    )?;

    Ok(Reference {
        position_m,
        velocity_mps,
        acceleration_mps2,
        jerk_mps3,
        yaw_rad,
        yaw_rate_radps,
        yaw_acceleration_radps2,
    })
}

/// Accepted deviation from unit norm of a set-point's orientation: hand-typed
/// quaternions (`ros2 topic pub`) carry a few digits.
pub const SETPOINT_QUATERNION_TOLERANCE: f64 = 1e-3;

/// The reference of a `geometry_msgs/PoseStamped` set-point, checked: frame
/// `odom`, position finite and within `limits`, orientation finite and unit
/// (within [`SETPOINT_QUATERNION_TOLERANCE`]). The set-point gives position and
/// yaw (the heading of the orientation); velocity, acceleration and the yaw rates
/// are zero: hold there.
pub fn reference_from_pose(msg: &PoseStamped, limits: &ReferenceLimits) -> Result<Reference, InputError> {
    limits.validate()?;
    check_frame("header.frame_id", &msg.header.frame_id, ODOM_FRAME)?;
    let p = &msg.pose.position;
    let position_m = finite_vector("pose.position", p.x, p.y, p.z)?;
    at_most("pose.position", position_m.norm(), limits.max_position_m)?;
    let o = msg.pose.orientation;
    if !(o.x.is_finite() && o.y.is_finite() && o.z.is_finite() && o.w.is_finite()) {
        return Err(InputError::NonFinite {
            field: "pose.orientation",
        });
    }
    let raw = NaQuaternion::new(o.w, o.x, o.y, o.z);
    let norm = raw.norm();
    if (norm - 1.0).abs() > SETPOINT_QUATERNION_TOLERANCE {
        return Err(InputError::NotUnitQuaternion {
            field: "pose.orientation",
            norm,
            tolerance: SETPOINT_QUATERNION_TOLERANCE,
        });
    }
    let (_, _, yaw_rad) = UnitQuaternion::from_quaternion(raw).euler_angles();
    Ok(Reference::hold(position_m, yaw_rad))
}

/// The rotor command of a controller output, in frame `base_link`: the rotor
/// thrusts of the allocation, the wrench they achieve (equal to the requested
/// wrench unless a rotor limit bound) and which limits bound.
pub fn rotor_command_from_output(stamp: Time, output: &ControlOutput) -> RotorCommand {
    let allocation = &output.allocation;
    let limits = &output.limits;
    RotorCommand {
        header: Header::new(stamp, BASE_LINK_FRAME),
        collective_thrust_n: allocation.achieved.thrust_n,
        moment_nm: allocation.achieved.moment_nm.into(),
        rotor_thrusts_n: allocation.rotor_thrusts_n,
        saturated: output.saturated(),
        rotor_floor: limits.rotor_floor,
        rotor_ceiling: limits.rotor_ceiling,
        tilt_limit: limits.tilt,
        thrust_boost_cap: limits.thrust_boost,
    }
}

/// The limits a command says bound (the plant records them with the step it
/// flies on the command, as the in-process loop does with the controller's output).
pub fn limits_from_command(command: &RotorCommand) -> BindingLimits {
    BindingLimits {
        rotor_floor: command.rotor_floor,
        rotor_ceiling: command.rotor_ceiling,
        tilt: command.tilt_limit,
        thrust_boost: command.thrust_boost_cap,
    }
}

const ROTOR_FIELDS: [&str; 4] = [
    "rotor_thrusts_n[0]",
    "rotor_thrusts_n[1]",
    "rotor_thrusts_n[2]",
    "rotor_thrusts_n[3]",
];

/// The rotor thrusts of a command, checked: `header.frame_id` must be `base_link`
/// (see the module docs), every number finite (the wrench fields too, though the
/// plant acts on the rotor thrusts only), and each rotor thrust within
/// [0, `max_thrust_n`] up to [`ROTOR_THRUST_TOLERANCE`] (such rounding is clamped
/// away). `max_thrust_n` must be positive and finite.
///
/// `max_thrust_n` is the limit the sender allocates against: a plant whose real
/// rotors are weaker than the controller's model should pass the controller's
/// nominal limit here and let its own rotor model saturate.
pub fn rotor_thrusts_from_command(command: &RotorCommand, max_thrust_n: f64) -> Result<[f64; 4], InputError> {
    check_limit("max_thrust_n", max_thrust_n)?;
    check_frame("header.frame_id", &command.header.frame_id, BASE_LINK_FRAME)?;
    finite("collective_thrust_n", command.collective_thrust_n)?;
    let m = &command.moment_nm;
    finite_vector("moment_nm", m.x, m.y, m.z)?;
    let tolerance = ROTOR_THRUST_TOLERANCE * max_thrust_n.max(1.0);
    let mut thrusts = [0.0; 4];
    for ((out, &value), field) in thrusts.iter_mut().zip(&command.rotor_thrusts_n).zip(ROTOR_FIELDS) {
        let value = finite(field, value)?;
        if !(-tolerance..=max_thrust_n + tolerance).contains(&value) {
            return Err(InputError::OutOfRange {
                field,
                value,
                min: 0.0,
                max: max_thrust_n,
            });
        }
        *out = value.clamp(0.0, max_thrust_n);
    }
    Ok(thrusts)
}

/// The controller node's counters and flags that go into the status message
/// beside the controller's own telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StatusCounters {
    /// Odometry messages rejected so far (non-finite or absurd).
    pub rejected_odometry: u64,
    /// References rejected so far.
    pub rejected_references: u64,
    /// True while the controller commands its failsafe output (stale odometry).
    pub failsafe_active: bool,
    /// The flight has lost the reference so far (see `ControllerStatus::lost_track`).
    pub lost_track: bool,
    /// Other participants' writers of the command topic (see
    /// `ControllerStatus::other_command_writers`).
    pub other_command_writers: u32,
}

/// The status message of a controller's telemetry, in frame `odom`. A controller
/// without a Lyapunov function (PID) gets `has_lyapunov = false` and zeros.
pub fn status_to_msg(
    stamp: Time,
    kind: ControllerKind,
    status: &quad_control::ControllerStatus,
    counters: &StatusCounters,
) -> ControllerStatus {
    ControllerStatus {
        header: Header::new(stamp, ODOM_FRAME),
        active_controller: kind.as_str().to_owned(),
        position_error: status.position_error_m.into(),
        attitude_error: status.attitude_error_rad.into(),
        has_lyapunov: status.lyapunov.is_some(),
        lyapunov: status.lyapunov.unwrap_or([0.0; 6]),
        saturated: status.saturated,
        desired_roll_pitch: status.desired_roll_pitch_rad,
        rejected_odometry: counters.rejected_odometry,
        rejected_references: counters.rejected_references,
        failsafe_active: counters.failsafe_active,
        rotor_floor: status.limits.rotor_floor,
        rotor_ceiling: status.limits.rotor_ceiling,
        tilt_limit: status.limits.tilt,
        thrust_boost_cap: status.limits.thrust_boost,
        lost_track: counters.lost_track,
        other_command_writers: counters.other_command_writers,
    }
}

#[cfg(test)]
mod tests;
