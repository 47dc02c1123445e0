//! A reliable publisher that outlives a matched reader that stops acknowledging.
//!
//! rustdds 0.15's reliable writer admits at most `DEFAULT_WRITER_MAX_SAMPLES`
//! (8,192) unacknowledged samples; then `publish` waits for the QoS's
//! max_blocking_time and returns `WouldBlock`. A reader whose process was killed
//! (no DDS goodbye) or whose host was cut off stays matched until its
//! participant's lease ends (rustdds announces 50 s), so one such reader stops
//! the topic for every live reader too. The only thing a writer can do about it
//! through ros2-client is to go away: a new writer on the same topic starts with
//! an empty window, the live readers match it within milliseconds, and the dead
//! reader refills it only after another 8,192 samples (so the replacement
//! repeats, about every 8 s at 1 kHz, until the lease ends and rustdds drops the
//! reader).
//!
//! Why not a smaller window instead (ResourceLimits max_samples, which the
//! patched ros2-client's `QosProfile::max_samples` sets): it would not help: the
//! window is how long a dead reader is tolerated before *every* reader loses
//! samples, so the larger it is, the less often the live readers see the gap of
//! a replacement. 8,192 odometry messages of about 800 bytes are under 7 MB.

use std::time::{Duration, Instant};

use anyhow::anyhow;
use ros2_client::dds::rustdds::Topic;
use ros2_client::log::LogLevel;
use ros2_client::qos::WhenFull;
use ros2_client::{Node, Publisher, QosProfile, WriteError};
use serde::Serialize;

/// rustdds's window of a reliable writer without ResourceLimits: how many
/// samples a matched reader may leave unacknowledged before a write is refused
/// (`DEFAULT_WRITER_MAX_SAMPLES`).
pub const DEFAULT_WINDOW: usize = 8192;

/// What to do with a sample the writer's window has no room for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WhenRefused {
    /// Real time: never wait (the publish returns at once); drop the sample.
    /// The writer is replaced once samples have been refused for `replace_after`.
    Drop {
        /// How long samples are refused in a row before the writer is replaced.
        replace_after: Duration,
    },
    /// Lossless (lock-step): wait and retry until the sample is taken. A reader
    /// that has let nothing through for `replace_after` is taken for dead and
    /// the writer is replaced, so the flight goes on.
    Wait {
        /// How long nothing is let through before the writer is replaced.
        replace_after: Duration,
    },
}

/// How long a lossless stream's replacement writer waits for its matches
/// ([`ResilientPublisher::rematching`]); they take milliseconds.
pub const REMATCH_WAIT: Duration = Duration::from_secs(2);

/// Wall time between two "samples refused" warnings on /rosout.
const WARNING_INTERVAL: Duration = Duration::from_secs(1);

/// A publisher of `M` on one topic that drops or waits when its window is full
/// and replaces its DDS writer when a reader has stopped acknowledging.
pub struct ResilientPublisher<M: Serialize> {
    /// What the topic carries, for the log (`odometry`, `/clock`).
    what: &'static str,
    topic: Topic,
    qos: QosProfile,
    when_refused: WhenRefused,
    /// How long a replacement writer waits for the old one's matches before
    /// the next write (`None`: it does not wait); see [`Self::rematching`].
    rematch_wait: Option<Duration>,
    publisher: Publisher<M>,
    /// Wall time of the first refusal since the last sample that went through.
    refused_since: Option<Instant>,
    last_warning: Option<Instant>,
    /// Samples dropped (only with [`WhenRefused::Drop`]).
    pub dropped: u64,
    /// Writers replaced.
    pub replacements: u64,
}

