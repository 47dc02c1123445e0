//! Serde mirrors of `msgs/quadrotor_msgs/msg/*.msg`. The field order and types
//! are those of the `.msg` files exactly (checked by `tests/msg_layout.rs`); see the
//! `.msg` files for the wire contract, and [`crate::convert`] for the conversions.

use serde::{Deserialize, Serialize};

use crate::std_types::{Header, Point, Vector3};

/// `quadrotor_msgs/msg/RotorCommand`: the controller's command to the plant, body
/// frame `base_link` (FLU).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct RotorCommand {
    /// `stamp`: the stamp of the odometry message this command answers (lock-step
    /// matching); `frame_id`: `base_link`.
    pub header: Header,
    /// Collective thrust along body +z, N (of `rotor_thrusts_n`: the achieved value).
    pub collective_thrust_n: f64,
    /// Body moments about x (roll), y (pitch), z (yaw), N m (achieved).
    pub moment_nm: Vector3,
    /// Per-rotor thrust commands, N, in PX4 "Quadrotor X" numbering (see
    /// [`quad_model::mixer`]); each in [0, rotor max thrust].
    pub rotor_thrusts_n: [f64; 4],
    /// True when a limit cut what the law asked for (any of the four below).
    pub saturated: bool,
    /// A rotor was asked for less than 0 N.
    pub rotor_floor: bool,
    /// A rotor was asked for more than its maximum thrust.
    pub rotor_ceiling: bool,
    /// The tilt limit cut the position loop's acceleration.
    pub tilt_limit: bool,
    /// The thrust law's tilt compensation was capped.
    pub thrust_boost_cap: bool,
}

/// `quadrotor_msgs/msg/TrajectoryReference`: the desired flight state, world frame
/// `odom` (ENU).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TrajectoryReference {
    /// `stamp`: the time the reference is for; `frame_id`: `odom`.
    pub header: Header,
    /// Position, m.
    pub position: Point,
    /// Velocity, m/s.
    pub velocity: Vector3,
    /// Acceleration, m/s^2.
    pub acceleration: Vector3,
    /// Jerk, m/s^3.
    pub jerk: Vector3,
    /// Yaw, rad.
    pub yaw: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Yaw acceleration, rad/s^2.
    pub yaw_acceleration: f64,
}

/// `quadrotor_msgs/msg/ControllerStatus`: telemetry of the controller's last step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ControllerStatus {
    /// `stamp`: the stamp of the odometry message the step answered; `frame_id`: `odom`.
    pub header: Header,
    /// `pid`, `backstepping` or `integral_backstepping`.
    pub active_controller: String,
    /// Reference minus measured position, world ENU, m.
    pub position_error: Vector3,
    /// Reference minus measured roll, pitch, yaw, rad (yaw wrapped to [-pi, pi]).
    pub attitude_error: Vector3,
    /// False for PID (no Lyapunov function).
    pub has_lyapunov: bool,
    /// V of the x, y, z, roll, pitch, yaw subsystems (0 when `has_lyapunov` is false).
    pub lyapunov: [f64; 6],
    /// True when a limit cut the last command (any of the four at the end).
    pub saturated: bool,
    /// Desired roll and pitch from the position loop, rad.
    pub desired_roll_pitch: [f64; 2],
    /// Count of odometry messages rejected (non-finite or absurd).
    pub rejected_odometry: u64,
    /// Count of references rejected.
    pub rejected_references: u64,
    /// True while the controller commands its failsafe output (stale odometry).
    pub failsafe_active: bool,
    /// Last command: a rotor was asked for less than 0 N.
    pub rotor_floor: bool,
    /// Last command: a rotor was asked for more than its maximum thrust.
    pub rotor_ceiling: bool,
    /// Last command: the tilt limit cut the position loop's acceleration.
    pub tilt_limit: bool,
    /// Last command: the thrust law's tilt compensation was capped.
    pub thrust_boost_cap: bool,
    /// The flight so far: after the scenario's transient, the position error stayed
    /// above `lost_track_error_m` for `lost_track_time_s` without a break (the
    /// verdict `lost_track` of metrics.json, as the controller sees it).
    pub lost_track: bool,
    /// Writers of this controller's command topic in other participants (DDS
    /// discovery): another controller, or a tool, commands the same plant.
    pub other_command_writers: u32,
}

crate::ros_message_types! {
    RotorCommand => "quadrotor_msgs",
    TrajectoryReference => "quadrotor_msgs",
    ControllerStatus => "quadrotor_msgs",
}
