//! Stamps on the step grid: every node, the recorder and the replay stamp step
//! `k` the same way ([`step_stamp`]) and order stamps the same way
//! ([`stamp_key`]), so the lock-step match of odometry, reference and command
//! is exact.

use crate::std_types::Time;

/// A stamp as an ordered key (`Time` is `sec` + `nanosec`).
pub fn stamp_key(t: &Time) -> (i32, u32) {
    (t.sec, t.nanosec)
}

/// The stamp of step `k`: `k * dt`, rounded to the nanosecond the same way in
/// every node, so the lock-step match of odometry, reference and command is exact.
pub fn step_stamp(k: usize, dt_s: f64) -> Time {
    // Only a flight of more than 2^31 s would fail, and quad_sim's
    // Scenario::validate bounds a flight far below that.
    Time::from_seconds(k as f64 * dt_s).unwrap_or_default()
}
