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
        if self.summary.chunk_indexes.is_empty() {
            return self.for_each_in_file_order(visit);
        }
        let fail = |e| Error::mcap(&self.path, e);
        let mut reader = IndexedReader::new(&self.summary).map_err(fail)?;
        while let Some(event) = reader.next_event() {
            match event.map_err(fail)? {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    let start = offset as usize;
                    let chunk = start
                        .checked_add(length)
                        .and_then(|end| self.bytes.get(start..end))
                        .ok_or_else(|| Error::Log {
                            path: self.path.clone(),
                            message: format!(
                                "chunk at byte offset {offset} ({length} bytes) runs past the end of the file"
                            ),
                        })?;
                    reader
                        .insert_chunk_record_data(offset, chunk)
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
                    visit(InputMessage {
                        channel,
                        sequence: header.sequence,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        data,
                    })?;
                }
            }
        }
        Ok(())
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
