//! The plant's writers: `odom`, `/clock`, `/tf` and `/tf_static`, the paths and
//! the markers, how each treats a reader that stops acknowledging, and the
//! end-of-flight wait for their readers.

use std::time::{Duration, Instant};

use quad_msgs::{Clock, Odometry, TrajectoryReference};
use quad_node_core::plant::{PlantCore, Timing};
use quad_node_core::report::Delivery;
use ros2_edge::ros2_client::dds::rustdds::DomainParticipant;
use ros2_edge::ros2_client::log::LogLevel;
use ros2_edge::ros2_client::Node;
use ros2_edge::writer::{ResilientPublisher, WhenRefused};
use ros2_edge::{log, qos, NodeSetup, ShutdownSignal};

use crate::frames::{self, MarkerOutlet, PathOutlet, TfOutlet};

/// The plant's settings of its writers (the parameters of the same names).
#[derive(Debug, Clone)]
pub struct OutletConfig {
    /// Publish `/clock` every this many steps.
    pub clock_every_steps: usize,
    /// Publish `/clock` at all.
    pub publish_clock: bool,
    /// Publish `/tf` and `/tf_static`.
    pub publish_tf: bool,
    /// The tf2 prefix of the vehicle's frames (checked).
    pub frame_prefix: String,
    /// A path pose (and markers) every this many steps.
    pub path_every_steps: usize,
    /// The longest path, poses (0: no paths).
    pub path_max_poses: usize,
    /// Publish the markers.
    pub publish_markers: bool,
}

/// How the plant's writers treat a full window (a matched reader that has
/// stopped acknowledging: killed without a goodbye, or cut off).
///
/// Real time: a 1 kHz loop cannot wait, and the flight must go on (the failsafe
/// flies the vehicle when commands stop), so a refused sample is dropped at
/// once; 0.1 s of refusals in a row (a full window already means a reader 8.2 s
/// behind) is well inside the controller's `odom_timeout_s`, so a live
/// controller sees a short gap, not its failsafe, when the writer is replaced.
///
/// Lock-step: every odometry must reach a live reader, however slow (the rclpy
/// harness records them all), so the plant waits and retries; a reader that has
/// let nothing through for 20 s of wall time is taken for dead. (5 s was too
/// short: the harness's rclpy recorder on the 2-core CI machine was once silent
/// longer, and lost the 8,000 samples the replaced writer held. The flight is
/// frozen meanwhile, so waiting costs wall time only.)
pub fn when_refused(timing: Timing) -> WhenRefused {
    match timing {
        Timing::RealTime => WhenRefused::Drop {
            replace_after: Duration::from_millis(100),
        },
        Timing::LockStep => WhenRefused::Wait {
            replace_after: crate::LOCKSTEP_DEAD_READER,
        },
    }
}

/// At exit, the longest the plant waits for its readers to acknowledge the
/// last samples (a second Ctrl-C ends it); a dead reader costs this much.
pub const ACKNOWLEDGMENT_WAIT: Duration = Duration::from_secs(2);
/// How often that wait looks again.
pub const ACKNOWLEDGMENT_POLL: Duration = Duration::from_millis(10);

/// The plant's writers.
pub struct Outlets {
    odom: ResilientPublisher<Odometry>,
    /// `None` with `publish_clock:=false` (another plant is the clock authority).
    clock: Option<ResilientPublisher<Clock>>,
    clock_every_steps: usize,
    /// `None` with `publish_tf:=false`.
    tf: Option<TfOutlet>,
    /// `None` with `path_max_poses:=0`.
    paths: Option<PathOutlet>,
    /// `None` with `publish_markers:=false`.
    markers: Option<MarkerOutlet>,
    frame_prefix: String,
    /// When to look for other `/clock` writers (once).
    clock_check: Option<ClockCheck>,
}

/// The one look for other `/clock` writers, once discovery has had time.
struct ClockCheck {
    at: Instant,
    /// `/clock` as remapped.
    topic: String,
    participant: DomainParticipant,
}

impl Outlets {
    /// Opens the writers `config` asks for on `node`.
    pub fn open(
        setup: &NodeSetup,
        node: &mut Node,
        participant: DomainParticipant,
        core: &PlantCore,
        config: &OutletConfig,
    ) -> anyhow::Result<Self> {
        let when_refused = when_refused(core.timing());
        let odom_topic = setup.topic::<Odometry>(node, "odom", &qos::reliable())?;
        let clock = if config.publish_clock {
            let clock_topic = setup.topic::<Clock>(node, "/clock", &qos::reliable())?;
            Some(ResilientPublisher::new(
                node,
                "/clock",
                clock_topic,
                qos::reliable(),
                when_refused,
            )?)
        } else {
            None
        };
        // What the tf, path and marker writers frame their messages with.
        let (vehicle, frame_prefix) = (&core.scenario().vehicle, &config.frame_prefix);
        let tf = if config.publish_tf {
            Some(TfOutlet::open(setup, node, vehicle, frame_prefix)?)
        } else {
            None
        };
        let paths = match config.path_max_poses {
            0 => None,
            max_poses => Some(PathOutlet::open(
                setup,
                node,
                &quad_msgs::tf::prefixed(frame_prefix, quad_msgs::ODOM_FRAME),
                frames::steps_ns(config.path_every_steps, core.scenario().dt_s),
                max_poses,
            )?),
        };
        let markers = if config.publish_markers {
            Some(MarkerOutlet::open(
                setup,
                node,
                vehicle,
                frame_prefix,
                config.path_every_steps,
            )?)
        } else {
            None
        };
        Ok(Self {
            odom: ResilientPublisher::new(node, "odometry", odom_topic, qos::reliable(), when_refused)?,
            clock,
            clock_every_steps: config.clock_every_steps,
            tf,
            paths,
            markers,
            frame_prefix: config.frame_prefix.clone(),
            clock_check: Some(ClockCheck {
                at: Instant::now() + Duration::from_secs_f64(frames::CLOCK_CHECK_AFTER_S),
                topic: setup.topic_name("/clock")?.to_string(),
                participant,
            }),
        })
    }

