//! A ROS 2 MCAP writer: profile `ros2`, `ros2msg` schemas byte-identical to rosbag2's, `cdr`
//! messages, chunked, indexed and summarised, written atomically.
//!
//! Chunks are compressed on worker threads while the next chunk fills, and written in order. The
//! records are the `mcap` crate's own ([`mcap::records`]), laid out as its writer lays them
//! out: magic, header, chunks each followed by their message indexes, data end, then a summary
//! of schemas, channels, statistics and chunk indexes with summary offsets, footer, magic.
//! Schema and channel records go in the chunk of the first message after them (compressed,
//! and before the messages that use them); before a chunk copied from an input log, outside.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::{BufWriter, Cursor, Write};
use std::path::Path;
use std::sync::mpsc;

use binrw::BinWrite;
use mcap::records::{self, MessageIndexEntry, op};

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

impl Compression {
    /// The name MCAP records use.
    fn record_name(self) -> &'static str {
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
}

impl Default for WriterParams {
    fn default() -> Self {
        WriterParams {
            compression: Compression::Zstd,
            compression_level: 0,
            chunk_size: 4 << 20,
            threads: std::thread::available_parallelism().map_or(2, |n| n.get()),
        }
    }
}

/// Messages from this size on, handed over whole, are written from their own buffers when
/// chunks are stored uncompressed.
const OWNED_MIN: usize = 256 << 10;

/// Serialises an mcap record body with binrw.
fn body<T: for<'a> BinWrite<Args<'a> = ()>>(record: &T) -> Vec<u8> {
    let mut buf = Vec::new();
    record
        .write_le(&mut Cursor::new(&mut buf))
        .expect("writing to memory cannot fail");
    buf
}