impl<M: Serialize> ResilientPublisher<M> {
    /// `qos` must be reliable; with [`WhenRefused::Drop`] its `WhenFull` is
    /// replaced by `Fail`, so that a full window never holds up the caller.
    /// With [`WhenRefused::Wait`] (a lossless stream) a replacement writer
    /// waits for its matches ([`Self::rematching`] with [`REMATCH_WAIT`]);
    /// with `Drop` it does not, unless [`Self::rematching`] says so.
    pub fn new(
        node: &mut Node,
        what: &'static str,
        topic: Topic,
        qos: QosProfile,
        when_refused: WhenRefused,
    ) -> anyhow::Result<Self> {
        let qos = match when_refused {
            WhenRefused::Drop { .. } => qos.reliability_reliable(WhenFull::Fail),
            WhenRefused::Wait { .. } => qos,
        };
        let publisher = node
            .create_publisher::<M>(&topic, Some(qos.clone()))
            .map_err(|e| anyhow!("{what} publisher: {e:?}"))?;
        Ok(Self {
            what,
            topic,
            qos,
            when_refused,
            rematch_wait: match when_refused {
                WhenRefused::Wait { .. } => Some(REMATCH_WAIT),
                WhenRefused::Drop { .. } => None,
            },
            publisher,
            refused_since: None,
            last_warning: None,
            dropped: 0,
            replacements: 0,
        })
    }

    /// Publishes `message`: returns when it is taken (or, with
    /// [`WhenRefused::Drop`], dropped). Errors only when DDS fails otherwise or a
    /// replacement writer cannot be made.
    pub fn publish(&mut self, node: &mut Node, mut message: M) -> anyhow::Result<()> {
        loop {
            match self.publisher.publish(message) {
                Ok(()) => {
                    self.refused_since = None;
                    return Ok(());
                }
                Err(WriteError::WouldBlock { data }) => message = data,
                Err(e) => return Err(anyhow!("publish {}: {e}", self.what)),
            }
            let since = *self.refused_since.get_or_insert_with(Instant::now);
            let (replace_after, dropping) = match self.when_refused {
                WhenRefused::Drop { replace_after } => (replace_after, true),
                WhenRefused::Wait { replace_after } => (replace_after, false),
            };
            if dropping {
                self.dropped += 1;
            }
            self.warn_refused(node, dropping);
            if since.elapsed() >= replace_after {
                self.replace(node, since.elapsed())?;
            }
            if dropping {
                return Ok(());
            }
            // Waiting: the failed publish itself waited max_blocking_time; try again.
        }
    }

    /// Waits, at most `max_wait`, until every matched reliable reader has
    /// acknowledged all that was published: `true` if they have (or none is
    /// matched), `false` on time-out. Blocks the calling thread.
    pub fn wait_for_acknowledgments(&self, max_wait: Duration) -> anyhow::Result<bool> {
        self.publisher
            .wait_for_acknowledgments(max_wait)
            .map_err(|e| anyhow!("{}: waiting for acknowledgments: {e}", self.what))
    }

    /// Publishes `message` if the window has room, else hands it back: never
    /// waits, drops or replaces (the caller decides when to [`Self::replace`]).
    /// Construct with [`WhenRefused::Drop`] so that a full window refuses at
    /// once; its `replace_after` is not used here.
    pub fn try_publish(&mut self, node: &Node, message: M) -> anyhow::Result<Option<M>> {
        match self.publisher.publish(message) {
            Ok(()) => {
                self.refused_since = None;
                Ok(None)
            }
            Err(WriteError::WouldBlock { data }) => {
                self.refused_since.get_or_insert_with(Instant::now);
                self.warn_refused(node, false);
                Ok(Some(data))
            }
            Err(e) => Err(anyhow!("publish {}: {e}", self.what)),
        }
    }

    /// Readers the current writer is matched with, as the writer's own side of
    /// discovery has it. A reader can see the writer before the writer knows the
    /// reader: a reader that must hold the writer up (a test's stopped reader)
    /// counts only once it is here.
    pub fn matched_readers(&self, node: &Node) -> usize {
        self.publisher.get_subscription_count(node)
    }

    /// How long samples have been refused in a row (`None`: the last one went through).
    pub fn refused_for(&self) -> Option<Duration> {
        self.refused_since.map(|since| since.elapsed())
    }