    /// A received reference, for the reference path.
    pub fn reference(&mut self, node: &mut Node, reference: &TrajectoryReference) -> anyhow::Result<()> {
        match &mut self.paths {
            Some(paths) => paths.reference(node, reference),
            None => Ok(()),
        }
    }

    /// Readers the odometry writer is matched with, as its own side of
    /// discovery has it ([`ResilientPublisher::matched_readers`]).
    pub fn odometry_readers(&self, node: &Node) -> usize {
        self.odom.matched_readers(node)
    }

    /// What the writers could not deliver so far.
    pub fn delivery(&self) -> Delivery {
        let (dropped_clock, clock_writer_replacements) =
            self.clock.as_ref().map_or((0, 0), |c| (c.dropped, c.replacements));
        Delivery {
            dropped_odometry: self.odom.dropped,
            odometry_writer_replacements: self.odom.replacements,
            dropped_clock,
            clock_writer_replacements,
            dropped_tf: self.tf.as_ref().map_or(0, TfOutlet::dropped),
        }
    }

    /// The per-step writers whose matched reliable readers have not yet
    /// acknowledged everything sent (a reader that is behind, or dead).
    fn unacknowledged(&self) -> anyhow::Result<Vec<&'static str>> {
        let mut behind = Vec::new();
        if !self.odom.wait_for_acknowledgments(Duration::ZERO)? {
            behind.push("odom");
        }
        if let Some(clock) = &self.clock {
            if !clock.wait_for_acknowledgments(Duration::ZERO)? {
                behind.push("/clock");
            }
        }
        if let Some(tf) = &self.tf {
            if !tf.acknowledged(Duration::ZERO)? {
                behind.push("/tf");
            }
        }
        Ok(behind)
    }

    /// Waits, at most `limit` (and not past a signal), until every matched
    /// reliable reader has acknowledged all that was sent; returns the writers
    /// still waiting on a reader then.
    pub async fn wait_for_readers(
        &self,
        limit: Duration,
        shutdown: &mut ShutdownSignal,
    ) -> anyhow::Result<Vec<&'static str>> {
        let deadline = tokio::time::Instant::now() + limit;
        loop {
            let behind = self.unacknowledged()?;
            if behind.is_empty() || tokio::time::Instant::now() >= deadline {
                return Ok(behind);
            }
            tokio::select! {
                () = shutdown.recv() => return Ok(behind),
                () = tokio::time::sleep(ACKNOWLEDGMENT_POLL) => {}
            }
        }
    }

    /// Publishes the current step's odometry and its `/tf` (and `/clock` every
    /// `clock_every_steps`, or always when `repeat`: a waiting plant re-sends both
    /// so a restarted reference node catches up).
    pub fn publish(&mut self, node: &mut Node, core: &mut PlantCore, repeat: bool) -> anyhow::Result<()> {
        let stamp = core.stamp();
        if let Some(clock) = &mut self.clock {
            if repeat || core.steps().is_multiple_of(self.clock_every_steps) {
                clock.publish(node, Clock { clock: stamp })?;
            }
        }
        let now = Instant::now();
        self.check_clock_authority(node, now);
        core.odometry_sent(now);
        let mut odom = core.odometry();
        if !self.frame_prefix.is_empty() {
            odom.header.frame_id = quad_msgs::tf::prefixed(&self.frame_prefix, &odom.header.frame_id);
            odom.child_frame_id = quad_msgs::tf::prefixed(&self.frame_prefix, &odom.child_frame_id);
        }
        if let Some(tf) = &mut self.tf {
            tf.publish(node, &odom)?;
        }
        // Re-sends of a waiting lock-step plant are not new steps of the trail.
        if let (Some(paths), false) = (&mut self.paths, repeat) {
            paths.flown(node, &odom)?;
        }
        if let (Some(markers), false) = (&mut self.markers, repeat) {
            markers.flown(node, core.steps(), &odom, core.last_flown())?;
        }
        self.odom.publish(node, odom)
    }

    /// Once, when discovery has had time: says so when other participants
    /// publish the `/clock` this plant publishes too (two namespaced vehicles
    /// both on the global `/clock`: time would jump between their clocks).
    fn check_clock_authority(&mut self, node: &Node, now: Instant) {
        let Some(check) = &self.clock_check else { return };
        if now < check.at {
            return;
        }
        let others = ros2_edge::session::other_writers(&check.participant, &check.topic);
        if let Some(text) = frames::clock_authority_notice(self.clock.is_some(), others, &check.topic) {
            log!(node, LogLevel::Warn, &text);
        }
        self.clock_check = None;
    }
}
