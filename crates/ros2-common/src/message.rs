//! ROS 2 message type names.

/// The ROS name of a message type: `PACKAGE/msg/NAME`.
///
/// `ros2-client` wants the package and the type name separately
/// (`MessageTypeName::new(T::PACKAGE, T::NAME)`).
pub trait RosMessageType {
    /// The ROS package, e.g. `nav_msgs`.
    const PACKAGE: &'static str;
    /// The type name within the package, e.g. `Odometry`.
    const NAME: &'static str;

    /// `PACKAGE/msg/NAME`, e.g. `nav_msgs/msg/Odometry`.
    fn ros_type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// The DDS type name, `PACKAGE::msg::dds_::NAME_`, e.g. `nav_msgs::msg::dds_::Odometry_`.
    fn dds_type_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }
}
