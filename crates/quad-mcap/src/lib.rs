//! # quad-mcap
//!
//! Flights in MCAP, the way `ros2 bag record -s mcap` writes them, so that
//! `ros2 bag info`, Foxglove and Python's `mcap-ros2-support` read them:
//!
//! - profile `ros2`; one schema per message type, encoding `ros2msg`, named
//!   `pkg/msg/Type`, its text from [`quad_msgs::definitions`] (the type's
//!   definition, then every type it uses);
//! - one channel per topic, message encoding `cdr`; each message is the CDR the
//!   nodes send (little endian, with the 4-byte encapsulation header);
//! - chunked, indexed, with a summary, uncompressed.
//!
//! [`Recorder`] writes a file (under a temporary name, renamed when finished, so a
//! file under the name asked for is whole). [`in_process::record_flight`] flies a
//! scenario in-process and records it with the topics the nodes use (`/scenario`,
//! `/odom`, `/tf`, `/command`, `/reference`, `/status`). [`replay::replay`] re-flies
//! a recording in-process and reports how far the recorded flight is from it: 0
//! for a lock-step recording of the nodes.
//!
//! Nothing here knows ROS 2 or DDS: the `recorder` node (crates/quad-nodes) feeds
//! a [`Recorder`] with what it receives.

pub mod cdr;
pub mod in_process;
pub mod read;
pub mod replay;
mod write;

pub use read::{ReadError, RecordedMessage, Recording, TopicInfo};
pub use write::{ChannelId, Recorder, RecordingSummary, WriteError};

/// The MCAP profile of ROS 2 recordings.
pub const PROFILE: &str = "ros2";
/// The schema encoding of ROS 2 `.msg` definitions.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// The message encoding of ROS 2 recordings.
pub const MESSAGE_ENCODING: &str = "cdr";
/// The topic on which the plant publishes the scenario it flies (resolved, as
/// JSON in a `std_msgs/String`), and which a recording needs to be replayed.
pub const SCENARIO_TOPIC: &str = "scenario";
