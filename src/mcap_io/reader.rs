//! Reading a log once, in log-time order, with memory bounded by the chunks that overlap in
//! time (the `mcap` crate's indexed reader). A log without chunk indexes is read in file order.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader};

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
#[derive(Debug, Clone, Copy)]
pub enum LogEvent<'a> {
    /// A chunk, as it is first read.
    Chunk(RawChunk<'a>),
    /// A message.
    Message(InputMessage<'a>),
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

/// An MCAP log held in memory (usually memory-mapped), with its summary.
pub struct LogReader<'a> {
    bytes: &'a [u8],
    path: PathBuf,
    summary: mcap::Summary,
}

impl<'a> LogReader<'a> {
    /// Opens the log in `bytes`; `path` names it in errors.
    pub fn new(bytes: &'a [u8], path: &Path) -> Result<LogReader<'a>> {
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(Error::Log {
                path: path.into(),
                message: "not an MCAP file (no MCAP magic at byte 0)".into(),
            });
        }
        let summary = mcap::Summary::read(bytes)
            .map_err(|e| Error::mcap(path, e))?
            .ok_or_else(|| Error::Log {
                path: path.into(),
                message: "no summary section (the recording may have been cut short)".into(),
            })?;
        Ok(LogReader {
            bytes,
            path: path.into(),
            summary,
        })
    }

    /// The log's summary: channels, schemas, statistics, chunk indexes.
    pub fn summary(&self) -> &mcap::Summary {
        &self.summary
    }

    /// Calls `visit` with every message in log-time order.
    pub fn for_each_message(
        &self,
        mut visit: impl FnMut(InputMessage<'_>) -> Result<()>,
    ) -> Result<()> {
        self.for_each(|event| match event {
            LogEvent::Message(m) => visit(m),
            LogEvent::Chunk(_) => Ok(()),
        })
    }

    /// Whether the log has chunk indexes, so that [`for_each`](Self::for_each) sees every
    /// chunk.
    pub fn has_chunk_indexes(&self) -> bool {
        !self.summary.chunk_indexes.is_empty()
    }

    /// Calls `visit` with every message in log-time order, and with each chunk as it is first
    /// read (before its messages).
    pub fn for_each(&self, mut visit: impl FnMut(LogEvent<'_>) -> Result<()>) -> Result<()> {
        if self.summary.chunk_indexes.is_empty() {
            return self.for_each_in_file_order(|m| visit(LogEvent::Message(m)));
        }
        let fail = |e| Error::mcap(&self.path, e);
        let mut reader = IndexedReader::new(&self.summary).map_err(fail)?;
        while let Some(event) = reader.next_event() {
            match event.map_err(fail)? {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    if let Some(index) = self
                        .summary
                        .chunk_indexes
                        .iter()
                        .find(|c| c.compressed_data_offset().ok() == Some(offset))
                    {
                        visit(LogEvent::Chunk(self.raw_chunk(index)?))?;
                    }
                    let start = offset as usize;
                    let data = start
                        .checked_add(length)
                        .and_then(|end| self.bytes.get(start..end))
                        .ok_or_else(|| Error::Log {
                            path: self.path.clone(),
                            message: format!(
                                "chunk at byte offset {offset} ({length} bytes) runs past the end of the file"
                            ),
                        })?;
                    reader
                        .insert_chunk_record_data(offset, data)
                        .map_err(fail)?;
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
    }

    fn raw_chunk<'s>(&'s self, index: &'s mcap::records::ChunkIndex) -> Result<RawChunk<'s>> {
        let slice = |start: u64, len: u64, what: &str| {
            usize::try_from(start)
                .ok()
                .zip(usize::try_from(len).ok())
                .and_then(|(s, l)| self.bytes.get(s..s.checked_add(l)?))
                .ok_or_else(|| Error::Log {
                    path: self.path.clone(),
                    message: format!(
                        "{what} at byte offset {start} ({len} bytes) runs past the end of the file"
                    ),
                })
        };
        Ok(RawChunk {
            index,
            record: slice(index.chunk_start_offset, index.chunk_length, "chunk")?,
            message_indexes: slice(
                index.chunk_start_offset.saturating_add(index.chunk_length),
                index.message_index_length,
                "message indexes",
            )?,
        })
    }

    fn for_each_in_file_order(
        &self,
        mut visit: impl FnMut(InputMessage<'_>) -> Result<()>,
    ) -> Result<()> {
        for message in
            mcap::MessageStream::new(self.bytes).map_err(|e| Error::mcap(&self.path, e))?
        {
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
