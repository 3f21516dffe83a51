//! What `process` and `view` read from a log alike: which topic holds the clouds, a cloud's
//! points, the transforms of `/tf` and `/tf_static`, and which frame is the world.

use std::path::Path;

use crate::error::{Error, Result};
use crate::mcap_io::InputMessage;
use crate::names::{self, WORLD_FRAME};
use crate::pointcloud::{Layout, Point};
use crate::ros1;
use crate::ros2::{self, Header, PointCloud2, RosMessage, TFMessage};
use crate::tf::TfBuffer;

/// Whether schema name `name` is ROS 2 type `type_name` (`pkg/msg/Type`, or `pkg/Type`).
pub fn is_type(name: &str, type_name: &str) -> bool {
    name == type_name || name == type_name.replacen("/msg/", "/", 1)
}

/// The cloud topic: `wanted`, else the only PointCloud2 topic (but `process`'s own); an error
/// lists the candidates.
pub fn choose_cloud_topic(
    summary: &mcap::Summary,
    wanted: Option<&str>,
    path: &Path,
) -> Result<String> {
    let mut clouds: Vec<&str> = summary
        .channels
        .values()
        .filter(|c| !c.topic.starts_with(names::PROCESS_PREFIX))
        .filter(|c| {
            c.schema
                .as_ref()
                .is_some_and(|s| is_type(&s.name, PointCloud2::TYPE_NAME))
        })
        .map(|c| c.topic.as_str())
        .collect();
    clouds.sort_unstable();
    clouds.dedup();
    let fail = |message: String| Error::Log {
        path: path.into(),
        message,
    };
    let listed = |names: &[&str]| {
        if names.is_empty() {
            "(none)".to_string()
        } else {
            names.join(", ")
        }
    };
    match (wanted, clouds.as_slice()) {
        (Some(topic), _) if clouds.contains(&topic) => Ok(topic.to_string()),
        (Some(topic), _) => Err(fail(format!(
            "no sensor_msgs/msg/PointCloud2 topic {topic:?}; the PointCloud2 topics are: {}",
            listed(&clouds)
        ))),
        (None, [one]) => Ok(one.to_string()),
        (None, []) => Err(fail(format!(
            "no sensor_msgs/msg/PointCloud2 topic; the log has: {}",
            every_channel(summary)
        ))),
        (None, many) => Err(fail(format!(
            "several PointCloud2 topics ({}); choose one with --cloud-topic",
            many.join(", ")
        ))),
    }
}

/// Every channel of a log as `topic (schema)`, by topic.
fn every_channel(summary: &mcap::Summary) -> String {
    let mut topics: Vec<String> = summary
        .channels
        .values()
        .map(|c| {
            format!(
                "{} ({})",
                c.topic,
                c.schema.as_ref().map_or("no schema", |s| s.name.as_str())
            )
        })
        .collect();
    topics.sort();
    if topics.is_empty() {
        "no channels".to_string()
    } else {
        topics.join(", ")
    }
}

/// `message` decoded as `T` (`type_name` in errors) from its channel's encoding: ROS 2 CDR or
/// ROS 1.
pub fn decode<'a, T: serde::Deserialize<'a>>(
    message: &InputMessage<'a>,
    type_name: &str,
) -> Result<T> {
    match message.channel.message_encoding.as_str() {
        ros2::MESSAGE_ENCODING => ros2::cdr::decode(message.data, type_name),
        ros1::MESSAGE_ENCODING => ros1::decode(message.data, type_name),
        other => Err(Error::Decode {
            type_name: type_name.to_string(),
            message: format!("message encoding {other:?} is neither cdr (ROS 2) nor ros1"),
        }),
    }
}

/// A cloud's header and its finite points in its own frame (into `points`, reused), or why
/// not.
pub fn decode_cloud(
    message: &InputMessage<'_>,
    points: Vec<Point>,
) -> std::result::Result<(Header, Vec<Point>), String> {
    decode_cloud_timed(message, points, None)
}

/// Like [`decode_cloud`], and with `times`, each point's capture time in seconds after the
/// stamp into it (left empty if the cloud has none; see [`Layout::times_into`]).
pub fn decode_cloud_timed(
    message: &InputMessage<'_>,
    mut points: Vec<Point>,
    times: Option<&mut Vec<f32>>,
) -> std::result::Result<(Header, Vec<Point>), String> {
    let cloud: PointCloud2 = decode(message, PointCloud2::TYPE_NAME).map_err(|e| e.to_string())?;
    let layout = Layout::of(&cloud).map_err(|e| e.to_string())?;
    layout.points_into(cloud.data, &mut points);
    if let Some(times) = times {
        let stamp_s = cloud.header.stamp.to_nanos() as f64 * 1e-9;
        layout.times_into(cloud.data, stamp_s, times);
    }
    Ok((cloud.header.clone(), points))
}

