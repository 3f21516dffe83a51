//! Reading a log once, in log-time order, with memory bounded by the chunks that overlap in
//! time (the `mcap` crate's indexed reader over positioned reads; where no chunks overlap,
//! straight from each chunk's decompressed records, in the order that reader gives). A log
//! without chunk indexes is read whole, in file order.

use std::collections::HashMap;
use std::fs::File;
use std::io::{Read, Seek};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::ChunkIndex;
use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use super::chunk::{self, MAX_RECORD_BYTES};
use ahead::{Chunks, Fetched};

mod ahead;
#[cfg(test)]
mod tests;
use crate::error::{Error, Result};

/// One message of the input log.
#[derive(Debug, Clone, Copy)]
pub struct InputMessage<'a> {
    /// Its channel, with topic, encoding, metadata and schema.
    pub channel: &'a Arc<mcap::Channel<'static>>,
    /// The channel's sequence number of the message.
    pub sequence: u32,
    /// Log time, ns.
    pub log_time: u64,
    /// Publish time, ns.
    pub publish_time: u64,
    /// The encoded message.
    pub data: &'a [u8],
}

/// What [`LogReader::for_each`] sees.
#[derive(Debug, Clone)]
pub enum LogEvent<'a> {
    /// A chunk, as it is first read.
    Chunk(RawChunk<'a>),
    /// A message.
    Message(InputMessage<'a>),
    /// A chunk that failed to decompress or to match its CRC: what, where, and the messages
    /// lost. Its messages are skipped.
    Damaged(String),
}

/// A chunk of the input as stored: for copying without decompressing.
#[derive(Debug, Clone, Copy)]
pub struct RawChunk<'a> {
    /// Its entry in the summary.
    pub index: &'a mcap::records::ChunkIndex,
    /// The chunk record, opcode included.
    pub record: &'a [u8],
    /// The message index records that follow it.
    pub message_indexes: &'a [u8],
}

/// An MCAP log read with positioned reads, chunk by chunk, so memory stays bounded however
/// long the log is.
pub struct LogReader {
    file: File,
    path: PathBuf,
    size: u64,
    summary: mcap::Summary,
    /// Set when the summary was missing or unreadable and the log is read by scanning.
    recovered: Option<super::ScanReport>,
    strict: bool,
}

impl LogReader {
    /// Opens the log at `path` and reads its summary.
    pub fn open(path: &Path) -> Result<LogReader> {
        let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
        let size = file.metadata().map_err(|e| Error::io(path, e))?.len();
        let not_mcap = || Error::NotMcap { path: path.into() };
        let mut magic = [0u8; 8];
        file.read_exact_at(&mut magic, 0).map_err(|_| not_mcap())?;
        if magic != mcap::MAGIC {
            return Err(not_mcap());
        }
        let options = SummaryReaderOptions::default()
            .with_file_size(size)
            .with_record_length_limit(MAX_RECORD_BYTES);
        let mut reader = SummaryReader::new_with_options(options);
        let fail = |e| Error::mcap(path, e);
        while let Some(event) = reader.next_event() {
            match event.map_err(fail)? {
                SummaryReadEvent::ReadRequest(need) => {
                    let n = file
                        .read(reader.insert(need))
                        .map_err(|e| Error::io(path, e))?;
                    reader.notify_read(n);
                }
                SummaryReadEvent::SeekRequest(to) => {
                    let at = file.seek(to).map_err(|e| Error::io(path, e))?;
                    reader.notify_seeked(at);
                }
            }
        }
        let summary = reader.finish().ok_or_else(|| Error::Log {
            path: path.into(),
            message: "no summary section (the recording may have been cut short)".into(),
        })?;
        Ok(LogReader {
            file,
            path: path.into(),
            size,
            summary,
            recovered: None,
            strict: false,
        })
    }

