//! ROS 2 messages: definitions, the schema text rosbag2 writes, and CDR encoding.

pub mod cdr;
mod convert;
pub mod msgs;
pub mod schema;

pub use msgs::*;

/// MCAP schema encoding of ROS 2 message definitions.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// MCAP message encoding of ROS 2 messages.
pub const MESSAGE_ENCODING: &str = "cdr";
/// MCAP profile of ROS 2 logs.
pub const PROFILE: &str = "ros2";
