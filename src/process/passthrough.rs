//! What `process` copies from its input: every schema, channel and message but an earlier
//! run's `/scanmap/` topics. Chunks go over whole, undecompressed, where the input has chunk
//! indexes and nothing is dropped; else message by message.

use std::collections::BTreeMap;

use crate::error::Result;
use crate::mcap_io::{InputMessage, LogWriter, RawChunk};
use crate::names;
use crate::source::Source;

/// The copy of the input's channels in the output.
pub(super) struct Passthrough {
    /// Whole chunks are copied.
    whole_chunks: bool,
    /// Input channel id → output channel id, for the channels copied.
    ids: BTreeMap<u16, u16>,
    /// Messages copied so far.
    pub copied: u64,
}

impl Passthrough {
    /// Copies the input's schemas and channels (but earlier `/scanmap/` output, with a warning
    /// in `warnings`) into `log`, under their own ids if whole chunks are copied.
    pub fn new(reader: &Source, log: &mut LogWriter, warnings: &mut Vec<String>) -> Result<Self> {
        let summary = reader.summary();
        let whole_chunks = reader.has_chunk_indexes() && !has_earlier_output(summary);
        let ids = copy_channels(log, summary, whole_chunks, warnings)?;
        Ok(Passthrough {
            whole_chunks,
            ids,
            copied: 0,
        })
    }

    /// Copies a chunk of the input, if chunks are copied whole.
    pub fn chunk(&self, log: &mut LogWriter, chunk: RawChunk<'_>) -> Result<()> {
        if self.whole_chunks {
            log.write_raw_chunk(chunk.index, chunk.record, chunk.message_indexes)?;
        }
        Ok(())
    }

    /// Copies a message of the input (or counts it, if its chunk went over whole).
    pub fn message(&mut self, log: &mut LogWriter, message: &InputMessage<'_>) -> Result<()> {
        let Some(&out) = self.ids.get(&message.channel.id) else {
            return Ok(());
        };
        if self.whole_chunks {
            log.note_copied(out, message.log_time);
        } else {
            let (seq, log_time, publish_time) =
                (message.sequence, message.log_time, message.publish_time);
            log.write_raw(out, seq, log_time, publish_time, message.data)?;
        }
        self.copied += 1;
        Ok(())
    }
}

/// Whether the input holds topics of an earlier `process` run.
fn has_earlier_output(summary: &mcap::Summary) -> bool {
    summary
        .channels
        .values()
        .any(|c| c.topic.starts_with(names::PROCESS_PREFIX))
}

/// Copies the input's schemas and channels (but earlier `/scanmap/` output), under their own
/// ids if `keep_ids`; returns the map from input to output channel ids.
fn copy_channels(
    log: &mut LogWriter,
    summary: &mcap::Summary,
    keep_ids: bool,
    warnings: &mut Vec<String>,
) -> Result<BTreeMap<u16, u16>> {
    let mut ids = BTreeMap::new();
    let mut channels: Vec<_> = summary.channels.values().collect();
    channels.sort_by_key(|c| c.id);
    for c in channels {
        if c.topic.starts_with(names::PROCESS_PREFIX) {
            let count = summary
                .stats
                .as_ref()
                .and_then(|s| s.channel_message_counts.get(&c.id))
                .copied()
                .unwrap_or(0);
            warnings.push(format!(
                "{}: {count} messages from an earlier scanmap run are not copied; this run writes the topic anew",
                c.topic
            ));
            continue;
        }
        let schema_id = match &c.schema {
            Some(s) if keep_ids => log.add_schema_with_id(s.id, &s.name, &s.encoding, &s.data)?,
            Some(s) => log.add_schema(&s.name, &s.encoding, &s.data),
            None => 0,
        };
        let (topic, encoding, metadata) = (&c.topic, &c.message_encoding, &c.metadata);
        let id = if keep_ids {
            log.add_raw_channel_with_id(c.id, topic, schema_id, encoding, metadata)?
        } else {
            log.add_raw_channel(topic, schema_id, encoding, metadata)?
        };
        ids.insert(c.id, id);
    }
    Ok(ids)
}
