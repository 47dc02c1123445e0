//! Serde mirrors of the standard ROS 2 messages the nodes use. Field order and
//! types follow the ROS 2 Jazzy `.msg` definitions exactly (checked by
//! `tests/msg_layout.rs`); the field docs give units and frames.

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

use crate::error::InputError;

/// `builtin_interfaces/msg/Time`: a point in time (ROS time or simulated time).
///
/// The normal form has `nanosec < 1_000_000_000`; [`Time::from_seconds`] produces
/// only that form and [`Time::checked_seconds`] refuses any other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, Default)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds past `sec`, in [0, 1e9).
    pub nanosec: u32,
}

const NANOS_PER_SEC: u32 = 1_000_000_000;

impl Time {
    /// The time `seconds` after the epoch (of ROS time, or of the simulation),
    /// rounded to the nearest nanosecond.
    ///
    /// Times here are never negative: a negative, non-finite or too large value
    /// (beyond `i32::MAX` s, the year 2038 in system time) is an error.
    pub fn from_seconds(seconds: f64) -> Result<Self, InputError> {
        if !(seconds.is_finite() && seconds >= 0.0 && seconds < f64::from(i32::MAX) + 1.0) {
            return Err(InputError::InvalidTime { seconds });
        }
        let whole = seconds.floor();
        // Exact in f64: `seconds` and its floor share their leading bits.
        let fraction = seconds - whole;
        let mut nanosec = (fraction * f64::from(NANOS_PER_SEC)).round();
        let mut whole = whole;
        if nanosec >= f64::from(NANOS_PER_SEC) {
            nanosec = 0.0;
            whole += 1.0;
        }
        if whole > f64::from(i32::MAX) {
            return Err(InputError::InvalidTime { seconds });
        }
        // Both casts are exact: `whole` is an integer in [0, i32::MAX] and `nanosec`
        // an integer in [0, 1e9).
        Ok(Self {
            sec: whole as i32,
            nanosec: nanosec as u32,
        })
    }

    /// Seconds since the epoch, as `sec + nanosec * 1e-9` (no check of the form).
    pub fn as_seconds(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// Seconds since the epoch, refusing a negative `sec` or a `nanosec` of a
    /// second or more (a malformed stamp).
    pub fn checked_seconds(&self) -> Result<f64, InputError> {
        if self.sec < 0 || self.nanosec >= NANOS_PER_SEC {
            return Err(InputError::InvalidStamp {
                sec: self.sec,
                nanosec: self.nanosec,
            });
        }
        Ok(self.as_seconds())
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Header {
    /// When the data was valid.
    pub stamp: Time,
    /// The frame the data is expressed in (tf2 name, e.g. `odom`, `base_link`).
    pub frame_id: String,
}

impl Header {
    /// A header with `stamp` in frame `frame_id`.
    pub fn new(stamp: Time, frame_id: &str) -> Self {
        Self {
            stamp,
            frame_id: frame_id.to_owned(),
        }
    }
}

/// `geometry_msgs/msg/Vector3`: a free vector (its frame comes from the message
/// that holds it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Vector3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

/// `geometry_msgs/msg/Point`: a position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Point {
    /// x coordinate.
    pub x: f64,
    /// y coordinate.
    pub y: f64,
    /// z coordinate.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`: an orientation, `w + x i + y j + z k`.
///
/// The default is the identity (`w = 1`), as in the ROS 2 `.msg` file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// i component.
    pub x: f64,
    /// j component.
    pub y: f64,
    /// k component.
    pub z: f64,
    /// Real part.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose {
    /// Position, m.
    pub position: Point,
    /// Orientation: rotation from the child frame to the parent frame.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`: the set-point type every ROS tool can
/// publish (`ros2 topic pub`, RViz's goal tool, planners).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct PoseStamped {
    /// Stamp and frame of the pose.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6x6 covariance of (x, y, z, rotation about x, y, z), m^2, m rad, rad^2.
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major 6x6 covariance of (vx, vy, vz, wx, wy, wz).
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `nav_msgs/msg/Odometry`: the pose in `header.frame_id` and the twist in
/// `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Odometry {
    /// `frame_id`: the frame of the pose (here `odom`).
    pub header: Header,
    /// The frame of the twist (here `base_link`).
    pub child_frame_id: String,
    /// Pose of `child_frame_id` in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// Velocity of `child_frame_id`, expressed in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

/// `rosgraph_msgs/msg/Clock`: simulated time on `/clock`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Clock {
    /// The current simulated time.
    pub clock: Time,
}

/// `geometry_msgs/msg/Transform`: where a child frame is in its parent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Transform {
    /// The child frame's origin in the parent frame, m.
    pub translation: Vector3,
    /// Rotation from the child frame to the parent frame.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: one edge of the tf2 tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TransformStamped {
    /// `stamp`: when the transform holds; `frame_id`: the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child frame in the parent frame.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`: what `/tf` and `/tf_static` carry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TFMessage {
    /// The transforms, each stamped.
    pub transforms: Vec<TransformStamped>,
}

/// `nav_msgs/msg/Path`: poses in `header.frame_id`, oldest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Path {
    /// `stamp`: the newest pose's; `frame_id`: the frame of every pose.
    pub header: Header,
    /// The poses.
    pub poses: Vec<PoseStamped>,
}

