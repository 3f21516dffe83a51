//! A ROS 2 bag's `metadata.yaml`: which storage holds it, in which files, and what each
//! topic carries.

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};

/// What scanmap reads of `metadata.yaml`.
#[derive(Debug, Clone, Deserialize)]
pub struct Metadata {
    /// `sqlite3` or `mcap`.
    pub storage_identifier: String,
    /// The storage files, relative to the bag's folder, in recording order.
    #[serde(default)]
    pub relative_file_paths: Vec<String>,
    /// Topics and their message counts.
    #[serde(default)]
    pub topics_with_message_count: Vec<TopicCount>,
    /// `""`, `FILE` or `MESSAGE`.
    #[serde(default)]
    pub compression_mode: String,
    /// `""` or `zstd`.
    #[serde(default)]
    pub compression_format: String,
}

/// A topic and its message count.
#[derive(Debug, Clone, Deserialize)]
pub struct TopicCount {
    /// The topic.
    pub topic_metadata: TopicMetadata,
    /// Its messages over all files.
    pub message_count: u64,
}

/// A topic's name and type.
#[derive(Debug, Clone, Deserialize)]
pub struct TopicMetadata {
    /// The topic name.
    pub name: String,
    /// Its type, `pkg/msg/Type`.
    #[serde(rename = "type")]
    pub type_name: String,
    /// `cdr`.
    #[serde(default)]
    pub serialization_format: String,
}

#[derive(Deserialize)]
struct File {
    rosbag2_bagfile_information: Metadata,
}

impl Metadata {
    /// Reads `metadata.yaml` at `path`.
    pub fn read(path: &Path) -> Result<Metadata> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text).map_err(|message| Error::Log {
            path: path.into(),
            message,
        })
    }

    /// Parses the text of a `metadata.yaml`.
    pub fn parse(text: &str) -> std::result::Result<Metadata, String> {
        let file: File = serde_yaml_ng::from_str(text).map_err(|e| {
            let at = e
                .location()
                .map_or(String::new(), |l| format!("line {}: ", l.line()));
            format!("{at}not ROS 2 bag metadata: {e}")
        })?;
        let metadata = file.rosbag2_bagfile_information;
        match (
            metadata.compression_mode.as_str(),
            metadata.compression_format.as_str(),
        ) {
            ("", _) | (_, "") | ("MESSAGE", "zstd") => {}
            ("FILE", format) => {
                return Err(format!(
                    "its files are {format}-compressed whole (compression_mode FILE): \
                     decompress them first (`ros2 bag decompress`, or `{format} -d` on each \
                     file and an edit of metadata.yaml)"
                ));
            }
            (mode, format) => {
                return Err(format!(
                    "compression {format:?} in mode {mode:?} is not read"
                ));
            }
        }
        Ok(metadata)
    }

    /// Whether each message is zstd-compressed on its own.
    pub fn messages_compressed(&self) -> bool {
        self.compression_mode == "MESSAGE"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HUMBLE: &str = r#"
rosbag2_bagfile_information:
  version: 5
  storage_identifier: sqlite3
  duration:
    nanoseconds: 2000000000
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  message_count: 30
  topics_with_message_count:
    - topic_metadata:
        name: /points
        type: sensor_msgs/msg/PointCloud2
        serialization_format: cdr
        offered_qos_profiles: ""
      message_count: 20
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - bag_0.db3
    - bag_1.db3
"#;

    #[test]
    fn a_humble_bag_lists_its_files_and_topics() {
        let m = Metadata::parse(HUMBLE).unwrap();
        assert_eq!(m.storage_identifier, "sqlite3");
        assert_eq!(m.relative_file_paths, ["bag_0.db3", "bag_1.db3"]);
        let topic = &m.topics_with_message_count[0];
        assert_eq!(
            (topic.topic_metadata.name.as_str(), topic.message_count),
            ("/points", 20)
        );
        assert!(!m.messages_compressed());
    }

    #[test]
    fn whole_file_compression_and_other_files_are_refused_with_why() {
        let file = HUMBLE
            .replace("compression_format: \"\"", "compression_format: zstd")
            .replace("compression_mode: \"\"", "compression_mode: FILE");
        assert!(
            Metadata::parse(&file)
                .unwrap_err()
                .contains("decompress them first")
        );
        let other = Metadata::parse("a: 1\nb: [\n").unwrap_err();
        assert!(other.contains("not ROS 2 bag metadata"), "{other}");
    }
}
