//! Reading a log whose summary is missing or unreadable — a recording cut short by a crash, a
//! copy that stopped early — record by record in file order. Each chunk is decompressed and
//! CRC-checked on its own: one that fails is skipped with a warning naming its offset, and
//! the scan goes on. The scan stops at the first record that runs past the end of the file.

use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::Path;
use std::sync::Arc;

use mcap::records::{Record, op};

use super::chunk::{self, MAX_RECORD_BYTES};
use crate::error::{Error, Result};

/// A record the scan found, in file order.
pub(crate) enum Found<'a> {
    Schema(mcap::Schema<'static>),
    Channel {
        id: u16,
        schema_id: u16,
        topic: String,
        message_encoding: String,
        metadata: std::collections::BTreeMap<String, String>,
    },
    Message {
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &'a [u8],
    },
}

/// What a scan saw.
#[derive(Debug, Clone, Default)]
pub struct ScanReport {
    /// Messages found in complete, sound records.
    pub messages: u64,
    /// Chunks read.
    pub chunks: u64,
    /// Chunks skipped as damaged.
    pub damaged_chunks: u64,
    /// Where the file is cut: the offset of the first record that runs past its end.
    pub truncated_at: Option<u64>,
    /// Messages read from the part of a chunk cut off by the end of the file.
    pub cut_chunk_messages: u64,
    /// What was skipped or cut, each naming its byte offset.
    pub warnings: Vec<String>,
}

fn damaged(path: &Path, offset: u64, what: String, strict: bool) -> Result<String> {
    let message = format!("chunk at byte offset {offset}: {what}; its messages are skipped");
    if strict {
        return Err(Error::Log {
            path: path.into(),
            message: format!("{message} (--strict)"),
        });
    }
    Ok(message)
}

/// Scans `file` (`size` bytes, MCAP magic already checked) from its first record, calling
/// `visit` with each schema, channel and message. With `strict`, a damaged chunk is an error
/// rather than a warning.
pub(crate) fn scan(
    file: &File,
    path: &Path,
    size: u64,
    strict: bool,
    visit: &mut dyn FnMut(Found<'_>) -> Result<()>,
) -> Result<ScanReport> {
    let mut report = ScanReport::default();
    let mut pos = mcap::MAGIC.len() as u64;
    let mut head = [0u8; 9];
    let mut body = Vec::new();
    let io = |e| Error::io(path, e);
    // Whether the data section ends as it should (a data end record, a footer, the magic).
    let mut finished = false;
    while pos < size {
        if pos + 9 > size {
            report.truncated_at = Some(pos);
            break;
        }
        file.read_exact_at(&mut head, pos).map_err(io)?;
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        if opcode == mcap::MAGIC[0] && pos + 8 == size {
            finished = true; // The closing magic: the file is whole.
            break;
        }
        if len > MAX_RECORD_BYTES as u64 || pos + 9 + len > size {
            report.truncated_at = Some(pos);
            if opcode == op::CHUNK && len <= MAX_RECORD_BYTES as u64 {
                // The chunk being written when the recording stopped: the messages whose
                // bytes all made it are still there, at the start of its records.
                body.clear();
                body.resize((size - pos - 9) as usize, 0);
                file.read_exact_at(&mut body, pos + 9).map_err(io)?;
                if let Some(records) = chunk::cut_chunk_records(&body) {
                    let n = records_in(&records, pos, path, visit)?;
                    report.messages += n;
                    report.cut_chunk_messages = n;
                }
            }
            break;
        }
        body.clear();
        body.resize(len as usize, 0);
        file.read_exact_at(&mut body, pos + 9).map_err(io)?;
        match opcode {
            op::FOOTER | op::DATA_END => {
                finished = true;
                break;
            }
            op::CHUNK => {
                report.chunks += 1;
                match chunk::chunk_records(&body) {
                    Ok(records) => {
                        let n = records_in(&records, pos, path, visit)?;
                        report.messages += n;
                    }
                    Err(what) => {
                        report.damaged_chunks += 1;
                        report.warnings.push(damaged(path, pos, what, strict)?);
                    }
                }
            }
            op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                let n = record(opcode, &body, pos, path, visit)?;
                report.messages += n;
            }
            _ => {}
        }
        pos += 9 + len;
    }
    if !finished && report.truncated_at.is_none() {
        // Cut between two records: everything before is whole.
        report.truncated_at = Some(size);
    }
    if let Some(at) = report.truncated_at {
        report.warnings.push(format!(
            "the log is cut at byte offset {at} of {size}{}; the {} complete messages before the \
             cut are read ({} of them from the cut chunk)",
            if at < size {
                ": the record there runs past the end of the file"
            } else {
                ", after a whole record"
            },
            report.messages,
            report.cut_chunk_messages
        ));
    }
    Ok(report)
}

