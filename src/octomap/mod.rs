//! OctoMap's occupancy octree and its binary form: the `.bt` files `octovis`, `octomap_server`
//! and MoveIt read, and the `data` of `octomap_msgs/Octomap`. Written from the format's
//! description and checked against pyoctomap in both directions.

pub mod binary;
mod tree;

pub use binary::{Stream, TREE_ID, parse_bt, read_bt, read_data, to_bt, write_bt, write_data};
pub use tree::{DEPTH, Key, Leaf, OcTree};

use std::path::Path;

use crate::error::{Error, Result};
use crate::mcap_io::LogEvent;
use crate::ros2::{Octomap, RosMessage};

/// The tree in `path`: a `.bt` file, or the last `/scanmap/octomap` message of a log that
/// `process --map-3d` wrote (any log form `process` reads).
pub fn read_tree(path: &Path) -> Result<OcTree> {
    let mut head = [0u8; 9];
    let is_bt = std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
        .map_err(|e| Error::io(path, e))?
        == head.len()
        && &head == b"# Octomap";
    if is_bt {
        return read_bt(path);
    }
    let source = crate::source::Source::open(path, false)?;
    let topics = [crate::names::OCTOMAP_TOPIC];
    let mut last = None;
    source.for_each_read_ahead_of(Some(&topics), 1, |event| {
        if let LogEvent::Message(m) = event
            && m.channel.topic == crate::names::OCTOMAP_TOPIC
        {
            let message: Octomap = crate::input::decode(&m, Octomap::TYPE_NAME)?;
            last = Some(message);
        }
        Ok(())
    })?;
    let message = last.ok_or_else(|| Error::Log {
        path: path.to_path_buf(),
        message: format!(
            "neither an OctoMap .bt file nor a log with {} (process --map-3d writes it)",
            crate::names::OCTOMAP_TOPIC
        ),
    })?;
    tree_of(&message, path)
}

/// The tree an `octomap_msgs/Octomap` carries: only binary `OcTree`s of a positive
/// resolution are read. `what` names the message in errors.
pub fn tree_of(message: &Octomap, what: &Path) -> Result<OcTree> {
    if !(message.resolution.is_finite() && message.resolution > 0.0) {
        return Err(Error::Log {
            path: what.to_path_buf(),
            message: format!(
                "the octomap's resolution {} is not positive",
                message.resolution
            ),
        });
    }
    if !message.binary || message.id != TREE_ID {
        return Err(Error::Log {
            path: what.to_path_buf(),
            message: format!(
                "the message holds a tree of type {:?}{}; only binary {TREE_ID} trees are read",
                message.id,
                if message.binary {
                    ""
                } else {
                    " (full, not binary)"
                }
            ),
        });
    }
    read_data(&message.data, message.resolution, what, 0)
}
