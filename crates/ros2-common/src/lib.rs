//! # ros2-common
//!
//! The ROS 2 conventions that the pure crates and the ROS 2 edge share, without
//! a ROS stack: the parameter-file reader ([`param_file`]: rclcpp's matching and
//! merge rules), the names of message types ([`RosMessageType`]) and rcl's
//! logging conventions ([`logging`]: logger names, the site of a record). `quadsim`,
//! the message mirrors (`quad-msgs`) and the nodes all use these, so a file or a
//! type name means the same thing everywhere.

pub mod logging;
pub mod message;
pub mod param_file;

pub use logging::{node_logger_name, LogSite};
pub use message::RosMessageType;
pub use param_file::{entry_applies, fully_qualified_name, read_text_file, ParamFile, ParamFileError, MAX_FILE_BYTES};
