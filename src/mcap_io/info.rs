//! `scanmap info`: what an MCAP log holds, read from its summary section.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use crate::error::{Error, Result};

/// One channel of a log.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u16,
    /// Topic name.
    pub topic: String,
    /// Schema (message type) name; empty without a schema.
    pub schema: String,
    /// Schema encoding, e.g. `ros2msg`.
    pub schema_encoding: String,
    /// Message encoding, e.g. `cdr`.
    pub message_encoding: String,
    /// Messages on the channel.
    pub messages: u64,
    /// Messages per second over the log's time range.
    pub rate_hz: f64,
}

/// Chunks of one compression.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ChunkInfo {
    /// Number of chunks.
    pub chunks: u64,
    /// Their size on disk.
    pub compressed_bytes: u64,
    /// Their size uncompressed.
    pub uncompressed_bytes: u64,
    /// Uncompressed / compressed.
    pub ratio: f64,
}

/// A summary of a log, in the spirit of `mcap info`.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LogInfo {
    /// File size.
    pub file_bytes: u64,
    /// Header profile, e.g. `ros2`.
    pub profile: String,
    /// Header library: what wrote the file.
    pub library: String,
    /// Messages in the log.
    pub messages: u64,
    /// First log time, ns.
    pub start_ns: u64,
    /// Last log time, ns.
    pub end_ns: u64,
    /// Last minus first log time, seconds.
    pub duration_s: f64,
    /// Channels by topic.
    pub channels: Vec<ChannelInfo>,
    /// By compression name (`zstd`, `lz4`, `none`).
    pub compression: BTreeMap<String, ChunkInfo>,
    /// For a log without a usable summary or index, read by scanning its records: what the
    /// scan found (where it is cut, what was damaged). Empty for a sound log.
    pub recovered: Vec<String>,
}

/// Summarises the MCAP log in `bytes` (`path` names it in errors).
pub fn log_info(bytes: &[u8], path: &Path) -> Result<LogInfo> {
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(Error::NotMcap { path: path.into() });
    }
    let fail = |e| Error::mcap(path, e);
    let (profile, library) = match mcap::read::LinearReader::new(bytes).map_err(fail)?.next() {
        Some(Ok(mcap::records::Record::Header(h))) => (h.profile, h.library),
        Some(Err(e)) => return Err(fail(e)),
        _ => {
            return Err(Error::Log {
                path: path.into(),
                message: "the file does not start with an MCAP header record".into(),
            });
        }
    };
    let summary = match mcap::Summary::read(bytes) {
        Ok(Some(summary)) => summary,
        Ok(None) | Err(_) => return scanned_info(bytes.len() as u64, path, profile, library),
    };
    let mut compression: BTreeMap<String, ChunkInfo> = BTreeMap::new();
    for chunk in &summary.chunk_indexes {
        let name = if chunk.compression.is_empty() {
            "none"
        } else {
            &chunk.compression
        };
        let entry = compression.entry(name.to_string()).or_default();
        entry.chunks += 1;
        entry.compressed_bytes += chunk.compressed_size;
        entry.uncompressed_bytes += chunk.uncompressed_size;
    }
    let what = LogInfo {
        file_bytes: bytes.len() as u64,
        profile,
        library,
        compression,
        ..Default::default()
    };
    Ok(summary_info(&summary, what))
}

/// `what` (file size, profile, library, chunks, recovery notes) completed from a log's
/// summary: its messages, time range and channels, and the chunks' ratios.
pub fn summary_info(summary: &mcap::Summary, what: LogInfo) -> LogInfo {
    let stats = summary.stats.clone().unwrap_or_default();
    let duration_s = stats
        .message_end_time
        .saturating_sub(stats.message_start_time) as f64
        / 1e9;
    let mut channels: Vec<ChannelInfo> = summary
        .channels
        .values()
        .map(|c| {
            let messages = stats.channel_message_counts.get(&c.id).copied();
            channel_info(c, messages.unwrap_or(0), duration_s)
        })
        .collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic).then(a.id.cmp(&b.id)));
    let mut compression = what.compression;
    for entry in compression.values_mut() {
        entry.ratio = entry.uncompressed_bytes as f64 / entry.compressed_bytes.max(1) as f64;
    }
    LogInfo {
        messages: stats.message_count,
        start_ns: stats.message_start_time,
        end_ns: stats.message_end_time,
        duration_s,
        channels,
        compression,
        ..what
    }
}