/// `std_msgs/msg/String` (the Rust name avoids `std::string::String`; serde and
/// ROS see `String`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename = "String")]
pub struct StringMessage {
    /// The text.
    pub data: String,
}

impl crate::RosMessageType for StringMessage {
    const PACKAGE: &'static str = "std_msgs";
    const NAME: &'static str = "String";
}

crate::ros_message_types! {
    Time => "builtin_interfaces",
    Header => "std_msgs",
    Vector3 => "geometry_msgs",
    Point => "geometry_msgs",
    Quaternion => "geometry_msgs",
    Pose => "geometry_msgs",
    PoseStamped => "geometry_msgs",
    PoseWithCovariance => "geometry_msgs",
    Twist => "geometry_msgs",
    TwistWithCovariance => "geometry_msgs",
    Odometry => "nav_msgs",
    Clock => "rosgraph_msgs",
    Transform => "geometry_msgs",
    TransformStamped => "geometry_msgs",
    TFMessage => "tf2_msgs",
    Path => "nav_msgs",
}

/// `From` both ways between `nalgebra::Vector3<f64>` and a message of three
/// `f64` fields `x`, `y`, `z` (a vector or a point: ROS tells them apart, the
/// conversion does not).
macro_rules! xyz_from_nalgebra {
    ($($msg:ident),+) => {$(
        impl From<nalgebra::Vector3<f64>> for $msg {
            fn from(v: nalgebra::Vector3<f64>) -> Self {
                Self { x: v.x, y: v.y, z: v.z }
            }
        }

        impl From<$msg> for nalgebra::Vector3<f64> {
            fn from(v: $msg) -> Self {
                Self::new(v.x, v.y, v.z)
            }
        }
    )+};
}

xyz_from_nalgebra!(Vector3, Point);

impl From<nalgebra::UnitQuaternion<f64>> for Quaternion {
    fn from(q: nalgebra::UnitQuaternion<f64>) -> Self {
        Self {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }
    }
}

impl From<Quaternion> for nalgebra::Quaternion<f64> {
    /// The raw quaternion (not normalised; see
    /// [`crate::flight_state_from_odometry`] for the checked conversion).
    fn from(q: Quaternion) -> Self {
        Self::new(q.w, q.x, q.y, q.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RosMessageType;

    #[test]
    fn seconds_round_trip_to_the_nanosecond() {
        for s in [0.0, 1e-9, 0.001, 1.5, 12.345_678_901, 3600.25, 86_400.000_000_001] {
            let t = Time::from_seconds(s).expect("valid");
            assert!(t.nanosec < NANOS_PER_SEC);
            assert!((t.as_seconds() - s).abs() <= 0.5e-9 + s * f64::EPSILON, "{s} -> {t:?}");
            assert_eq!(Time::from_seconds(t.as_seconds()).expect("valid"), t);
        }
        assert_eq!(
            Time::from_seconds(12.345_678_901).expect("valid"),
            Time {
                sec: 12,
                nanosec: 345_678_901
            }
        );
    }

    #[test]
    fn seconds_just_below_a_whole_second_round_up_into_it() {
        let t = Time::from_seconds(2.999_999_999_9).expect("valid");
        assert_eq!(t, Time { sec: 3, nanosec: 0 });
    }

    #[test]
    fn negative_non_finite_and_too_late_times_are_refused() {
        for s in [-1e-9, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 3e9] {
            assert!(
                matches!(Time::from_seconds(s), Err(InputError::InvalidTime { .. })),
                "{s}"
            );
        }
        assert!(Time::from_seconds(f64::from(i32::MAX)).is_ok());
    }

    #[test]
    fn malformed_stamps_are_refused() {
        assert!(Time {
            sec: 1,
            nanosec: NANOS_PER_SEC
        }
        .checked_seconds()
        .is_err());
        assert!(Time { sec: -1, nanosec: 0 }.checked_seconds().is_err());
        assert_eq!(
            Time {
                sec: 2,
                nanosec: 500_000_000
            }
            .checked_seconds(),
            Ok(2.5)
        );
    }

    #[test]
    fn the_default_quaternion_is_the_identity_as_in_ros() {
        assert_eq!(Quaternion::default().w, 1.0);
        assert_eq!(Pose::default().orientation, Quaternion::default());
    }

    #[test]
    fn type_names_follow_ros_and_dds_conventions() {
        assert_eq!(Odometry::ros_type_name(), "nav_msgs/msg/Odometry");
        assert_eq!(Odometry::dds_type_name(), "nav_msgs::msg::dds_::Odometry_");
        assert_eq!(Clock::dds_type_name(), "rosgraph_msgs::msg::dds_::Clock_");
        assert_eq!(Time::ros_type_name(), "builtin_interfaces/msg/Time");
    }
}
