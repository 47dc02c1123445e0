//! # quad-node-core
//!
//! What the `plant` and `controller` nodes decide, as state machines that take
//! messages and the time and return messages and notices: lock-step pairing of
//! odometry and references, failsafe entry and exit, bumpless controller swaps,
//! when to re-connect, and the plant's flight through the same
//! [`quad_sim::Flight`] and [`quad_sim::MetricsRecorder`] the in-process loop
//! uses. No DDS and no clock inside: every handler is given `now` (a monotonic
//! [`std::time::Instant`] the node reads once per event), so each decision is
//! unit-tested here without a network or a sleep, and the binaries only
//! subscribe, convert, call a core and publish.

pub mod controller;
pub mod plant;

use quad_msgs::Time;

/// How loud a notice is (the binaries log it to `/rosout` and stderr).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Normal operation worth knowing (a swap, a failsafe released).
    Info,
    /// Something is off and the node copes (rejected input, failsafe).
    Warn,
    /// Something is wrong (the vehicle is lost, a change could not be applied).
    Error,
}

/// Something a core wants said.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Notice {
    /// How loud.
    pub level: Level,
    /// What, in a sentence.
    pub text: String,
}

impl Notice {
    fn info(text: impl Into<String>) -> Self {
        Self {
            level: Level::Info,
            text: text.into(),
        }
    }
    fn warn(text: impl Into<String>) -> Self {
        Self {
            level: Level::Warn,
            text: text.into(),
        }
    }
    fn error(text: impl Into<String>) -> Self {
        Self {
            level: Level::Error,
            text: text.into(),
        }
    }
}

/// Text from the network shortened for the log: a message field can be
/// megabytes long, a log line should not be.
pub fn bounded(text: &str) -> String {
    const MAX_CHARS: usize = 300;
    match text.char_indices().nth(MAX_CHARS) {
        None => text.to_owned(),
        Some((cut, _)) => format!("{}... ({} bytes in all)", &text[..cut], text.len()),
    }
}

/// A stamp as an ordered key (`Time` is `sec` + `nanosec`).
pub fn stamp_key(t: &Time) -> (i32, u32) {
    (t.sec, t.nanosec)
}

/// The stamp of step `k`: `k * dt`, rounded to the nanosecond the same way in
/// every node, so the lock-step match of odometry, reference and command is exact.
pub fn step_stamp(k: usize, dt_s: f64) -> Time {
    // Only a flight of more than 2^31 s would fail, and Scenario::validate bounds
    // a flight far below that.
    Time::from_seconds(k as f64 * dt_s).unwrap_or_default()
}
