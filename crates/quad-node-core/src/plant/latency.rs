//! The odometry-to-command latency figures of the plant.

use std::collections::BTreeMap;
use std::time::Instant;

use quad_msgs::{stamp_key, Time};

/// Odometry stamps remembered for the latency figure, at the most (real time
/// publishes odometries that are never answered).
const LATENCY_WINDOW: usize = 10_000;

/// Odometry-to-command latency, recorded with bounded memory: over the whole
/// flight, and once the start-up is over (see [`super::FlightSummary::startup_end_s`]).
pub(super) struct Latency {
    published_at: BTreeMap<(i32, u32), Instant>,
    pub(super) histogram: hdrhistogram::Histogram<u64>,
    pub(super) after_startup: hdrhistogram::Histogram<u64>,
}

/// 1 us to 1000 s at 3 significant figures: a few tens of kilobytes.
fn latency_histogram() -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::new_with_bounds(1, 1_000_000_000, 3)
        .expect("constant bounds: low >= 1, high >= 2 low, 3 significant figures")
}

impl Latency {
    pub(super) fn new() -> Self {
        Self {
            published_at: BTreeMap::new(),
            histogram: latency_histogram(),
            after_startup: latency_histogram(),
        }
    }

    pub(super) fn sent(&mut self, stamp: Time, now: Instant) {
        self.published_at.entry(stamp_key(&stamp)).or_insert(now);
        while self.published_at.len() > LATENCY_WINDOW {
            self.published_at.pop_first();
        }
    }

    pub(super) fn answered(&mut self, stamp: Time, now: Instant, startup_over: bool) {
        let key = stamp_key(&stamp);
        if let Some(sent) = self.published_at.remove(&key) {
            let us = now.saturating_duration_since(sent).as_micros().max(1);
            let us = u64::try_from(us).unwrap_or(u64::MAX);
            self.histogram.saturating_record(us);
            if startup_over {
                self.after_startup.saturating_record(us);
            }
            // Odometry that was never answered: real time moved on.
            self.published_at = self.published_at.split_off(&key);
        }
    }
}

/// Odometry-to-command latency figures, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LatencyFigures {
    /// Answers measured.
    pub answers: u64,
    /// Median, us.
    pub p50_us: u64,
    /// 99th percentile, us.
    pub p99_us: u64,
    /// Largest, us.
    pub max_us: u64,
}
