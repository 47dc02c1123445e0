//! QoS profiles.

use std::time::Duration;

use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::QosProfile;

/// Reliable, keep-last 10, volatile: what rclpy's default publisher and
/// subscriber use, so rclpy tools match the nodes with no QoS arguments.
/// (ros2-client 0.12's own subscription default is best-effort with depth 1.)
pub fn reliable() -> QosProfile {
    reliable_with_depth(10)
}

/// As [`reliable`] with a deeper history, for streams published in bursts (with
/// depth 10 a burst longer than 10 would overwrite samples before a reliable
/// reader has them).
pub fn reliable_with_depth(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(100)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// What tf2_ros's `DynamicBroadcasterQoS` is (`rclcpp::QoS(100)`): reliable,
/// keep-last 100, volatile; for `/tf`.
pub fn tf() -> QosProfile {
    reliable_with_depth(100)
}

/// What tf2_ros's `StaticBroadcasterQoS` is: reliable, keep-last 1,
/// transient-local, so a listener that starts later still gets the fixed
/// frames; for `/tf_static`.
pub fn tf_static() -> QosProfile {
    reliable_with_depth(1).durability(Durability::TransientLocal)
}

/// Reliable, keep-last 1, transient-local: a value set once that a reader
/// started later still gets (as `robot_state_publisher`'s `robot_description`);
/// the plant's `scenario`.
pub fn latched() -> QosProfile {
    tf_static()
}