/// Appends a record: opcode, u64 length, body.
fn push_record(out: &mut Vec<u8>, opcode: u8, body: &[u8]) {
    out.push(opcode);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

fn schema_record(id: u16, name: &str, encoding: &str, data: &[u8]) -> Vec<u8> {
    let mut b = body(&records::SchemaHeader {
        id,
        name: name.into(),
        encoding: encoding.into(),
    });
    b.extend_from_slice(&(data.len() as u32).to_le_bytes());
    b.extend_from_slice(data);
    let mut out = Vec::with_capacity(b.len() + 9);
    push_record(&mut out, op::SCHEMA, &b);
    out
}

/// A chunk being filled: its records uncompressed, and where each message starts. Large
/// message bodies handed over whole stay in their own buffers (`bodies`), each at its place
/// among the records, when the chunk is stored uncompressed: they are written from there
/// rather than copied in.
#[derive(Default)]
struct OpenChunk {
    records: Vec<u8>,
    bodies: Vec<Body>,
    indexes: BTreeMap<u16, Vec<MessageIndexEntry>>,
    bounds: Option<(u64, u64)>,
}

/// A message body kept in its own buffer: it goes after the first `at` bytes of its chunk's
/// `records`, and its CRC was worked out where it was made.
struct Body {
    at: usize,
    data: Vec<u8>,
    crc: crc32fast::Hasher,
}

impl OpenChunk {
    /// The chunk's length, bodies included.
    fn len(&self) -> usize {
        self.records.len() + bodies_len(&self.bodies)
    }
}

/// The bytes of `bodies`.
fn bodies_len(bodies: &[Body]) -> usize {
    bodies.iter().map(|body| body.data.len()).sum()
}

/// `records` with `bodies` in their places, in order.
fn pieces<'a>(records: &'a [u8], bodies: &'a [Body]) -> Vec<Piece<'a>> {
    let mut out = Vec::with_capacity(2 * bodies.len() + 1);
    let mut from = 0;
    for body in bodies {
        out.push(Piece::Inline(&records[from..body.at]));
        out.push(Piece::Body(body));
        from = body.at;
    }
    out.push(Piece::Inline(&records[from..]));
    out
}

/// A stretch of a chunk: of its records buffer, or a body of its own.
enum Piece<'a> {
    Inline(&'a [u8]),
    Body(&'a Body),
}

/// A chunk compressed, ready to write; `spare` is its emptied records buffer, for reuse.
struct SealedChunk {
    header: records::ChunkHeader,
    /// The chunk's data, or with `bodies` (uncompressed only) its records between them.
    data: Vec<u8>,
    bodies: Vec<Body>,
    /// The CRC of `data`, for the data section's: computed with the chunk, off the thread
    /// that writes.
    data_crc: crc32fast::Hasher,
    indexes: BTreeMap<u16, Vec<MessageIndexEntry>>,
    spare: Vec<u8>,
}

thread_local! {
    /// Each compression thread's zstd context and its level: its tables are allocated once,
    /// not per chunk.
    static ZSTD: std::cell::RefCell<Option<(i32, zstd::bulk::Compressor<'static>)>> =
        const { std::cell::RefCell::new(None) };
}

/// A zstd compressor at `level`, tuned for point clouds at levels 2 and 3: floats repeat in
/// matches of 4 or 5 bytes (sign and exponent bytes, equal neighbours), and zstd's fast
/// strategy looking for matches of 5 bytes or more finds them as well as the default for these
/// levels, in less time (docs/mcap.md). Level 1 stays zstd's, the fastest (`process`'s
/// default, for topics it can make again). The output is plain zstd.
pub(crate) fn zstd_compressor(level: i32) -> std::io::Result<zstd::bulk::Compressor<'static>> {
    use zstd::zstd_safe::{CParameter, Strategy};
    let mut compressor = zstd::bulk::Compressor::new(level)?;
    if (2..=3).contains(&level) {
        compressor.set_parameter(CParameter::Strategy(Strategy::ZSTD_fast))?;
        compressor.set_parameter(CParameter::MinMatch(5))?;
    }
    Ok(compressor)
}

/// Compresses `records` into `out` (emptied first).
fn compress(
    records: &[u8],
    compression: Compression,
    level: u32,
    mut out: Vec<u8>,
) -> std::io::Result<Vec<u8>> {
    out.clear();
    match compression {
        Compression::Zstd => {
            out.reserve_exact(zstd::zstd_safe::compress_bound(records.len()));
            ZSTD.with_borrow_mut(|context| {
                let level = level as i32;
                if context.as_ref().is_none_or(|(l, _)| *l != level) {
                    *context = Some((level, zstd_compressor(level)?));
                }
                let (_, compressor) = context.as_mut().expect("set above");
                compressor.compress_to_buffer(records, &mut out)?;
                Ok(out)
            })
        }
        Compression::Lz4 => {
            let mut encoder = lz4::EncoderBuilder::new().level(level).build(out)?;
            encoder.write_all(records)?;
            let (out, result) = encoder.finish();
            result.map(|_| out)
        }
        Compression::None => {
            out.extend_from_slice(records);
            Ok(out)
        }
    }
}

fn seal(
    chunk: OpenChunk,
    compression: Compression,
    level: u32,
    out: Vec<u8>,
) -> std::io::Result<SealedChunk> {
    let uncompressed_size = chunk.len() as u64;
    // `write_owned` keeps bodies of their own only in chunks stored uncompressed.
    debug_assert!(compression == Compression::None || chunk.bodies.is_empty());
    let mut records_crc = crc32fast::Hasher::new();
    for piece in pieces(&chunk.records, &chunk.bodies) {
        match piece {
            Piece::Inline(bytes) => records_crc.update(bytes),
            Piece::Body(body) => records_crc.combine(&body.crc),
        }
    }
    // Uncompressed, the records are the data as they are: no copy, and no second CRC.
    let (data, data_crc, mut spare) = match compression {
        Compression::None => (chunk.records, records_crc.clone(), out),
        _ => {
            let data = compress(&chunk.records, compression, level, out)?;
            let mut crc = crc32fast::Hasher::new();
            crc.update(&data);
            (data, crc, chunk.records)
        }
    };
    let (start, end) = chunk.bounds.unwrap_or((0, 0));
    let header = records::ChunkHeader {
        message_start_time: start,
        message_end_time: end,
        uncompressed_size,
        uncompressed_crc: records_crc.finalize(),
        compression: compression.record_name().into(),
        compressed_size: (data.len() + bodies_len(&chunk.bodies)) as u64,
    };
    spare.clear();
    Ok(SealedChunk {
        header,
        data,
        bodies: chunk.bodies,
        data_crc,
        indexes: chunk.indexes,
        spare,
    })
}

/// The output stream, counting bytes and the CRC of the data section as they pass.
struct Sink {
    out: BufWriter<crate::output::Writeback>,
    position: u64,
    crc: crc32fast::Hasher,
}

impl Sink {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.out.write_all(bytes)?;
        self.crc.update(bytes);
        self.position += bytes.len() as u64;
        Ok(())
    }

    /// Writes `records` with `bodies` in their places, whose CRC is `crc` (a chunk's, computed
    /// where it was sealed).
    fn write_hashed(
        &mut self,
        records: &[u8],
        bodies: &[Body],
        crc: &crc32fast::Hasher,
    ) -> std::io::Result<()> {
        for piece in pieces(records, bodies) {
            let bytes = match piece {
                Piece::Inline(bytes) => bytes,
                Piece::Body(body) => &body.data,
            };
            self.out.write_all(bytes)?;
            self.position += bytes.len() as u64;
        }
        self.crc.combine(crc);
        Ok(())
    }
}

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
            profile: ros2::PROFILE.into(),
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

    /// Registers a schema (once per distinct content) and returns its id.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> u16 {
        let key = (name.to_string(), encoding.to_string(), data.to_vec());
        if let Some(&id) = self.schema_ids.get(&key) {
            return id;
        }
        let id = self.schemas.keys().next_back().map_or(1, |&m| m + 1);
        self.insert_schema(id, key)
            .expect("a fresh id cannot conflict");
        id
    }

    /// Registers a schema under the id it has in an input log, so that copied chunks keep
    /// their meaning. The same id with other content is an error.
    pub fn add_schema_with_id(
        &mut self,
        id: u16,
        name: &str,
        encoding: &str,
        data: &[u8],
    ) -> Result<u16> {
        self.insert_schema(id, (name.to_string(), encoding.to_string(), data.to_vec()))?;
        Ok(id)
    }

    fn insert_schema(&mut self, id: u16, key: (String, String, Vec<u8>)) -> Result<()> {
        let record = schema_record(id, &key.0, &key.1, &key.2);
        if let Some(existing) = self.schemas.get(&id) {
            return if *existing == record {
                Ok(())
            } else {
                Err(Error::Argument {
                    name: key.0,
                    message: format!("schema id {id} is already taken by another schema"),
                })
            };
        }
        self.pending.extend_from_slice(&record);
        self.schemas.insert(id, record);
        self.schema_ids.entry(key).or_insert(id);
        Ok(())
    }

    /// Registers a channel (once per distinct content) and returns its id. `schema_id` 0 means
    /// no schema.
    pub fn add_raw_channel(
        &mut self,
        topic: &str,
        schema_id: u16,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16> {
        if let Some(c) = self.channels.values().find(|c| {
            c.topic == topic
                && c.schema_id == schema_id
                && c.message_encoding == message_encoding
                && &c.metadata == metadata
        }) {
            return Ok(c.id);
        }
        let id = match self.channels.keys().next_back() {
            None => 1,
            Some(&u16::MAX) => {
                return Err(Error::Argument {
                    name: topic.into(),
                    message: "a log holds at most 65535 channels".into(),
                });
            }
            Some(&m) => m + 1,
        };
        self.add_raw_channel_with_id(id, topic, schema_id, message_encoding, metadata)
    }

    /// Registers a channel under the id it has in an input log. The same id with other
    /// content is an error.
    pub fn add_raw_channel_with_id(
        &mut self,
        id: u16,
        topic: &str,
        schema_id: u16,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16> {
        let channel = records::Channel {
            id,
            schema_id,
            topic: topic.into(),
            message_encoding: message_encoding.into(),
            metadata: metadata.clone(),
        };
        if let Some(existing) = self.channels.get(&id) {
            return if *existing == channel {
                Ok(id)
            } else {
                Err(Error::Argument {
                    name: topic.into(),
                    message: format!("channel id {id} is already taken by {}", existing.topic),
                })
            };
        }
        push_record(&mut self.pending, op::CHANNEL, &body(&channel));
        self.channels.insert(id, channel);
        Ok(id)
    }

    /// Copies a chunk of an input log as it is: its record (`chunk`, from its opcode on) and
    /// the message index records after it. Its channels must have been added with their input
    /// ids; count its messages with [`note_copied`](Self::note_copied).
    pub fn write_raw_chunk(
        &mut self,
        index: &records::ChunkIndex,
        chunk: &[u8],
        message_indexes: &[u8],
    ) -> Result<()> {
        self.write_pending()?;
        let start = self.sink.position;
        self.sink.write(chunk).map_err(|e| self.io_error(e))?;
        self.sink
            .write(message_indexes)
            .map_err(|e| self.io_error(e))?;
        let old_indexes_start = index.chunk_start_offset + index.chunk_length;
        let new_indexes_start = start + chunk.len() as u64;
        self.chunk_indexes.push(records::ChunkIndex {
            chunk_start_offset: start,
            chunk_length: chunk.len() as u64,
            message_index_offsets: index
                .message_index_offsets
                .iter()
                .map(|(&c, &o)| (c, o - old_indexes_start + new_indexes_start))
                .collect(),
            message_index_length: message_indexes.len() as u64,
            ..index.clone()
        });
        Ok(())
    }

    /// Counts a message that arrived in a chunk copied with [`write_raw_chunk`](Self::write_raw_chunk).
    pub fn note_copied(&mut self, channel_id: u16, log_time: u64) {
        self.bounds = Some(widen(self.bounds, log_time));
        *self.message_counts.entry(channel_id).or_insert(0) += 1;
    }

    /// Registers a channel of message type `M` on `topic` (and `M`'s schema, once).
    pub fn add_channel<M: RosMessage>(&mut self, topic: &str) -> Result<u16> {
        let text = schema::full_definition(M::TYPE_NAME)
            .expect("scanmap ships the definition of every type it writes");
        let schema_id = self.add_schema(M::TYPE_NAME, ros2::SCHEMA_ENCODING, text.as_bytes());
        self.add_raw_channel(topic, schema_id, ros2::MESSAGE_ENCODING, &BTreeMap::new())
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
        records.push(op::MESSAGE);
        records.extend_from_slice(&(22 + len as u64).to_le_bytes());
        records.extend_from_slice(&channel_id.to_le_bytes());
        records.extend_from_slice(&sequence.to_le_bytes());
        records.extend_from_slice(&log_time.to_le_bytes());
        records.extend_from_slice(&publish_time.to_le_bytes());
        chunk.bounds = Some(widen(chunk.bounds, log_time));
        self.bounds = Some(widen(self.bounds, log_time));
        *self.message_counts.entry(channel_id).or_insert(0) += 1;
        Ok(())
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
        self.write_summary().map_err(|e| self.io_error(e))?;
        self.sink.out.flush().map_err(|e| self.io_error(e))?;
        let size = self.sink.position;
        drop(self.sink);
        self.file.commit()?;
        Ok(size)
    }

    fn write_summary(&mut self) -> std::io::Result<()> {
        let data_end = records::DataEnd {
            data_section_crc: self.sink.crc.clone().finalize(),
        };
        let mut end = Vec::new();
        push_record(&mut end, op::DATA_END, &body(&data_end));
        self.sink.write(&end)?;

        let summary_start = self.sink.position;
        let mut summary = Vec::new();
        let mut offsets = Vec::new();
        let mut group = |summary: &mut Vec<u8>, opcode: u8, records: Vec<Vec<u8>>| {
            let start = summary.len() as u64;
            for r in records {
                summary.extend_from_slice(&r);
            }
            offsets.push(records::SummaryOffset {
                group_opcode: opcode,
                group_start: summary_start + start,
                group_length: summary.len() as u64 - start,
            });
        };
        let record = |opcode: u8, b: Vec<u8>| {
            let mut out = Vec::with_capacity(b.len() + 9);
            push_record(&mut out, opcode, &b);
            out
        };
        if !self.schemas.is_empty() {
            group(
                &mut summary,
                op::SCHEMA,
                self.schemas.values().cloned().collect(),
            );
        }
        if !self.channels.is_empty() {
            let channels = self
                .channels
                .values()
                .map(|c| record(op::CHANNEL, body(c)))
                .collect();
            group(&mut summary, op::CHANNEL, channels);
        }
        let (start, end) = self.bounds.unwrap_or((0, 0));
        let statistics = records::Statistics {
            message_count: self.message_counts.values().sum(),
            schema_count: self.schemas.len() as u16,
            channel_count: self.channels.len() as u32,
            attachment_count: 0,
            metadata_count: 0,
            chunk_count: self.chunk_indexes.len() as u32,
            message_start_time: start,
            message_end_time: end,
            channel_message_counts: self.message_counts.clone(),
        };
        group(
            &mut summary,
            op::STATISTICS,
            vec![record(op::STATISTICS, body(&statistics))],
        );
        if !self.chunk_indexes.is_empty() {
            let indexes = self
                .chunk_indexes
                .iter()
                .map(|c| record(op::CHUNK_INDEX, body(c)))
                .collect();
            group(&mut summary, op::CHUNK_INDEX, indexes);
        }
        let summary_offset_start = summary_start + summary.len() as u64;
        for offset in &offsets {
            push_record(&mut summary, op::SUMMARY_OFFSET, &body(offset));
        }
        // The footer's CRC covers the summary and the footer up to the CRC itself.
        summary.push(op::FOOTER);
        summary.extend_from_slice(&20u64.to_le_bytes());
        summary.extend_from_slice(&summary_start.to_le_bytes());
        summary.extend_from_slice(&summary_offset_start.to_le_bytes());
        let summary_crc = crc32fast::hash(&summary);
        summary.extend_from_slice(&summary_crc.to_le_bytes());
        summary.extend_from_slice(mcap::MAGIC);
        self.sink.write(&summary)
    }
}

fn widen(bounds: Option<(u64, u64)>, t: u64) -> (u64, u64) {
    match bounds {
        None => (t, t),
        Some((start, end)) => (start.min(t), end.max(t)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::{PoseStamped, TFMessage};

    #[test]
    fn tuned_zstd_shrinks_point_clouds_at_least_as_much_and_round_trips() {
        let params = crate::synth::SynthParams {
            scans: 1,
            ..Default::default()
        };
        let world = crate::synth::world(&params);
        let lidar = crate::synth::LidarParams::default();
        let scan = crate::synth::simulate(&world.scene, &world.world_from_lidar[0], &lidar, 1);
        let bytes: &[u8] = bytemuck::cast_slice(&scan.points);
        for level in [2, 3] {
            let tuned = zstd_compressor(level).unwrap().compress(bytes).unwrap();
            let plain = zstd::bulk::Compressor::new(level)
                .unwrap()
                .compress(bytes)
                .unwrap();
            assert!(
                tuned.len() <= plain.len(),
                "level {level}: {} tuned, {} plain",
                tuned.len(),
                plain.len()
            );
            assert_eq!(zstd::decode_all(&tuned[..]).unwrap(), bytes);
        }
    }

    fn write_log(path: &Path, params: &WriterParams) -> Vec<(u16, u64, Vec<u8>)> {
        let mut log = LogWriter::create(path, params).unwrap();
        let a = log.add_channel::<TFMessage>("/a").unwrap();
        let b = log.add_channel::<PoseStamped>("/b").unwrap();
        assert_eq!(log.add_channel::<TFMessage>("/a").unwrap(), a);
        assert_eq!(log.add_channel::<TFMessage>("/c").unwrap(), 3);
        let mut written = Vec::new();
        for i in 0..200u64 {
            let channel = if i % 3 == 0 { b } else { a };
            let data: Vec<u8> = (0..(i * 97 % 5000)).map(|j| (i + j) as u8).collect();
            log.write(channel, 1_000 + i * 10, &data).unwrap();
            written.push((channel, 1_000 + i * 10, data));
        }
        log.finish().unwrap();
        written
    }

    fn check_log(bytes: &[u8], written: &[(u16, u64, Vec<u8>)], compression: &str) {
        // A linear read returns every message, in order, with its bytes.
        let linear: Vec<_> = mcap::MessageStream::new(bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.id, m.log_time, m.data.into_owned())
            })
            .collect();
        assert_eq!(linear, written);

        // The summary agrees, and every message index entry finds its message.
        let summary = mcap::Summary::read(bytes).unwrap().unwrap();
        let stats = summary.stats.as_ref().unwrap();
        assert_eq!(stats.message_count, written.len() as u64);
        assert_eq!(
            (stats.message_start_time, stats.message_end_time),
            (1_000, 2_990)
        );
        assert_eq!(summary.channels.len(), 3);
        assert_eq!(summary.schemas.len(), 2);
        assert!(summary.chunk_indexes.len() > 1);
        let mut found = 0;
        for chunk in &summary.chunk_indexes {
            assert_eq!(chunk.compression, compression);
            assert!(chunk.uncompressed_size <= 64 << 10);
            for (_, entries) in summary.read_message_indexes(bytes, chunk).unwrap() {
                for entry in entries {
                    let m = summary.seek_message(bytes, chunk, &entry).unwrap();
                    assert!(written.iter().any(|w| w.1 == m.log_time && w.2 == *m.data));
                    found += 1;
                }
            }
        }
        assert_eq!(found, written.len());

        // The data-section and summary CRCs are those of the bytes.
        let footer = mcap::read::footer(bytes).unwrap();
        let summary_end = bytes.len() - mcap::MAGIC.len() - 4;
        let crc = u32::from_le_bytes(bytes[summary_end..summary_end + 4].try_into().unwrap());
        assert_eq!(
            crc,
            crc32fast::hash(&bytes[footer.summary_start as usize..summary_end])
        );
        let data_end = footer.summary_start as usize - 13;
        assert_eq!(bytes[data_end], op::DATA_END);
        let data_crc = u32::from_le_bytes(bytes[data_end + 9..data_end + 13].try_into().unwrap());
        assert_eq!(data_crc, crc32fast::hash(&bytes[..data_end]));
    }

    #[test]
    fn a_multi_chunk_log_reads_back_linearly_and_through_its_indexes() {
        let dir = tempfile::tempdir().unwrap();
        for (compression, name) in [
            (Compression::Zstd, "zstd"),
            (Compression::Lz4, "lz4"),
            (Compression::None, ""),
        ] {
            let path = dir.path().join(format!("{name}.mcap"));
            let params = WriterParams {
                compression,
                chunk_size: 64 << 10,
                threads: 3,
                ..Default::default()
            };
            let written = write_log(&path, &params);
            check_log(&std::fs::read(&path).unwrap(), &written, name);
        }
    }

    #[test]
    fn the_thread_count_does_not_change_the_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let (one, four) = (dir.path().join("1.mcap"), dir.path().join("4.mcap"));
        let params = |threads| WriterParams {
            chunk_size: 64 << 10,
            threads,
            ..Default::default()
        };
        write_log(&one, &params(1));
        write_log(&four, &params(4));
        assert!(std::fs::read(one).unwrap() == std::fs::read(four).unwrap());
    }

    #[test]
    fn messages_handed_over_whole_are_written_as_if_copied() {
        let dir = tempfile::tempdir().unwrap();
        for compression in [Compression::None, Compression::Zstd, Compression::Lz4] {
            let params = WriterParams {
                compression,
                chunk_size: 1 << 20,
                threads: 2,
                ..Default::default()
            };
            let (copied, whole) = (
                dir.path().join("copied.mcap"),
                dir.path().join("whole.mcap"),
            );
            let mut a = LogWriter::create(&copied, &params).unwrap();
            let mut b = LogWriter::create(&whole, &params).unwrap();
            let (ca, cb) = (
                a.add_channel::<TFMessage>("/a").unwrap(),
                b.add_channel::<TFMessage>("/a").unwrap(),
            );
            // Large bodies (some with their CRC, some without; two in a row; one first in its
            // chunk, one larger than a chunk) between small messages, and small ones whole.
            let sizes = [
                10,
                300 << 10,
                20,
                400 << 10,
                500 << 10,
                7,
                2 << 20,
                300 << 10,
                1000,
            ];
            let mut large = Vec::new();
            let mut returned = Vec::new();
            for (i, &size) in sizes.iter().enumerate() {
                let data: Vec<u8> = (0..size).map(|j| (i * 31 + j * 7) as u8).collect();
                let t = 100 + i as u64;
                a.write(ca, t, &data).unwrap();
                if size >= OWNED_MIN {
                    large.push(data.clone());
                }
                let crc = (i % 2 == 0).then(|| {
                    let mut crc = crc32fast::Hasher::new();
                    crc.update(&data);
                    crc
                });
                b.write_owned(cb, t, data, crc).unwrap();
                returned.extend(
                    b.take_returned()
                        .into_iter()
                        .filter(|r| r.len() >= OWNED_MIN),
                );
            }
            a.finish().unwrap();
            b.finish().unwrap();
            let (copied, whole) = (
                std::fs::read(copied).unwrap(),
                std::fs::read(whole).unwrap(),
            );
            assert!(copied == whole, "{compression:?}: the files differ");
            let read: Vec<usize> = mcap::MessageStream::new(&whole)
                .unwrap()
                .map(|m| m.unwrap().data.len())
                .collect();
            assert_eq!(read, sizes);
            // The buffers come back in order, once written.
            assert!(!returned.is_empty(), "{compression:?}: none came back");
            assert_eq!(returned[..], large[..returned.len()], "{compression:?}");
        }
    }

    #[test]
    fn a_message_larger_than_a_chunk_gets_a_chunk_of_its_own() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.mcap");
        let params = WriterParams {
            chunk_size: 1 << 10,
            ..Default::default()
        };
        let mut log = LogWriter::create(&path, &params).unwrap();
        let a = log.add_channel::<TFMessage>("/a").unwrap();
        log.write(a, 1, &[7u8; 10]).unwrap();
        log.write(a, 2, &[8u8; 5000]).unwrap();
        log.write(a, 3, &[9u8; 10]).unwrap();
        log.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(summary.chunk_indexes.len(), 3);
        assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 3);
    }

    #[test]
    fn an_unfinished_log_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.mcap");
        let mut log = LogWriter::create(&path, &WriterParams::default()).unwrap();
        let a = log.add_channel::<TFMessage>("/a").unwrap();
        log.write(a, 1, b"abc").unwrap();
        drop(log);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
