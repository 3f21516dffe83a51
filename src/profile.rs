//! The two ROS profiles of MCAP a log can have, and what differs between them when scanmap
//! writes a message: its type's name, its schema's text and encoding, and its wire format.
//! The message types themselves are shared ([`crate::ros2::msgs`]).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::error::Result;
use crate::{ros1, ros2};

/// A log's ROS profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// ROS 2: `ros2msg` schemas, CDR messages.
    #[default]
    Ros2,
    /// ROS 1: `ros1msg` schemas, ROS 1 serialization.
    Ros1,
}

impl Profile {
    /// The profile of a log with these channels: ROS 1 if any channel holds ROS 1 messages.
    pub fn of(summary: &mcap::Summary) -> Profile {
        let ros1 = summary
            .channels
            .values()
            .any(|c| c.message_encoding == ros1::MESSAGE_ENCODING);
        if ros1 { Profile::Ros1 } else { Profile::Ros2 }
    }

    /// The MCAP header's profile name.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Ros2 => ros2::PROFILE,
            Profile::Ros1 => "ros1",
        }
    }

    /// The channels' message encoding.
    pub fn message_encoding(self) -> &'static str {
        match self {
            Profile::Ros2 => ros2::MESSAGE_ENCODING,
            Profile::Ros1 => ros1::MESSAGE_ENCODING,
        }
    }

    /// The schemas' encoding.
    pub fn schema_encoding(self) -> &'static str {
        match self {
            Profile::Ros2 => ros2::SCHEMA_ENCODING,
            Profile::Ros1 => ros1::SCHEMA_ENCODING,
        }
    }

    /// The name of ROS 2 type `pkg/msg/Type` in this profile.
    pub fn type_name(self, ros2_name: &str) -> String {
        match self {
            Profile::Ros2 => ros2_name.to_string(),
            Profile::Ros1 => ros1::type_name(ros2_name),
        }
    }

    /// The schema text of ROS 2 type `pkg/msg/Type` in this profile, if scanmap ships it.
    pub fn schema(self, ros2_name: &str) -> Option<String> {
        match self {
            Profile::Ros2 => ros2::schema::full_definition(ros2_name),
            Profile::Ros1 => ros1::full_definition(ros2_name),
        }
    }

    /// The channel metadata a channel of this type carries: in ROS 1, the type's MD5 sum, as
    /// `mcap convert` and rosbag record it.
    pub fn channel_metadata(self, ros2_name: &str) -> BTreeMap<String, String> {
        match self {
            Profile::Ros2 => BTreeMap::new(),
            Profile::Ros1 => ros1::md5sum(ros2_name)
                .map(|sum| BTreeMap::from([("md5sum".to_string(), sum)]))
                .unwrap_or_default(),
        }
    }

    /// `message` in this profile's wire format.
    pub fn encode<T: Serialize>(self, message: &T) -> Result<Vec<u8>> {
        self.encode_with_capacity(message, 256)
    }

    /// Like [`encode`](Self::encode), with a first guess of the encoded size.
    pub fn encode_with_capacity<T: Serialize>(
        self,
        message: &T,
        capacity: usize,
    ) -> Result<Vec<u8>> {
        let mut out = Vec::with_capacity(capacity + 4);
        self.encode_into(message, &mut out)?;
        Ok(out)
    }

    /// Like [`encode`](Self::encode), into `out` (emptied first), reusing its memory.
    pub fn encode_into<T: Serialize>(self, message: &T, out: &mut Vec<u8>) -> Result<()> {
        match self {
            Profile::Ros2 => ros2::cdr::encode_into(message, out),
            Profile::Ros1 => ros1::encode_into(message, out),
        }
    }
}
