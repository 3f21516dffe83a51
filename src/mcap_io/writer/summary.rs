//! The summary section: schemas, channels, statistics and chunk indexes, each group with its
//! summary offset, then the footer and the closing magic.

use mcap::records::{self, op};

use super::LogWriter;
use super::records_bytes::{body, push_record};

/// The summary section of `w`'s log, starting at byte `summary_start` of the file.
pub(super) fn section(w: &LogWriter, summary_start: u64) -> Vec<u8> {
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
    if !w.schemas.is_empty() {
        group(
            &mut summary,
            op::SCHEMA,
            w.schemas.values().cloned().collect(),
        );
    }
    if !w.channels.is_empty() {
        let channels = w
            .channels
            .values()
            .map(|c| record(op::CHANNEL, body(c)))
            .collect();
        group(&mut summary, op::CHANNEL, channels);
    }
    let (start, end) = w.bounds.unwrap_or((0, 0));
    let statistics = records::Statistics {
        message_count: w.message_counts.values().sum(),
        schema_count: w.schemas.len() as u16,
        channel_count: w.channels.len() as u32,
        attachment_count: 0,
        metadata_count: 0,
        chunk_count: w.chunk_indexes.len() as u32,
        message_start_time: start,
        message_end_time: end,
        channel_message_counts: w.message_counts.clone(),
    };
    group(
        &mut summary,
        op::STATISTICS,
        vec![record(op::STATISTICS, body(&statistics))],
    );
    if !w.chunk_indexes.is_empty() {
        let indexes = w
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
    summary
}
