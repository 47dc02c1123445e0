//! The controller's endpoints on one DDS session, and what its writers could
//! not deliver over all sessions.

use std::time::Duration;

use quad_msgs::{ControllerStatus, Odometry, PoseStamped, RotorCommand, TrajectoryReference};
use ros2_edge::ros2_client::Subscription;
use ros2_edge::session::Session;
use ros2_edge::writer::{ResilientPublisher, WhenRefused};
use ros2_edge::{qos, NodeSetup};

use crate::REFERENCE_DEPTH;

/// The session's endpoints.
pub struct Endpoints {
    /// `command` (quadrotor_msgs/RotorCommand).
    pub command: ResilientPublisher<RotorCommand>,
    /// `status` (quadrotor_msgs/ControllerStatus).
    pub status: ResilientPublisher<ControllerStatus>,
    /// `odom` (nav_msgs/Odometry).
    pub odometry: Subscription<Odometry>,
    /// `reference` (quadrotor_msgs/TrajectoryReference).
    pub reference: Subscription<TrajectoryReference>,
    /// `setpoint` (geometry_msgs/PoseStamped, best effort).
    pub setpoint: Subscription<PoseStamped>,
}

/// How the controller's writers treat a full window (a matched reader of
/// `command` or `status` that stopped acknowledging: an `ros2 topic echo` killed
/// with SIGKILL, a host cut off). Waiting would stall every command behind the
/// dead reader until its lease ends (the plant then flies its failsafe for
/// seconds), so a refused sample is dropped at once and the writer replaced after
/// 0.1 s of refusals, in both timing modes: a lock-step plant that misses a
/// command re-sends its odometry, and the repeat is answered again.
pub const WHEN_REFUSED: WhenRefused = WhenRefused::Drop {
    replace_after: Duration::from_millis(100),
};

impl Endpoints {
    /// Opens the endpoints on the session's node.
    pub fn open(setup: &NodeSetup, session: &mut Session) -> anyhow::Result<Self> {
        let node = &mut session.node;
        let command_topic = setup.topic::<RotorCommand>(node, "command", &qos::reliable())?;
        let status_topic = setup.topic::<ControllerStatus>(node, "status", &qos::reliable())?;
        Ok(Self {
            command: ResilientPublisher::new(node, "command", command_topic, qos::reliable(), WHEN_REFUSED)?,
            status: ResilientPublisher::new(node, "status", status_topic, qos::reliable(), WHEN_REFUSED)?,
            odometry: setup.subscription(node, "odom", qos::reliable())?,
            reference: setup.subscription(node, "reference", qos::reliable_with_depth(REFERENCE_DEPTH))?,
            setpoint: setup.subscription(node, "setpoint", qos::reliable().reliability_best_effort())?,
        })
    }
}

/// What the writers of every session so far dropped and replaced.
#[derive(Debug, Default)]
pub struct Delivery {
    /// Commands dropped on a full window.
    pub dropped_commands: u64,
    /// Times the command writer was replaced.
    pub command_writer_replacements: u64,
    /// Status messages dropped on a full window.
    pub dropped_status: u64,
    /// Times the status writer was replaced.
    pub status_writer_replacements: u64,
}

impl Delivery {
    /// Adds the counts of a session's endpoints.
    pub fn add(&mut self, endpoints: &Endpoints) {
        self.dropped_commands += endpoints.command.dropped;
        self.command_writer_replacements += endpoints.command.replacements;
        self.dropped_status += endpoints.status.dropped;
        self.status_writer_replacements += endpoints.status.replacements;
    }
}