    /// Opens the log at `path`: by its summary if it has a sound one, else — a recording cut
    /// short, a damaged end — by scanning its records ([`recovered`](Self::recovered) says
    /// what the scan found). With `strict`, a damaged chunk met while scanning is an error.
    pub fn open_or_recover(path: &Path, strict: bool) -> Result<LogReader> {
        match Self::open(path) {
            Ok(reader) => Ok(reader),
            Err(e @ (Error::Io { .. } | Error::NotMcap { .. })) => Err(e),
            Err(why) => {
                let file = File::open(path).map_err(|e| Error::io(path, e))?;
                let size = file.metadata().map_err(|e| Error::io(path, e))?.len();
                let mut tail = [0u8; 8];
                let whole = size >= 16
                    && file.read_exact_at(&mut tail, size - 8).is_ok()
                    && tail == mcap::MAGIC;
                let why = if whole {
                    format!("its summary is unreadable ({why})")
                } else {
                    "it does not end with MCAP's closing magic: the recording stopped before it \
                     was finished"
                        .to_string()
                };
                let (summary, mut report) = super::recover::summary_of(&file, path, size)?;
                report
                    .warnings
                    .insert(0, format!("{why}; reading its records one by one"));
                Ok(LogReader {
                    file,
                    path: path.into(),
                    size,
                    summary,
                    recovered: Some(report),
                    strict,
                })
            }
        }
    }

    /// The log's path, as it was opened.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What the scan of a log without a usable summary found, if it was scanned.
    pub fn recovered(&self) -> Option<&super::ScanReport> {
        self.recovered.as_ref()
    }

    /// The log's summary: channels, schemas, statistics, chunk indexes.
    pub fn summary(&self) -> &mcap::Summary {
        &self.summary
    }

    /// Whether the log has chunk indexes, so that [`for_each`](Self::for_each) sees every
    /// chunk.
    pub fn has_chunk_indexes(&self) -> bool {
        !self.summary.chunk_indexes.is_empty()
    }