/// What a log without a usable summary holds, by scanning its records.
fn scanned_info(file_bytes: u64, path: &Path, profile: String, library: String) -> Result<LogInfo> {
    let reader = super::LogReader::open_or_recover(path, false)?;
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    let (mut start, mut end, mut messages) = (u64::MAX, 0u64, 0u64);
    reader.for_each(|event| {
        if let super::LogEvent::Message(m) = event {
            *counts.entry(m.channel.id).or_default() += 1;
            start = start.min(m.log_time);
            end = end.max(m.log_time);
            messages += 1;
        }
        Ok(())
    })?;
    let start = if messages == 0 { 0 } else { start };
    let duration_s = end.saturating_sub(start) as f64 / 1e9;
    let mut channels: Vec<ChannelInfo> = reader
        .summary()
        .channels
        .values()
        .map(|c| channel_info(c, counts.get(&c.id).copied().unwrap_or(0), duration_s))
        .collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic).then(a.id.cmp(&b.id)));
    let report = reader.recovered().cloned().unwrap_or_default();
    let mut recovered = report.warnings;
    recovered.push(format!(
        "{messages} messages in {} chunks read ({} damaged)",
        report.chunks, report.damaged_chunks
    ));
    Ok(LogInfo {
        file_bytes,
        profile,
        library,
        messages,
        start_ns: start,
        end_ns: end,
        duration_s,
        channels,
        compression: BTreeMap::new(),
        recovered,
    })
}

/// A channel's line: its names and encodings, and `messages` over `duration_s`.
fn channel_info(c: &mcap::Channel<'_>, messages: u64, duration_s: f64) -> ChannelInfo {
    let schema =
        |f: fn(&mcap::Schema<'_>) -> String| c.schema.as_deref().map(f).unwrap_or_default();
    ChannelInfo {
        id: c.id,
        topic: c.topic.clone(),
        schema: schema(|s| s.name.clone()),
        schema_encoding: schema(|s| s.encoding.clone()),
        message_encoding: c.message_encoding.clone(),
        messages,
        rate_hz: rate(messages, duration_s),
    }
}

/// Messages per second; a single message (or none) over no time has no rate.
fn rate(messages: u64, duration_s: f64) -> f64 {
    if messages < 2 || duration_s <= 0.0 {
        0.0
    } else {
        (messages - 1) as f64 / duration_s
    }
}

impl fmt::Display for LogInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "profile:   {}", self.profile)?;
        writeln!(f, "library:   {}", self.library)?;
        writeln!(f, "size:      {:.2} MB", self.file_bytes as f64 / 1e6)?;
        writeln!(f, "messages:  {}", self.messages)?;
        writeln!(
            f,
            "time:      {:.9} .. {:.9} s ({:.3} s)",
            self.start_ns as f64 / 1e9,
            self.end_ns as f64 / 1e9,
            self.duration_s
        )?;
        writeln!(f, "channels:")?;
        let width = self
            .channels
            .iter()
            .map(|c| c.topic.len())
            .max()
            .unwrap_or(0);
        for c in &self.channels {
            writeln!(
                f,
                "  ({}) {:width$}  {:6} msgs  {:8.2} Hz  {} [{}/{}]",
                c.id,
                c.topic,
                c.messages,
                c.rate_hz,
                c.schema,
                c.schema_encoding,
                c.message_encoding
            )?;
        }
        if !self.recovered.is_empty() {
            writeln!(f, "recovered (no usable summary; records scanned):")?;
            for note in &self.recovered {
                writeln!(f, "  {note}")?;
            }
            return Ok(());
        }
        writeln!(f, "chunks:")?;
        for (name, c) in &self.compression {
            writeln!(
                f,
                "  {name}: {} chunks, {:.2} MB -> {:.2} MB (ratio {:.2})",
                c.chunks,
                c.uncompressed_bytes as f64 / 1e6,
                c.compressed_bytes as f64 / 1e6,
                c.ratio
            )?;
        }
        Ok(())
    }
}
