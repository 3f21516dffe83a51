//! A ROS 2 MCAP writer: profile `ros2`, `ros2msg` schemas byte-identical to rosbag2's, `cdr`
//! messages, chunked and indexed, written atomically.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::error::{Error, Result};
use crate::output::AtomicFile;
use crate::ros2::{self, RosMessage, schema};

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// zstd: the best ratio at a speed close to the disk's.
    #[default]
    Zstd,
    /// lz4: faster, larger.
    Lz4,
    /// No compression.
    None,
}

/// How a [`LogWriter`] lays out its file. The defaults suit LiDAR logs.
#[derive(Debug, Clone)]
pub struct WriterParams {
    /// Chunk compression. Default zstd.
    pub compression: Compression,
    /// Compression level; 0 is the codec's default (zstd 3). Default 0.
    pub compression_level: u32,
    /// Target uncompressed chunk size in bytes. Default 4 MiB: two KITTI scans, which keeps
    /// zstd's two worker threads busy.
    pub chunk_size: u64,
}

impl Default for WriterParams {
    fn default() -> Self {
        WriterParams {
            compression: Compression::Zstd,
            compression_level: 0,
            chunk_size: 4 << 20,
        }
    }
}

/// Writes ROS 2 messages to an MCAP file that appears under its name only on [`finish`](Self::finish).
pub struct LogWriter {
    writer: mcap::Writer<BufWriter<File>>,
    file: AtomicFile,
    schemas: HashMap<&'static str, u16>,
    sequences: HashMap<u16, u32>,
}

impl LogWriter {
    /// Starts a log at `path`, whose folder must exist.
    pub fn create(path: &Path, params: &WriterParams) -> Result<LogWriter> {
        let file = AtomicFile::create(path)?;
        let compression = match params.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        let writer = mcap::WriteOptions::new()
            .profile(ros2::PROFILE)
            .compression(compression)
            .compression_level(params.compression_level)
            .compression_threads(2)
            .chunk_size(Some(params.chunk_size))
            .create(file.writer()?)
            .map_err(|e| Error::mcap(path, e))?;
        Ok(LogWriter {
            writer,
            file,
            schemas: HashMap::new(),
            sequences: HashMap::new(),
        })
    }

    fn fail(&self, e: mcap::McapError) -> Error {
        Error::mcap(self.file.destination(), e)
    }

    /// Registers a channel of message type `M` on `topic` (and `M`'s schema, once).
    pub fn add_channel<M: RosMessage>(&mut self, topic: &str) -> Result<u16> {
        let schema_id = match self.schemas.get(M::TYPE_NAME) {
            Some(&id) => id,
            None => {
                let text = schema::full_definition(M::TYPE_NAME)
                    .expect("scanmap ships the definition of every type it writes");
                let id = self
                    .writer
                    .add_schema(M::TYPE_NAME, ros2::SCHEMA_ENCODING, text.as_bytes())
                    .map_err(|e| self.fail(e))?;
                self.schemas.insert(M::TYPE_NAME, id);
                id
            }
        };
        self.writer
            .add_channel(schema_id, topic, ros2::MESSAGE_ENCODING, &BTreeMap::new())
            .map_err(|e| self.fail(e))
    }

    /// Writes one encoded message with log time = publish time = `time_ns`.
    pub fn write(&mut self, channel_id: u16, time_ns: u64, data: &[u8]) -> Result<()> {
        let sequence = self.sequences.entry(channel_id).or_insert(0);
        *sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: *sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.fail(e))
    }

    /// Encodes `message` as CDR and writes it.
    pub fn write_message<M: RosMessage + serde::Serialize>(
        &mut self,
        channel_id: u16,
        time_ns: u64,
        message: &M,
    ) -> Result<()> {
        let data = ros2::cdr::encode(message)?;
        self.write(channel_id, time_ns, &data)
    }

    /// Writes the summary, flushes, and renames the file into place. Returns its size in bytes.
    pub fn finish(mut self) -> Result<u64> {
        self.writer.finish().map_err(|e| self.fail(e))?;
        let mut inner = self.writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(|e| Error::io(self.file.destination(), e))?;
        drop(inner);
        let destination = self.file.destination().to_path_buf();
        self.file.commit()?;
        let size = std::fs::metadata(&destination)
            .map_err(|e| Error::io(&destination, e))?
            .len();
        Ok(size)
    }
}
