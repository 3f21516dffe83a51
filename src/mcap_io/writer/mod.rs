//! An MCAP writer of ROS logs, in either profile ([`Profile`]): for ROS 2, `ros2msg` schemas
//! byte-identical to rosbag2's and `cdr` messages; for ROS 1, rosbag's `ros1msg` texts and
//! `ros1` messages. Chunked, indexed and summarised, written atomically.
//!
//! Chunks are compressed on worker threads while the next chunk fills, and written in order. The
//! records are the `mcap` crate's own ([`mcap::records`]), laid out as its writer lays them
//! out: magic, header, chunks each followed by their message indexes, data end, then a summary
//! of schemas, channels, statistics and chunk indexes with summary offsets, footer, magic.
//! Schema and channel records go in the chunk of the first message after them (compressed,
//! and before the messages that use them); before a chunk copied from an input log, outside.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::Write;
use std::path::Path;
use std::sync::mpsc;

use mcap::records::{self, MessageIndexEntry, op};

use crate::error::{Error, Result};
use crate::output::AtomicFile;
use crate::profile::Profile;
use crate::ros2::RosMessage;
use records_bytes::{body, push_message_head, push_record, schema_record};
use seal::{Body, OpenChunk, SealedChunk, seal};
use sink::Sink;
use stream::StreamedChunk;

mod channels;
mod records_bytes;
mod seal;
mod sink;
mod stream;
mod summary;
#[cfg(test)]
mod tests;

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

impl Compression {
    /// The name MCAP records use.
    pub(super) fn record_name(self) -> &'static str {
        match self {
            Compression::Zstd => "zstd",
            Compression::Lz4 => "lz4",
            Compression::None => "",
        }
    }
}

/// How a [`LogWriter`] lays out its file. The defaults suit LiDAR logs.
#[derive(Debug, Clone)]
pub struct WriterParams {
    /// Chunk compression. Default zstd.
    pub compression: Compression,
    /// Compression level; 0 is the codec's default (zstd 3). Default 0.
    pub compression_level: u32,
    /// Largest uncompressed chunk in bytes; a single larger message gets a chunk of its own.
    /// Default 4 MiB: two KITTI scans.
    pub chunk_size: u64,
    /// Chunks compressed at once. Default: the number of CPUs.
    pub threads: usize,
    /// The ROS profile of the log: its header's, and that of the messages
    /// [`add_channel`](LogWriter::add_channel) and
    /// [`write_message`](LogWriter::write_message) write. Default ROS 2.
    pub profile: Profile,
}

impl Default for WriterParams {
    fn default() -> Self {
        WriterParams {
            compression: Compression::Zstd,
            compression_level: 0,
            chunk_size: 4 << 20,
            threads: std::thread::available_parallelism().map_or(2, |n| n.get()),
            profile: Profile::Ros2,
        }
    }
}

/// Messages from this size on, handed over whole, are written from their own buffers when
/// chunks are stored uncompressed.
const OWNED_MIN: usize = 256 << 10;

/// Writes ROS 2 messages to an MCAP file that appears under its name only on
/// [`finish`](Self::finish). Dropped unfinished, it leaves nothing behind.
pub struct LogWriter {
    sink: Sink,
    file: AtomicFile,
    params: WriterParams,
    schema_ids: HashMap<(String, String, Vec<u8>), u16>,
    schemas: BTreeMap<u16, Vec<u8>>,
    channels: BTreeMap<u16, records::Channel>,
    sequences: HashMap<u16, u32>,
    chunk: OpenChunk,
    in_flight: VecDeque<mpsc::Receiver<std::io::Result<SealedChunk>>>,
    /// Emptied chunk buffers, reused: fresh multi-megabyte buffers cost a page fault per 4 KiB.
    spare: Vec<Vec<u8>>,
    /// Buffers handed over with [`write_owned`](LogWriter::write_owned) and written out: the
    /// caller's to take back and reuse.
    returned: Vec<Vec<u8>>,
    /// Schema and channel records not yet written: they go in the next chunk that has a
    /// message (so a streaming reader meets them first, and they are compressed).
    pending: Vec<u8>,
    chunk_indexes: Vec<records::ChunkIndex>,
    message_counts: BTreeMap<u16, u64>,
    bounds: Option<(u64, u64)>,
}

