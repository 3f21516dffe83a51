//! A log in any of the forms `process`, `view` and `info` read, behind one seam: its channels
//! as an MCAP summary, and its messages as one stream in log-time order.
//!
//! | form | read by |
//! |---|---|
//! | MCAP, ROS 2 or ROS 1 profile | [`LogReader`] |
//! | ROS 1 `.bag` (format 2.0) | [`Bag`] |
//! | ROS 2 bag folder, its `metadata.yaml`, or a `.db3` file | [`Ros2Bag`] (a bag of one `.mcap` file is read as that file) |

use std::io::Read;
use std::path::Path;

use crate::bag::{self, Bag};
use crate::error::{Error, Result};
use crate::mcap_io::{ChunkInfo, LogEvent, LogInfo, LogReader, log_info, summary_info};
use crate::output::Reads;
use crate::profile::Profile;
use crate::ros2_bag::{self, Ros2Bag};

/// An input log, open.
pub enum Source {
    /// An MCAP file.
    Mcap(LogReader),
    /// A ROS 1 bag.
    Bag(Bag),
    /// A ROS 2 bag.
    Ros2Bag(Ros2Bag),
}

/// What opening the log at `path` reads, so that no output replaces it: the file, and where
/// it is (or is in) a ROS 2 bag, the bag's folder and files.
pub fn reads(path: &Path) -> Reads {
    let folder = if path.is_dir() {
        Some(path.to_path_buf())
    } else {
        let parent = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        parent
            .join("metadata.yaml")
            .is_file()
            .then(|| parent.to_path_buf())
    };
    let mut files = vec![path.to_path_buf()];
    if let Some(located) = folder.as_ref().and_then(|f| ros2_bag::locate(f).ok()) {
        files.extend(located.files);
    }
    Reads {
        files,
        folders: folder.into_iter().collect(),
    }
}

impl Source {
    /// Opens the log at `path`, telling its form from what is there. An MCAP file without a
    /// usable summary is scanned (with `strict`, a damaged chunk met then is an error).
    pub fn open(path: &Path, strict: bool) -> Result<Source> {
        let mut head = [0u8; 16];
        let n = if path.is_file() {
            let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
            file.read(&mut head).map_err(|e| Error::io(path, e))?
        } else if path.is_dir() {
            0
        } else {
            let missing = std::io::Error::from(std::io::ErrorKind::NotFound);
            return Err(Error::io(path, missing));
        };
        let head = &head[..n];
        if bag::is_bag(head) {
            return Bag::open(path).map(Source::Bag);
        }
        if ros2_bag::is_ros2_bag(path, head) {
            let located = ros2_bag::locate(path)?;
            if located.storage == "mcap" && located.files.len() == 1 {
                let file = &located.files[0];
                return LogReader::open_or_recover(file, strict).map(Source::Mcap);
            }
            return Ros2Bag::open(located, strict).map(Source::Ros2Bag);
        }
        if path.is_dir() {
            return Err(Error::Log {
                path: path.into(),
                message: "a folder without metadata.yaml: not a ROS 2 bag (give an MCAP \
                          file, a .bag, a .db3, or a ROS 2 bag folder)"
                    .into(),
            });
        }
        LogReader::open_or_recover(path, strict).map(Source::Mcap)
    }

    /// The path the log was opened at (a ROS 2 bag's folder).
    pub fn path(&self) -> &Path {
        match self {
            Source::Mcap(r) => r.path(),
            Source::Bag(b) => b.path(),
            Source::Ros2Bag(b) => b.path(),
        }
    }

    /// The log's channels, schemas and statistics.
    pub fn summary(&self) -> &mcap::Summary {
        match self {
            Source::Mcap(r) => r.summary(),
            Source::Bag(b) => b.summary(),
            Source::Ros2Bag(b) => b.summary(),
        }
    }

