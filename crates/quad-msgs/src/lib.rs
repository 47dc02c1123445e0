//! # quad-msgs
//!
//! The wire side of the quadrotor nodes, kept apart from the flight core's compute
//! types:
//!
//! - [`std_types`]: serde mirrors of the standard ROS 2 messages the nodes use
//!   (`builtin_interfaces/Time`, `std_msgs/Header`, the `geometry_msgs` they need,
//!   `nav_msgs/Odometry`, `rosgraph_msgs/Clock`, `tf2_msgs/TFMessage`,
//!   `std_msgs/String`);
//! - [`definitions`]: their `.msg` definitions and the `ros2msg` schemas a
//!   recording (MCAP) stores for them;
//! - [`quadrotor`]: mirrors of this project's `msgs/quadrotor_msgs` package
//!   ([`RotorCommand`], [`TrajectoryReference`], [`ControllerStatus`]);
//! - [`visualization`]: `visualization_msgs/MarkerArray` (and the types it
//!   uses) and the vehicle's markers for RViz and Foxglove;
//! - [`tf`]: the vehicle's tf2 frames (`odom -> base_link`, the rotors) and
//!   their `frame_prefix`;
//! - [`stamp`]: the stamps of the step grid ([`step_stamp`], [`stamp_key`]), the
//!   same in every node, the recorder and the replay;
//! - [`convert`]: the conversions at the node boundary, which reject non-finite
//!   values, absurd magnitudes and wrong frames ([`InputError`] names the field).
//!
//! Each mirror is a plain serde struct whose fields follow the `.msg` file's order
//! and types exactly (that is how `ros2-client` serialises a message to CDR); the
//! test `tests/msg_layout.rs` reads `msgs/quadrotor_msgs/msg/*.msg` and compares
//! them with the structs, and checks the standard types against their ROS
//! definitions. [`RosMessageType`] gives each type's ROS name (`nav_msgs/msg/Odometry`)
//! and its DDS type name (`nav_msgs::msg::dds_::Odometry_`).
//!
//! Frames follow REP-103/105: `odom` is the world frame (ENU), `base_link` the body
//! frame (FLU). This crate does not depend on `ros2-client`, `rustdds` or `tokio`.

pub mod convert;
pub mod definitions;
mod error;
pub mod quadrotor;
pub mod stamp;
pub mod std_types;
pub mod tf;
pub mod visualization;

pub use convert::{
    flight_state_from_odometry, frame_matches, limits_from_command, odometry_from_state, reference_from_msg,
    reference_from_pose, reference_to_msg, rotor_command_from_output, rotor_thrusts_from_command, status_to_msg,
    InputError, ReferenceLimits, StateLimits, StatusCounters, BASE_LINK_FRAME, ODOM_FRAME, ROTOR_THRUST_TOLERANCE,
    SETPOINT_QUATERNION_TOLERANCE,
};
pub use quadrotor::{ControllerStatus, RotorCommand, TrajectoryReference};
pub use stamp::{stamp_key, step_stamp};
pub use std_types::{
    Clock, Header, Odometry, Path, Point, Pose, PoseStamped, PoseWithCovariance, Quaternion, StringMessage, TFMessage,
    Time, Transform, TransformStamped, Twist, TwistWithCovariance, Vector3,
};

pub use ros2_common::RosMessageType;

/// Implements [`RosMessageType`] for a list of `Type => "package"`.
macro_rules! ros_message_types {
    ($($ty:ident => $package:literal),* $(,)?) => {
        $(
            impl $crate::RosMessageType for $ty {
                const PACKAGE: &'static str = $package;
                const NAME: &'static str = stringify!($ty);
            }
        )*
    };
}
pub(crate) use ros_message_types;
