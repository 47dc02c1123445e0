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
pub mod report;

use std::time::{Duration, Instant};

use ros2_common::LogSite;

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
    /// Where in the core it was said (the `/rosout` record's file, function and
    /// line, as rclcpp's would give them).
    pub site: LogSite,
}

/// A [`Notice`] at `level` (`Info`, `Warn`, `Error`) with the `format!` text,
/// said from the place it stands: `notice!(Warn, "rejected odometry: {e}")`.
#[macro_export]
macro_rules! notice {
    ($level:ident, $($text:tt)+) => {
        $crate::Notice {
            level: $crate::Level::$level,
            text: ::std::format!($($text)+),
            site: ::ros2_common::log_site!(),
        }
    };
}

/// Repeated notices of one kind are said once, then counted every this long.
pub const NOTICE_PERIOD: Duration = Duration::from_secs(5);

/// Says a notice of one kind at its first occurrence, then at most once per
/// [`NOTICE_PERIOD`] with the count of those left unsaid since (as
/// `RCLCPP_WARN_THROTTLE` does, plus the count), so a flood of bad input cannot
/// flood the log: one throttle per cause.
#[derive(Debug, Clone, Default)]
pub struct Throttle {
    last_said: Option<Instant>,
    unsaid: u64,
}

impl Throttle {
    /// The notice to say now, if any: `notice` itself the first time, then, once
    /// [`NOTICE_PERIOD`] has passed since the last one said, `notice` with the
    /// count of those swallowed meanwhile; `None` in between.
    pub fn say(&mut self, now: Instant, notice: Notice) -> Option<Notice> {
        if self
            .last_said
            .is_some_and(|t| now.saturating_duration_since(t) < NOTICE_PERIOD)
        {
            self.unsaid += 1;
            return None;
        }
        let text = match std::mem::take(&mut self.unsaid) {
            0 => notice.text,
            n => format!("{} ({n} more like it since the last report)", notice.text),
        };
        self.last_said = Some(now);
        Some(Notice { text, ..notice })
    }

    /// Notices swallowed since the last one said.
    pub fn unsaid(&self) -> u64 {
        self.unsaid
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