/// Takes `message` into `tf` if it is a `tf2_msgs/TFMessage` on `/tf` or `/tf_static`:
/// `None` if it is not, else what was wrong with it, one line each (a message that does not
/// decode, or transforms left out).
pub fn take_tf(tf: &mut TfBuffer, message: &InputMessage<'_>) -> Option<Vec<String>> {
    let topic = message.channel.topic.as_str();
    let schema = message
        .channel
        .schema
        .as_ref()
        .map_or("", |s| s.name.as_str());
    let is_static = topic == names::TF_STATIC_TOPIC;
    // ROS 1's `tf` package had the same message as `tf2_msgs`, named `tfMessage`.
    let is_tf = is_type(schema, TFMessage::TYPE_NAME) || schema == "tf/tfMessage";
    if !(topic == names::TF_TOPIC || is_static) || !is_tf {
        return None;
    }
    let at = |why: String| format!("{topic} at log time {}: {why}", message.log_time);
    Some(match decode::<TFMessage>(message, TFMessage::TYPE_NAME) {
        Ok(m) => tf.insert(&m, is_static).into_iter().map(at).collect(),
        Err(e) => vec![at(e.to_string())],
    })
}

/// The world frame for clouds in `sensor_frame`, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WorldFrame {
    /// The one asked for (`--world-frame`).
    Asked(String),
    /// [`WORLD_FRAME`]: TF has it, or the sensor frame has no parent (its lookups then fail
    /// and say so).
    World,
    /// No `world` in TF: the root of the sensor frame's tree.
    Root(String),
}

impl WorldFrame {
    /// The frame's name.
    pub fn name(&self) -> &str {
        match self {
            WorldFrame::Asked(name) | WorldFrame::Root(name) => name,
            WorldFrame::World => WORLD_FRAME,
        }
    }

    /// The warning a fallback to the root deserves.
    pub fn warning(&self) -> Option<String> {
        match self {
            WorldFrame::Root(root) => Some(format!(
                "no frame {WORLD_FRAME:?} in TF; using the root frame {root:?} as the world"
            )),
            _ => None,
        }
    }
}

/// The world frame for clouds in `sensor_frame` given TF so far: `asked`, else `world` if TF
/// has it or `sensor_frame` has no parent, else the root of its tree.
pub fn world_frame(asked: Option<&str>, tf: &TfBuffer, sensor_frame: &str) -> WorldFrame {
    if let Some(name) = asked {
        return WorldFrame::Asked(name.to_string());
    }
    let root = tf.root_of(sensor_frame);
    if tf.has_frame(WORLD_FRAME) || root == sensor_frame {
        WorldFrame::World
    } else {
        WorldFrame::Root(root)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Isometry;
    use crate::ros2::{Time, TransformStamped};

    fn tf_from(parent: &str, child: &str) -> TfBuffer {
        let mut tf = TfBuffer::default();
        let message = TFMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    stamp: Time::from_nanos(0),
                    frame_id: parent.into(),
                },
                child_frame_id: child.into(),
                transform: (&Isometry::identity()).into(),
            }],
        };
        let _ = tf.insert(&message, true);
        tf
    }

    #[test]
    fn the_world_frame_is_the_one_asked_for_else_world_else_the_root() {
        let odom = tf_from("odom", "lidar");
        assert_eq!(
            world_frame(Some("map"), &odom, "lidar"),
            WorldFrame::Asked("map".into())
        );
        let root = world_frame(None, &odom, "lidar");
        assert_eq!(root, WorldFrame::Root("odom".into()));
        assert!(root.warning().unwrap().contains("\"odom\""));
        let world = world_frame(None, &tf_from("world", "lidar"), "lidar");
        assert_eq!((world.name(), world.warning()), ("world", None));
        // A frame with no parent: its lookups in `world` fail and say so.
        assert_eq!(world_frame(None, &odom, "camera"), WorldFrame::World);
    }

    #[test]
    fn schema_names_with_and_without_msg_name_the_same_type() {
        assert!(is_type("tf2_msgs/msg/TFMessage", "tf2_msgs/msg/TFMessage"));
        assert!(is_type("tf2_msgs/TFMessage", "tf2_msgs/msg/TFMessage"));
        assert!(!is_type("tf/tfMessage", "tf2_msgs/msg/TFMessage"));
    }
}