/// Visits the records inside a chunk (at `offset` in the file); returns the messages.
fn records_in(
    records: &[u8],
    offset: u64,
    path: &Path,
    visit: &mut dyn FnMut(Found<'_>) -> Result<()>,
) -> Result<u64> {
    let mut messages = 0;
    // A cut is checked by the CRC; a chunk written without one may end short.
    for raw in chunk::records(records).map_while(|r| r.ok()) {
        messages += record(raw.opcode, raw.body, offset, path, visit)?;
    }
    Ok(messages)
}

/// Visits one schema, channel or message record; returns 1 for a message.
fn record(
    opcode: u8,
    body: &[u8],
    offset: u64,
    path: &Path,
    visit: &mut dyn FnMut(Found<'_>) -> Result<()>,
) -> Result<u64> {
    let unreadable = |e: mcap::McapError| Error::Log {
        path: path.into(),
        message: format!("record in the chunk at byte offset {offset}: {e}"),
    };
    match opcode {
        op::SCHEMA => {
            if let Record::Schema { header, data } =
                mcap::parse_record(opcode, body).map_err(unreadable)?
            {
                visit(Found::Schema(mcap::Schema {
                    id: header.id,
                    name: header.name,
                    encoding: header.encoding,
                    data: std::borrow::Cow::Owned(data.into_owned()),
                }))?;
            }
            Ok(0)
        }
        op::CHANNEL => {
            if let Record::Channel(c) = mcap::parse_record(opcode, body).map_err(unreadable)? {
                visit(Found::Channel {
                    id: c.id,
                    schema_id: c.schema_id,
                    topic: c.topic,
                    message_encoding: c.message_encoding,
                    metadata: c.metadata,
                })?;
            }
            Ok(0)
        }
        op::MESSAGE => {
            if let Record::Message { header, data } =
                mcap::parse_record(opcode, body).map_err(unreadable)?
            {
                visit(Found::Message {
                    channel_id: header.channel_id,
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: &data,
                })?;
            }
            Ok(1)
        }
        _ => Ok(0),
    }
}

/// The schemas and channels of a log, from a scan: a summary to stand in for the missing one.
pub(crate) fn summary_of(
    file: &File,
    path: &Path,
    size: u64,
) -> Result<(mcap::Summary, ScanReport)> {
    let mut summary = mcap::Summary::default();
    let mut channels = Vec::new();
    let mut used: std::collections::BTreeMap<u16, u64> = Default::default();
    let mut report = scan(file, path, size, false, &mut |found| {
        match found {
            Found::Schema(s) => {
                summary.schemas.insert(s.id, Arc::new(s));
            }
            Found::Channel {
                id,
                schema_id,
                topic,
                message_encoding,
                metadata,
            } => channels.push((id, schema_id, topic, message_encoding, metadata)),
            Found::Message { channel_id, .. } => *used.entry(channel_id).or_default() += 1,
        }
        Ok(())
    })?;
    let orphans: u64 = used
        .iter()
        .filter(|(id, _)| !channels.iter().any(|c| c.0 == **id))
        .map(|(_, n)| n)
        .sum();
    if orphans > 0 {
        report.warnings.push(format!(
            "{orphans} messages name channels whose records were lost; they are skipped"
        ));
    }
    for (id, schema_id, topic, message_encoding, metadata) in channels {
        summary.channels.insert(
            id,
            Arc::new(mcap::Channel {
                id,
                topic,
                schema: summary.schemas.get(&schema_id).cloned(),
                message_encoding,
                metadata,
            }),
        );
    }
    Ok((summary, report))
}
