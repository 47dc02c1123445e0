//! When the controller re-creates its DDS participant.

use std::time::Instant;

/// The longest wait between two re-connections, s.
const RECONNECT_DELAY_CAP_S: f64 = 60.0;

/// When the controller re-creates its DDS participant.
///
/// rustdds 0.15 joins its multicast groups on the interfaces present when the
/// participant starts; a host whose interface goes and comes back (a link flap,
/// `docker network disconnect` and `connect`) never receives the plant's
/// multicast odometry again (docs/docker.md, finding 2). A new participant joins
/// them again. Only after having flown (a controller started before the plant
/// waits as long as it takes), and with a delay that doubles at each attempt that
/// brings no odometry, up to 60 s (`RECONNECT_DELAY_CAP_S`), so a controller whose
/// plant has simply ended does not churn.
#[derive(Debug, Clone, PartialEq)]
pub struct Reconnection {
    after_s: f64,
    delay_s: f64,
    last_attempt: Option<Instant>,
    attempts_without_odometry: u32,
    total: u32,
}

impl Reconnection {
    /// Re-connects after `after_s` without odometry; 0 never.
    pub fn new(after_s: f64) -> Self {
        Self {
            after_s,
            delay_s: after_s,
            last_attempt: None,
            attempts_without_odometry: 0,
            total: 0,
        }
    }

    /// Whether to re-create the participant now, the last odometry having come at
    /// `last_odometry` (never: no).
    pub fn due(&self, last_odometry: Option<Instant>, now: Instant) -> bool {
        let Some(last_odometry) = last_odometry else {
            return false;
        };
        if self.after_s <= 0.0 {
            return false;
        }
        let since = self.last_attempt.map_or(last_odometry, |t| t.max(last_odometry));
        now.saturating_duration_since(since).as_secs_f64() > self.delay_s
    }

    /// A re-connection was made at `now`: the next waits twice as long.
    pub fn attempted(&mut self, now: Instant) {
        self.last_attempt = Some(now);
        self.attempts_without_odometry += 1;
        self.total += 1;
        self.delay_s = (self.delay_s * 2.0).min(RECONNECT_DELAY_CAP_S.max(self.after_s));
    }

    /// Odometry arrived: returns how many attempts it took, when there were any.
    pub fn odometry_back(&mut self) -> Option<u32> {
        self.delay_s = self.after_s;
        let attempts = std::mem::take(&mut self.attempts_without_odometry);
        (attempts > 0).then_some(attempts)
    }

    /// Re-connections so far.
    pub fn total(&self) -> u32 {
        self.total
    }

    /// The current delay, s.
    pub fn delay_s(&self) -> f64 {
        self.delay_s
    }
}
