//! ROS 1 messages (`ros1` message encoding, what rosbag and `mcap convert` of a `.bag` hold),
//! in the same types as ROS 2's ([`crate::ros2::msgs`]): decoding, encoding, and the
//! `ros1msg` schema texts and MD5 sums of the types scanmap writes.
//!
//! The ROS 1 wire format: little-endian, no alignment and no encapsulation header; a string is
//! its byte count (`uint32`) and its bytes, without a terminating NUL; a variable-length array
//! its element count and its elements; a fixed-length array its elements; `time` two `uint32`
//! (seconds, nanoseconds). The types differ from ROS 2's only in `std_msgs/Header`, which
//! starts with a `uint32 seq`.

mod de;
mod schema;
mod ser;

pub use de::decode;
pub use schema::{full_definition, md5sum};
pub use ser::{encode, encode_into};

/// The MCAP message encoding of ROS 1 messages.
pub const MESSAGE_ENCODING: &str = "ros1";

/// The MCAP schema encoding of ROS 1 message definitions.
pub const SCHEMA_ENCODING: &str = "ros1msg";

/// The ROS 1 name of a ROS 2 type: `pkg/msg/Type` → `pkg/Type`.
pub fn type_name(ros2_name: &str) -> String {
    ros2_name.replacen("/msg/", "/", 1)
}