impl LogWriter {
    /// Starts a log at `path`, whose folder must exist.
    pub fn create(path: &Path, params: &WriterParams) -> Result<LogWriter> {
        let file = AtomicFile::create(path)?;
        let mut sink = Sink {
            out: file.writer()?,
            position: 0,
            crc: crc32fast::Hasher::new(),
        };
        let mut head = mcap::MAGIC.to_vec();
        let header = records::Header {
            profile: params.profile.name().into(),
            library: concat!("scanmap ", env!("CARGO_PKG_VERSION")).into(),
        };
        push_record(&mut head, op::HEADER, &body(&header));
        sink.write(&head).map_err(|e| Error::io(path, e))?;
        Ok(LogWriter {
            sink,
            file,
            params: WriterParams {
                threads: params.threads.max(1),
                ..params.clone()
            },
            schema_ids: HashMap::new(),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            sequences: HashMap::new(),
            chunk: OpenChunk::default(),
            in_flight: VecDeque::new(),
            spare: Vec::new(),
            returned: Vec::new(),
            pending: Vec::new(),
            chunk_indexes: Vec::new(),
            message_counts: BTreeMap::new(),
            bounds: None,
        })
    }

    fn io_error(&self, e: std::io::Error) -> Error {
        Error::io(self.file.destination(), e)
    }

    /// The log's ROS profile.
    pub fn profile(&self) -> Profile {
        self.params.profile
    }

    /// Writes one encoded message with log time = publish time = `time_ns`, numbered in its
    /// channel's sequence.
    pub fn write(&mut self, channel_id: u16, time_ns: u64, data: &[u8]) -> Result<()> {
        let sequence = self.next_sequence(channel_id);
        self.write_raw(channel_id, sequence, time_ns, time_ns, data)
    }

    /// The next number in `channel_id`'s sequence.
    fn next_sequence(&mut self, channel_id: u16) -> u32 {
        let sequence = self.sequences.entry(channel_id).or_insert(0);
        *sequence = sequence.wrapping_add(1);
        *sequence
    }

    /// Writes one encoded message exactly as given.
    pub fn write_raw(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<()> {
        self.begin_message(channel_id, sequence, log_time, publish_time, data.len())?;
        self.chunk.records.extend_from_slice(data);
        Ok(())
    }

    /// Writes one encoded message, as [`write`](Self::write), taking its buffer: stored
    /// uncompressed, a large message is written from it, not copied into its chunk. `crc`, if
    /// given, is the CRC of `data` (worked out where `data` was made, while in the cache).
    /// The buffer comes back from [`take_returned`](Self::take_returned) once written.
    pub fn write_owned(
        &mut self,
        channel_id: u16,
        time_ns: u64,
        data: Vec<u8>,
        crc: Option<crc32fast::Hasher>,
    ) -> Result<()> {
        if self.params.compression != Compression::None || data.len() < OWNED_MIN {
            self.write(channel_id, time_ns, &data)?;
            self.returned.push(data);
            return Ok(());
        }
        let sequence = self.next_sequence(channel_id);
        self.begin_message(channel_id, sequence, time_ns, time_ns, data.len())?;
        let crc = crc.unwrap_or_else(|| {
            let mut crc = crc32fast::Hasher::new();
            crc.update(&data);
            crc
        });
        let chunk = &mut self.chunk;
        chunk.bodies.push(Body {
            at: chunk.records.len(),
            data,
            crc,
        });
        Ok(())
    }

    /// Writes one message of `len` bytes, as [`write`](Self::write), that `fill` writes piece
    /// by piece. A compressed message larger than a chunk is compressed as `fill` makes it,
    /// in a chunk of its own, and never held whole: the cumulative map of a long drive.
    pub fn write_with(
        &mut self,
        channel_id: u16,
        time_ns: u64,
        len: usize,
        fill: &mut dyn FnMut(&mut dyn Write) -> std::io::Result<()>,
    ) -> Result<()> {
        let record_len = 9 + 22 + len as u64;
        if self.params.compression == Compression::None
            || self.pending.len() as u64 + record_len <= self.params.chunk_size
        {
            let sequence = self.next_sequence(channel_id);
            self.begin_message(channel_id, sequence, time_ns, time_ns, len)?;
            let start = self.chunk.records.len();
            fill(&mut self.chunk.records).map_err(|e| self.io_error(e))?;
            let written = self.chunk.records.len() - start;
            assert_eq!(
                written, len,
                "a message promised {len} bytes and gave {written}"
            );
            return Ok(());
        }
        assert!(
            self.channels.contains_key(&channel_id),
            "channel {channel_id} was not added with add_channel"
        );
        // Behind every chunk before it, in order.
        self.seal_chunk()?;
        while !self.in_flight.is_empty() {
            self.write_oldest()?;
        }
        let sequence = self.next_sequence(channel_id);
        // Schemas and channels not yet written go first, as in any chunk.
        let mut head = std::mem::take(&mut self.pending);
        let offset = head.len() as u64;
        push_message_head(&mut head, channel_id, sequence, time_ns, time_ns, len);
        let size = head.len() as u64 + len as u64;
        let (compression, level) = (self.params.compression, self.params.compression_level);
        let sealed = (|| {
            let mut chunk = StreamedChunk::new(compression, level, size)?;
            chunk.write_all(&head)?;
            fill(&mut chunk)?;
            let entry = MessageIndexEntry {
                log_time: time_ns,
                offset,
            };
            chunk.seal(
                (time_ns, time_ns),
                BTreeMap::from([(channel_id, vec![entry])]),
            )
        })()
        .map_err(|e| self.io_error(e))?;
        self.bounds = Some(widen(self.bounds, time_ns));
        *self.message_counts.entry(channel_id).or_insert(0) += 1;
        self.write_chunk(sealed).map_err(|e| self.io_error(e))
    }

    /// Whether chunks are stored uncompressed: [`write_owned`](Self::write_owned) then takes a
    /// CRC worth working out where a message is made.
    pub fn is_uncompressed(&self) -> bool {
        self.params.compression == Compression::None
    }

    /// The buffers handed to [`write_owned`](Self::write_owned) that are written out.
    pub fn take_returned(&mut self) -> Vec<Vec<u8>> {
        std::mem::take(&mut self.returned)
    }

    /// Starts a message record of `len` bytes of data in the open chunk (sealing it first if
    /// the record would overfill it): all but the data.
    fn begin_message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        len: usize,
    ) -> Result<()> {
        assert!(
            self.channels.contains_key(&channel_id),
            "channel {channel_id} was not added with add_channel"
        );
        let record_len = 9 + 22 + len as u64;
        let open = self.chunk.len() as u64;
        if self.chunk.bounds.is_some() && open + record_len > self.params.chunk_size {
            self.seal_chunk()?;
        }
        let chunk = &mut self.chunk;
        // Schemas and channels go in the chunk of the first message after them, compressed.
        chunk.records.append(&mut self.pending);
        let offset = chunk.len() as u64;
        chunk
            .indexes
            .entry(channel_id)
            .or_default()
            .push(MessageIndexEntry { log_time, offset });
        let records = &mut chunk.records;
        records.reserve(record_len as usize);
        push_message_head(records, channel_id, sequence, log_time, publish_time, len);
        chunk.bounds = Some(widen(chunk.bounds, log_time));
        self.bounds = Some(widen(self.bounds, log_time));
        *self.message_counts.entry(channel_id).or_insert(0) += 1;
        Ok(())
    }