    /// What opening it found wrong: a summary or index missing, the file cut short.
    pub fn warnings(&self) -> &[String] {
        match self {
            Source::Mcap(r) => r.recovered().map_or(&[][..], |r| &r.warnings[..]),
            Source::Bag(b) => b.warnings(),
            Source::Ros2Bag(b) => b.warnings(),
        }
    }

    /// Whether every message arrives after its chunk as an MCAP chunk that can be copied
    /// whole ([`LogEvent::Chunk`]).
    pub fn has_chunk_indexes(&self) -> bool {
        match self {
            Source::Mcap(r) => r.has_chunk_indexes(),
            Source::Bag(_) | Source::Ros2Bag(_) => false,
        }
    }

    /// Calls `visit` with every message in log-time order (and, for MCAP, each chunk before
    /// its messages); with `topics`, only the chunks or files' messages that hold them are
    /// sure to be seen. `readers` threads read MCAP chunks ahead; a bag's, if any, one per core.
    pub fn for_each_read_ahead_of(
        &self,
        topics: Option<&[&str]>,
        readers: usize,
        visit: impl FnMut(LogEvent<'_>) -> Result<()>,
    ) -> Result<()> {
        match self {
            Source::Mcap(r) => r.for_each_read_ahead_of(topics, readers, visit),
            // bz2 chunks decompress an order of magnitude slower than zstd's, and that would
            // bound the whole pass: a bag's chunks are read ahead on every core.
            Source::Bag(b) if readers > 0 => b.for_each(topics, readers.max(cores()), visit),
            Source::Bag(b) => b.for_each(topics, 0, visit),
            Source::Ros2Bag(b) => b.for_each(topics, visit),
        }
    }

    /// Every message in log-time order.
    pub fn for_each(&self, visit: impl FnMut(LogEvent<'_>) -> Result<()>) -> Result<()> {
        self.for_each_read_ahead_of(None, 0, visit)
    }
}

/// What the log at `path` holds, in any form, as `scanmap info` shows it.
pub fn info(path: &Path) -> Result<LogInfo> {
    let source = if path.is_file() && starts_with(path, mcap::MAGIC)? {
        None
    } else {
        Some(Source::open(path, false)?)
    };
    let (source, library) = match source {
        None => {
            let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
            // SAFETY: the map is read-only and lives only for this call; a file truncated
            // underneath it would fault, as with any memory-mapped reader.
            let bytes = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
            return log_info(&bytes, path);
        }
        Some(Source::Mcap(reader)) => {
            // A ROS 2 bag of one MCAP file.
            return info(reader.path());
        }
        Some(source @ Source::Bag(_)) => (source, "rosbag (format 2.0)"),
        Some(source @ Source::Ros2Bag(_)) => (source, "rosbag2"),
    };
    let (profile, files, compression) = match &source {
        Source::Bag(bag) => {
            let chunks = bag
                .compressions()
                .iter()
                .map(|(name, &(chunks, stored, size))| {
                    let chunk = ChunkInfo {
                        chunks,
                        compressed_bytes: stored,
                        uncompressed_bytes: size,
                        ratio: 0.0,
                    };
                    (name.clone(), chunk)
                })
                .collect();
            (Profile::Ros1, vec![bag.path()], chunks)
        }
        Source::Ros2Bag(bag) => (Profile::Ros2, bag.files(), Default::default()),
        Source::Mcap(_) => unreachable!("handled above"),
    };
    let mut file_bytes = 0;
    for f in files {
        file_bytes += std::fs::metadata(f).map_err(|e| Error::io(f, e))?.len();
    }
    let what = LogInfo {
        file_bytes,
        profile: profile.name().into(),
        library: library.into(),
        compression,
        recovered: source.warnings().to_vec(),
        ..Default::default()
    };
    Ok(summary_info(source.summary(), what))
}

/// The cores this process may use.
fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Whether the file at `path` starts with `magic`.
fn starts_with(path: &Path, magic: &[u8]) -> Result<bool> {
    let mut head = vec![0u8; magic.len()];
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    Ok(file.read_exact(&mut head).is_ok() && head == magic)
}