    fn warn_refused(&mut self, node: &Node, dropping: bool) {
        if self.last_warning.is_some_and(|t| t.elapsed() < WARNING_INTERVAL) {
            return;
        }
        self.last_warning = Some(Instant::now());
        let what = self.what;
        let message = if dropping {
            format!(
                "{what}: the writer's window is full (a reader has not acknowledged for a long time): \
                 dropping samples, {} so far",
                self.dropped
            )
        } else {
            format!("{what}: the writer's window is full (a reader has not acknowledged for a long time): waiting")
        };
        crate::log!(node, LogLevel::Warn, &message);
    }

    /// Makes every replacement writer wait, at most `max_wait`, until it is
    /// matched with as many readers as the old one was, before the next write.
    /// For a stream whose readers must not lose a sample, also when it is
    /// written with [`Self::try_publish`] (the reference node). Not for a
    /// real-time loop, which cannot wait: what its new writer writes before
    /// the matches is lost to those readers.
    ///
    /// Why: rustdds's volatile writer GAPs to a reader everything it wrote
    /// before it matched that reader (`set_pending_gap_up_to` in
    /// `Writer::matched_reader_update`), and the match of a new writer with the
    /// readers its participant already knows is an event of the DDS thread, a
    /// moment after the writer exists. A sample written in that moment is lost
    /// to every reader, the live ones too. Seen as a lock-step controller
    /// missing the references written right after the reference node replaced
    /// its writer (3 of 10 runs of
    /// `a_reader_of_reference_that_stops_holds_up_neither_the_flight_nor_the_law`).
    /// The stopped reader is matched too (its participant still knows it), so
    /// the count is reached without it acknowledging anything.
    pub fn rematching(mut self, max_wait: Duration) -> Self {
        self.rematch_wait = Some(max_wait);
        self
    }

    /// Blocks the calling thread (polling every millisecond; the matches are
    /// made by rustdds's own thread, not by the caller's runtime) until the
    /// writer is matched with `matched_before` readers or `max_wait` has
    /// passed; then warns and writes on.
    fn await_rematch(&self, node: &Node, matched_before: usize, max_wait: Duration) {
        let started = Instant::now();
        loop {
            let matched = self.publisher.get_subscription_count(node);
            if matched >= matched_before {
                return;
            }
            if started.elapsed() >= max_wait {
                let what = self.what;
                crate::log!(
                    node,
                    LogLevel::Warn,
                    &format!(
                        "{what}: the new writer is matched with {matched} of the old one's {matched_before} readers \
                         after {:.2} s: writing on (a reader matched later loses what comes before)",
                        max_wait.as_secs_f64()
                    ),
                );
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Drops the DDS writer and makes a new one on the same topic with the same
    /// QoS: its window is empty, and only a reader that stays silent fills it
    /// again. What the old writer held unacknowledged is lost to the silent
    /// reader (the live ones had it). The new writer's first samples are lost
    /// to readers it is not matched with yet, unless it was made
    /// [`Self::rematching`]: then this waits for them.
    pub fn replace(&mut self, node: &mut Node, refused_for: Duration) -> anyhow::Result<()> {
        let matched_before = self.publisher.get_subscription_count(node);
        let fresh = node
            .create_publisher::<M>(&self.topic, Some(self.qos.clone()))
            .map_err(|e| anyhow!("{} publisher (replacement): {e:?}", self.what))?;
        // The old writer goes when `fresh` takes its place (its readers are
        // told it is gone); ros2-client keeps its id in the node's graph
        // information, which only `ros2 node info` shows.
        self.publisher = fresh;
        self.replacements += 1;
        self.refused_since = None;
        self.last_warning = None;
        crate::log!(
            node,
            LogLevel::Warn,
            &format!(
                "{}: samples refused for {:.2} s: replaced the writer (#{}; {} dropped so far); a reader that \
                 stopped acknowledging stays matched until its participant's lease ends",
                self.what,
                refused_for.as_secs_f64(),
                self.replacements,
                self.dropped
            ),
        );
        if let Some(max_wait) = self.rematch_wait {
            self.await_rematch(node, matched_before, max_wait);
        }
        Ok(())
    }
}