    /// Encodes `message` in the log's profile and writes it.
    pub fn write_message<M: RosMessage + serde::Serialize>(
        &mut self,
        channel_id: u16,
        time_ns: u64,
        message: &M,
    ) -> Result<()> {
        let data = self.params.profile.encode(message)?;
        self.write(channel_id, time_ns, &data)
    }

    /// Hands the open chunk to a compression thread, first writing out the oldest one if all
    /// threads are busy.
    fn seal_chunk(&mut self) -> Result<()> {
        if self.chunk.len() == 0 {
            return Ok(());
        }
        while self.in_flight.len() >= self.params.threads {
            self.write_oldest()?;
        }
        // The next chunk's buffer is sized once, not grown by doubling (copies, page faults).
        let next = OpenChunk {
            records: self.buffer(),
            ..OpenChunk::default()
        };
        let chunk = std::mem::replace(&mut self.chunk, next);
        let (compression, level) = (self.params.compression, self.params.compression_level);
        if !chunk.bodies.is_empty() {
            // Stored uncompressed (see `write_owned`), with little besides its bodies to hash:
            // sealed and written here, so that the bodies go back at once, not after the
            // chunks behind it.
            while !self.in_flight.is_empty() {
                self.write_oldest()?;
            }
            let sealed =
                seal(chunk, compression, level, Vec::new()).map_err(|e| self.io_error(e))?;
            return self.write_chunk(sealed).map_err(|e| self.io_error(e));
        }
        let out = self.buffer();
        // On rayon's long-lived threads: a thread per chunk would leave a malloc arena per
        // thread behind, and memory would grow with the log.
        let (done, result) = mpsc::sync_channel(1);
        rayon::spawn(move || {
            let _ = done.send(seal(chunk, compression, level, out));
        });
        self.in_flight.push_back(result);
        Ok(())
    }

