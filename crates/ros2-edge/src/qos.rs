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
