//! Reading a log whose summary is missing or unreadable — a recording cut short by a crash, a
//! copy that stopped early — record by record in file order. Each chunk is decompressed and
//! CRC-checked on its own: one that fails is skipped with a warning naming its offset, and
//! the scan goes on. The scan stops at the first record that runs past the end of the file.

use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::Path;
use std::sync::Arc;

use mcap::records::{Record, op};

use super::reader::MAX_RECORD_BYTES;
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

/// Largest chunk, uncompressed, that a scan decompresses.
const MAX_CHUNK_BYTES: u64 = MAX_RECORD_BYTES as u64;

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
                if let Some(records) = cut_chunk_records(&body) {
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
                match chunk_records(&body) {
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

/// A chunk's records, decompressed and CRC-checked, or what is wrong with it.
pub(crate) fn chunk_records(body: &[u8]) -> std::result::Result<Vec<u8>, String> {
    let mut records = Vec::new();
    chunk_records_into(body, &mut Unpacker::default(), &mut records)?;
    Ok(records)
}

/// Decompression state kept from chunk to chunk.
#[derive(Default)]
pub(crate) struct Unpacker {
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

/// Decompresses and CRC-checks a chunk's records into `records` (whose allocation is reused),
/// or says what is wrong with it.
pub(crate) fn chunk_records_into(
    body: &[u8],
    unpacker: &mut Unpacker,
    records: &mut Vec<u8>,
) -> std::result::Result<(), String> {
    let Record::Chunk { header, data } =
        mcap::parse_record(op::CHUNK, body).map_err(|e| format!("unreadable header ({e})"))?
    else {
        return Err("not a chunk".into());
    };
    if header.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(format!(
            "claims {} bytes uncompressed, more than the {MAX_CHUNK_BYTES} a chunk may hold",
            header.uncompressed_size
        ));
    }
    let want = header.uncompressed_size as usize;
    records.clear();
    match header.compression.as_str() {
        "" => records.extend_from_slice(&data),
        "zstd" => {
            let zstd = match &mut unpacker.zstd {
                Some(d) => d,
                none => {
                    none.insert(zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: {e}"))?)
                }
            };
            records.reserve_exact(want);
            zstd.decompress_to_buffer(&data[..], records)
                .map_err(|e| format!("zstd: {e}"))?;
        }
        "lz4" => {
            records.reserve_exact(want);
            let mut decoder = lz4::Decoder::new(&data[..]).map_err(|e| format!("lz4: {e}"))?;
            std::io::copy(&mut decoder, records).map_err(|e| format!("lz4: {e}"))?;
        }
        other => return Err(format!("unknown compression {other:?}")),
    };
    if records.len() != want {
        return Err(format!(
            "decompresses to {} bytes, not the {want} its header says",
            records.len()
        ));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(records) != header.uncompressed_crc {
        return Err("CRC mismatch".into());
    }
    Ok(())
}

/// What can be decompressed of a chunk whose end is cut off: `body` is its record from the
/// header on, as far as the file goes. Whole records at the start of the result are sound
/// messages (the CRC, of the whole, cannot be checked).
fn cut_chunk_records(body: &[u8]) -> Option<Vec<u8>> {
    use std::io::Read;
    let u64_at = |at: usize| Some(u64::from_le_bytes(body.get(at..at + 8)?.try_into().ok()?));
    let uncompressed_size = u64_at(16)?.min(MAX_CHUNK_BYTES);
    let name_len = u32::from_le_bytes(body.get(28..32)?.try_into().ok()?) as usize;
    let compression = std::str::from_utf8(body.get(32..32 + name_len)?).ok()?;
    let data = body.get(32 + name_len + 8..)?;
    let mut out = Vec::new();
    let limit = uncompressed_size;
    // Decoding stops with an error where the data does; what came before is kept.
    let _ = match compression {
        "" => {
            out.extend_from_slice(&data[..data.len().min(limit as usize)]);
            Ok(0)
        }
        "zstd" => zstd::stream::read::Decoder::new(data)
            .ok()?
            .take(limit)
            .read_to_end(&mut out),
        "lz4" => lz4::Decoder::new(data)
            .ok()?
            .take(limit)
            .read_to_end(&mut out),
        _ => return None,
    };
    Some(out)
}

/// Visits the records inside a chunk (at `offset` in the file); returns the messages.
fn records_in(
    records: &[u8],
    offset: u64,
    path: &Path,
    visit: &mut dyn FnMut(Found<'_>) -> Result<()>,
) -> Result<u64> {
    let mut at = 0usize;
    let mut messages = 0;
    while at + 9 <= records.len() {
        let opcode = records[at];
        let len = u64::from_le_bytes(records[at + 1..at + 9].try_into().expect("8 bytes"));
        let end = (at as u64 + 9).saturating_add(len);
        if end > records.len() as u64 {
            break; // Checked by the CRC; a chunk written without one may end short.
        }
        let body = &records[at + 9..end as usize];
        messages += record(opcode, body, offset, path, visit)?;
        at = end as usize;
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