    /// Writes the schema and channel records no chunk has taken yet, outside any chunk: before
    /// a copied chunk that may use them, or at the end.
    fn write_pending(&mut self) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let pending = std::mem::take(&mut self.pending);
        self.sink.write(&pending).map_err(|e| self.io_error(e))
    }

    /// An empty buffer for a chunk: a spare one, or a new one of a chunk's size.
    fn buffer(&mut self) -> Vec<u8> {
        self.spare
            .pop()
            .unwrap_or_else(|| Vec::with_capacity(self.params.chunk_size as usize + (64 << 10)))
    }

    /// Keeps `buffer` for a later chunk, up to the buffers the chunks in flight need.
    fn recycle(&mut self, mut buffer: Vec<u8>) {
        if self.spare.len() < 2 * self.params.threads + 2
            && buffer.capacity() >= self.params.chunk_size as usize
        {
            buffer.clear();
            self.spare.push(buffer);
        }
    }

    fn write_oldest(&mut self) -> Result<()> {
        let Some(result) = self.in_flight.pop_front() else {
            return Ok(());
        };
        let sealed = result
            .recv()
            .expect("chunk compression does not panic")
            .map_err(|e| self.io_error(e))?;
        self.write_chunk(sealed).map_err(|e| self.io_error(e))
    }

    /// Writes a chunk record and its message indexes, and remembers its chunk index.
    fn write_chunk(&mut self, sealed: SealedChunk) -> std::io::Result<()> {
        let chunk_start = self.sink.position;
        let mut head = Vec::with_capacity(64);
        let header = body(&sealed.header);
        head.push(op::CHUNK);
        let data_len = sealed.header.compressed_size as usize;
        head.extend_from_slice(&((header.len() + data_len) as u64).to_le_bytes());
        head.extend_from_slice(&header);
        self.sink.write(&head)?;
        self.sink
            .write_hashed(&sealed.data, &sealed.bodies, &sealed.data_crc)?;
        let chunk_length = self.sink.position - chunk_start;
        self.recycle(sealed.data);
        self.recycle(sealed.spare);
        self.returned
            .extend(sealed.bodies.into_iter().map(|body| body.data));

        let index_start = self.sink.position;
        let mut message_index_offsets = BTreeMap::new();
        let mut indexes = Vec::new();
        for (channel_id, entries) in sealed.indexes {
            message_index_offsets.insert(channel_id, index_start + indexes.len() as u64);
            let index = records::MessageIndex {
                channel_id,
                records: entries,
            };
            push_record(&mut indexes, op::MESSAGE_INDEX, &body(&index));
        }
        self.sink.write(&indexes)?;
        self.chunk_indexes.push(records::ChunkIndex {
            message_start_time: sealed.header.message_start_time,
            message_end_time: sealed.header.message_end_time,
            chunk_start_offset: chunk_start,
            chunk_length,
            message_index_offsets,
            message_index_length: indexes.len() as u64,
            compression: sealed.header.compression,
            compressed_size: sealed.header.compressed_size,
            uncompressed_size: sealed.header.uncompressed_size,
        });
        Ok(())
    }

    /// Writes the last chunks, the summary and the footer, flushes, and renames the file into
    /// place. Returns its size in bytes.
    pub fn finish(mut self) -> Result<u64> {
        self.seal_chunk()?;
        while !self.in_flight.is_empty() {
            self.write_oldest()?;
        }
        self.write_pending()?;
        let summary = summary::section(&self, self.sink.position + DATA_END_BYTES);
        self.write_data_end().map_err(|e| self.io_error(e))?;
        self.sink.write(&summary).map_err(|e| self.io_error(e))?;
        self.sink.out.flush().map_err(|e| self.io_error(e))?;
        let size = self.sink.position;
        drop(self.sink);
        self.file.commit()?;
        Ok(size)
    }

    /// Ends the data section with its CRC.
    fn write_data_end(&mut self) -> std::io::Result<()> {
        let data_end = records::DataEnd {
            data_section_crc: self.sink.crc.clone().finalize(),
        };
        let mut end = Vec::new();
        push_record(&mut end, op::DATA_END, &body(&data_end));
        debug_assert_eq!(end.len() as u64, DATA_END_BYTES);
        self.sink.write(&end)
    }
}

/// A data end record's size: opcode, length, CRC.
const DATA_END_BYTES: u64 = 1 + 8 + 4;

fn widen(bounds: Option<(u64, u64)>, t: u64) -> (u64, u64) {
    match bounds {
        None => (t, t),
        Some((start, end)) => (start.min(t), end.max(t)),
    }
}