    /// Calls `visit` with every message in log-time order, and with each chunk as it is first
    /// read (before its messages).
    pub fn for_each(&self, visit: impl FnMut(LogEvent<'_>) -> Result<()>) -> Result<()> {
        self.for_each_read_ahead(0, visit)
    }

    /// [`for_each`](Self::for_each), with the next chunks read and decompressed on `readers`
    /// threads of their own, taking turns, while `visit` takes this one: decompression leaves
    /// the thread that `visit` keeps busy, at the cost of a chunk in memory per reader. With
    /// no readers, the chunks are read on this thread, as `for_each` does.
    pub fn for_each_read_ahead(
        &self,
        readers: usize,
        visit: impl FnMut(LogEvent<'_>) -> Result<()>,
    ) -> Result<()> {
        self.for_each_read_ahead_of(None, readers, visit)
    }

    /// [`for_each_read_ahead`](Self::for_each_read_ahead), skipping the chunks whose message
    /// indexes show none of `topics`' messages (the other messages of the chunks read are
    /// visited too). A pass that wants a few topics of a log then leaves the rest
    /// undecompressed: the input's chunks of a processed log.
    pub fn for_each_read_ahead_of(
        &self,
        topics: Option<&[&str]>,
        readers: usize,
        mut visit: impl FnMut(LogEvent<'_>) -> Result<()>,
    ) -> Result<()> {
        if self.recovered.is_some() {
            return self.for_each_scanned(|m| visit(LogEvent::Message(m)));
        }
        if self.summary.chunk_indexes.is_empty() {
            return self.for_each_in_file_order(|m| visit(LogEvent::Message(m)));
        }
        let mut wanted: Vec<usize> = (0..self.summary.chunk_indexes.len()).collect();
        if let Some(topics) = topics {
            let ids: Vec<u16> = (self.summary.channels.values())
                .filter(|c| topics.contains(&c.topic.as_str()))
                .map(|c| c.id)
                .collect();
            wanted.retain(|&k| {
                let indexes = &self.summary.chunk_indexes[k].message_index_offsets;
                indexes.is_empty() || ids.iter().any(|id| indexes.contains_key(id))
            });
        }
        let fail = |e| Error::mcap(&self.path, e);
        let options = IndexedReaderOptions::new().with_record_length_limit(MAX_RECORD_BYTES);
        // The indexed reader is handed each chunk's records decompressed here, where their CRC
        // is checked, as if they were stored uncompressed; a damaged chunk is handed over as
        // one record of an unknown (skipped) kind instead, and reported.
        let mut plain = self.summary.clone();
        plain.chunk_indexes = wanted
            .iter()
            .map(|&k| plain.chunk_indexes[k].clone())
            .collect();
        for c in &mut plain.chunk_indexes {
            c.compression = String::new();
            c.compressed_size = c.uncompressed_size;
        }
        let by_offset: HashMap<u64, usize> = (plain.chunk_indexes.iter().zip(&wanted))
            .filter_map(|(c, &k)| Some((c.compressed_data_offset().ok()?, k)))
            .collect();
        let mut reader = IndexedReader::new_with_options(&plain, options).map_err(fail)?;
        std::thread::scope(|scope| {
            let mut chunks = if readers > 0 {
                Chunks::Ahead(self.read_ahead(scope, readers, self.chunk_order(&wanted)))
            } else {
                Chunks::Here(Box::default())
            };
            while let Some(event) = reader.next_event() {
                match event.map_err(fail)? {
                    IndexedReadEvent::ReadChunkRequest { offset, length } => {
                        let Some(&k) = by_offset.get(&offset) else {
                            return Err(Error::Log {
                                path: self.path.clone(),
                                message: format!("no chunk in the summary at byte offset {offset}"),
                            });
                        };
                        let index = &self.summary.chunk_indexes[k];
                        let (fetched, whole) = self.take_chunk(k, &mut chunks, &mut visit)?;
                        let skipped;
                        let records = if whole {
                            &fetched.unpacked
                        } else {
                            skipped = skipped_records(length);
                            &skipped
                        };
                        self.check_records(index, records.len(), length as u64)?;
                        reader
                            .insert_chunk_record_data(offset, records)
                            .map_err(fail)?;
                        chunks.recycle(fetched);
                    }
                    IndexedReadEvent::Message { header, data } => {
                        let channel =
                            self.summary
                                .channels
                                .get(&header.channel_id)
                                .ok_or_else(|| Error::Log {
                                    path: self.path.clone(),
                                    message: format!(
                                        "message at log time {} names unknown channel {}",
                                        header.log_time, header.channel_id
                                    ),
                                })?;
                        visit(LogEvent::Message(InputMessage {
                            channel,
                            sequence: header.sequence,
                            log_time: header.log_time,
                            publish_time: header.publish_time,
                            data,
                        }))?;
                    }
                }
            }
            Ok(())
        })
    }

    /// Chunks `wanted` in the order the indexed reader asks for them: by their first log
    /// time, then their place.
    fn chunk_order(&self, wanted: &[usize]) -> Vec<usize> {
        let chunks = &self.summary.chunk_indexes;
        let mut order = wanted.to_vec();
        order.sort_by_key(|&k| (chunks[k].message_start_time, chunks[k].chunk_start_offset));
        order
    }

    /// Chunk `k` of the summary, from `chunks`, once `visit` has seen it: as stored, if its
    /// records are whole (then `true`), or as damaged.
    fn take_chunk(
        &self,
        k: usize,
        chunks: &mut Chunks,
        visit: &mut impl FnMut(LogEvent<'_>) -> Result<()>,
    ) -> Result<(Fetched, bool)> {
        let index = &self.summary.chunk_indexes[k];
        let fetched = chunks.take(self, k)?;
        let (record, message_indexes) = fetched.raw.split_at(index.chunk_length as usize);
        match &fetched.records {
            Ok(()) => visit(LogEvent::Chunk(RawChunk {
                index,
                record,
                message_indexes,
            }))?,
            Err(fault) => visit(LogEvent::Damaged(damaged(index, message_indexes, fault)))?,
        }
        let whole = fetched.records.is_ok();
        Ok((fetched, whole))
    }

    /// Fails unless chunk `index`'s records are `want` bytes long, as its index says.
    fn check_records(&self, index: &ChunkIndex, len: usize, want: u64) -> Result<()> {
        if len as u64 == want {
            return Ok(());
        }
        Err(Error::Log {
            path: self.path.clone(),
            message: format!(
                "chunk at byte offset {}: {len} bytes of records, not {want}",
                index.chunk_start_offset
            ),
        })
    }

    /// Reads `len` bytes at `offset` into `buffer`, checked against the file's size.
    fn read_at(&self, offset: u64, len: u64, what: &str, buffer: &mut Vec<u8>) -> Result<()> {
        let end = offset
            .checked_add(len)
            .filter(|&e| e <= self.size && len <= MAX_RECORD_BYTES as u64);
        if end.is_none() {
            return Err(Error::Log {
                path: self.path.clone(),
                message: format!(
                    "{what} at byte offset {offset} ({len} bytes) runs past the end of the file"
                ),
            });
        }
        // Exactly: buffers are reused, and a doubled one would stay doubled. Not cleared
        // first: only what the buffer grows by is zeroed before the read overwrites it all.
        buffer.reserve_exact((len as usize).saturating_sub(buffer.len()));
        buffer.resize(len as usize, 0);
        self.file
            .read_exact_at(buffer, offset)
            .map_err(|e| Error::io(&self.path, e))
    }

    /// Reads a chunk record and its message indexes into `buffer`.
    fn read_chunk<'s>(
        &'s self,
        index: &'s ChunkIndex,
        buffer: &'s mut Vec<u8>,
    ) -> Result<RawChunk<'s>> {
        let len = index
            .chunk_length
            .saturating_add(index.message_index_length);
        self.read_at(index.chunk_start_offset, len, "chunk", buffer)?;
        let (record, message_indexes) = buffer.split_at(index.chunk_length as usize);
        Ok(RawChunk {
            index,
            record,
            message_indexes,
        })
    }

    /// A log without a usable summary: its records in file order, as the scan finds them.
    fn for_each_scanned(
        &self,
        mut visit: impl FnMut(InputMessage<'_>) -> Result<()>,
    ) -> Result<()> {
        super::recover::scan(
            &self.file,
            &self.path,
            self.size,
            self.strict,
            &mut |found| {
                let super::recover::Found::Message {
                    channel_id,
                    sequence,
                    log_time,
                    publish_time,
                    data,
                } = found
                else {
                    return Ok(());
                };
                // A channel whose record was lost: counted by the first scan, skipped.
                let Some(channel) = self.summary.channels.get(&channel_id) else {
                    return Ok(());
                };
                visit(InputMessage {
                    channel,
                    sequence,
                    log_time,
                    publish_time,
                    data,
                })
            },
        )
        .map(|_| ())
    }

    /// A log without chunk indexes: read whole, in file order.
    fn for_each_in_file_order(
        &self,
        mut visit: impl FnMut(InputMessage<'_>) -> Result<()>,
    ) -> Result<()> {
        // SAFETY: a read-only map of a log nobody should be writing while it is read.
        let bytes =
            unsafe { memmap2::Mmap::map(&self.file) }.map_err(|e| Error::io(&self.path, e))?;
        for message in mcap::MessageStream::new(&bytes).map_err(|e| Error::mcap(&self.path, e))? {
            let message = message.map_err(|e| Error::mcap(&self.path, e))?;
            let channel = self
                .summary
                .channels
                .get(&message.channel.id)
                .cloned()
                .unwrap_or_else(|| Arc::new(owned_channel(&message.channel)));
            visit(InputMessage {
                channel: &channel,
                sequence: message.sequence,
                log_time: message.log_time,
                publish_time: message.publish_time,
                data: &message.data,
            })?;
        }
        Ok(())
    }
}

/// `len` bytes of chunk records holding no message: one record of a private opcode, which
/// readers skip (or zeros, too short for a record).
/// What a damaged chunk (its index, its message indexes as stored, and what is wrong) loses.
fn damaged(index: &ChunkIndex, message_indexes: &[u8], fault: &str) -> String {
    let lost = message_count(message_indexes);
    format!(
        "chunk at byte offset {} ({lost} messages, log time {:.6} .. {:.6} s): {fault}; its \
         messages are skipped",
        index.chunk_start_offset,
        index.message_start_time as f64 / 1e9,
        index.message_end_time as f64 / 1e9,
    )
}

fn skipped_records(len: usize) -> Vec<u8> {
    let mut out = vec![0u8; len];
    if len >= 9 {
        out[0] = 0xff;
        out[1..9].copy_from_slice(&((len - 9) as u64).to_le_bytes());
    }
    out
}

/// The messages the message index records in `bytes` list.
fn message_count(bytes: &[u8]) -> usize {
    chunk::records(bytes)
        .map_while(|r| r.ok())
        .filter(|r| r.opcode == mcap::records::op::MESSAGE_INDEX && r.body.len() >= 6)
        // channel id (2), then the entries' byte length (4), 16 bytes an entry.
        .map(|r| u32::from_le_bytes(r.body[2..6].try_into().expect("4 bytes")) as usize / 16)
        .sum()
}

fn owned_channel(channel: &mcap::Channel<'_>) -> mcap::Channel<'static> {
    mcap::Channel {
        id: channel.id,
        topic: channel.topic.clone(),
        schema: channel.schema.as_ref().map(|s| {
            Arc::new(mcap::Schema {
                id: s.id,
                name: s.name.clone(),
                encoding: s.encoding.clone(),
                data: std::borrow::Cow::Owned(s.data.to_vec()),
            })
        }),
        message_encoding: channel.message_encoding.clone(),
        metadata: channel.metadata.clone(),
    }
}
