//! The node's wall-clock pacing around the flight: when a lock-step plant
//! re-sends a step that waits for its command, and how long it still reads
//! references once the last step is flown.

use std::time::{Duration, Instant};

use super::PlantCore;

/// After the last step, the longest the node still reads references (those of
/// the last steps may be on their way; the report counts any step still
/// without one), wall time.
pub const REFERENCE_DRAIN: Duration = Duration::from_secs(2);

impl PlantCore {
    /// After the flight, at `now`: until when the node should still read
    /// references, or `None` when every flown step has its own already (or the
    /// flight was interrupted: nobody waits for its figures).
    pub fn reference_drain_until(&self, now: Instant, interrupted: bool) -> Option<Instant> {
        (!interrupted && !self.all_recorded()).then(|| now + REFERENCE_DRAIN)
    }
}

/// The lock-step plant's wait before it re-sends a step's odometry and
/// `/clock`: [`FIRST_REPEAT`] after the step, then doubling up to
/// `republish_period_s`. A message lost on the link is the last one of its
/// stream until the step is answered, so nothing tells the reader it is
/// missing but the writer's periodic HEARTBEAT or a re-send: at a flat 0.2 s,
/// 1 % loss on a relayed link took lock-step from 1,464 to 216 steps/s and
/// 10 % to under 10 (docs/nodes.md). A controller that is simply not there
/// gets a re-send every `republish_period_s` after the first few.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RepeatDelay {
    now: Duration,
    longest: Duration,
}

/// The first re-send of a step, wall time.
pub const FIRST_REPEAT: Duration = Duration::from_millis(20);

impl RepeatDelay {
    /// The delays of a plant whose `republish_period_s` is `longest`.
    pub fn new(longest: Duration) -> Self {
        Self {
            now: FIRST_REPEAT.min(longest),
            longest,
        }
    }

    /// How long after the last send the next re-send is due.
    pub fn delay(&self) -> Duration {
        self.now
    }

    /// The step was re-sent: the next wait doubles, up to the longest.
    pub fn repeated(&mut self) {
        self.now = (self.now * 2).min(self.longest);
    }

    /// A new step was sent: the waits start again from the first.
    pub fn stepped(&mut self) {
        self.now = FIRST_REPEAT.min(self.longest);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_waiting_step_is_resent_soon_then_less_often_up_to_the_period() {
        let mut repeat = RepeatDelay::new(Duration::from_millis(200));
        let mut delays = vec![repeat.delay()];
        for _ in 0..5 {
            repeat.repeated();
            delays.push(repeat.delay());
        }
        assert_eq!(delays, [20, 40, 80, 160, 200, 200].map(Duration::from_millis));
        repeat.stepped();
        assert_eq!(repeat.delay(), Duration::from_millis(20));
        assert_eq!(
            RepeatDelay::new(Duration::from_millis(5)).delay(),
            Duration::from_millis(5),
            "a period below the first re-send"
        );
    }
}
