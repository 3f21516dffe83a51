//! A bag's connections (its topics and types) and the MCAP summary made of them and its
//! chunk index.

use super::*;

/// A connection: a topic with its type and definition.
#[derive(Debug, Clone)]
pub(super) struct Connection {
    pub(super) id: u32,
    pub(super) topic: String,
    pub(super) type_name: String,
    pub(super) definition: Vec<u8>,
    pub(super) metadata: BTreeMap<String, String>,
}

impl Connection {
    pub(super) fn parse(record: &Record<'_>) -> std::result::Result<Connection, String> {
        let id = record.fields.u32("conn")?;
        let header =
            Fields::parse(record.data).map_err(|why| format!("connection {id}'s header: {why}"))?;
        let topic = record.fields.text("topic")?.to_string();
        let type_name = header.text("type")?.to_string();
        let definition = header.bytes("message_definition")?.to_vec();
        let metadata = header
            .0
            .iter()
            .filter(|(name, _)| !matches!(**name, "type" | "message_definition"))
            .map(|(name, value)| {
                (
                    name.to_string(),
                    String::from_utf8_lossy(value).into_owned(),
                )
            })
            .collect();
        Ok(Connection {
            id,
            topic,
            type_name,
            definition,
            metadata,
        })
    }
}

pub(super) fn chunk_info(record: &Record<'_>) -> std::result::Result<ChunkInfo, String> {
    let f = &record.fields;
    if f.u32("ver")? != 1 {
        return Err(format!("chunk info version {}", f.u32("ver")?));
    }
    let count = f.u32("count")? as usize;
    if record.data.len() != count * 8 {
        return Err(format!(
            "{count} connections in {} bytes of chunk info",
            record.data.len()
        ));
    }
    let counts = record
        .data
        .chunks_exact(8)
        .map(|pair| {
            let conn = u32::from_le_bytes(pair[..4].try_into().expect("4 bytes"));
            let n = u32::from_le_bytes(pair[4..].try_into().expect("4 bytes"));
            (conn, u64::from(n))
        })
        .collect();
    Ok(ChunkInfo {
        at: usize::try_from(f.u64("chunk_pos")?).map_err(|_| "a chunk past memory")?,
        start: f.time("start_time")?,
        end: f.time("end_time")?,
        counts,
        cut: false,
    })
}

/// The connections as MCAP channels and schemas, with statistics from the chunks.
pub(super) fn summary_of(
    connections: &BTreeMap<u32, Connection>,
    chunks: &[ChunkInfo],
    path: &Path,
) -> Result<mcap::Summary> {
    let mut summary = mcap::Summary::default();
    let mut schema_ids: HashMap<(&str, &[u8]), u16> = HashMap::new();
    for c in connections.values() {
        let id = u16::try_from(c.id).map_err(|_| Error::Log {
            path: path.into(),
            message: format!(
                "connection {} ({}): scanmap reads up to 65535",
                c.id, c.topic
            ),
        })?;
        let next = schema_ids.len() as u16 + 1;
        let schema_id = *schema_ids
            .entry((c.type_name.as_str(), c.definition.as_slice()))
            .or_insert(next);
        let schema = summary
            .schemas
            .entry(schema_id)
            .or_insert_with(|| {
                Arc::new(mcap::Schema {
                    id: schema_id,
                    name: c.type_name.clone(),
                    encoding: ros1::SCHEMA_ENCODING.into(),
                    data: c.definition.clone().into(),
                })
            })
            .clone();
        summary.channels.insert(
            id,
            Arc::new(mcap::Channel {
                id,
                topic: c.topic.clone(),
                schema: Some(schema),
                message_encoding: ros1::MESSAGE_ENCODING.into(),
                metadata: c.metadata.clone(),
            }),
        );
    }
    let mut stats = mcap::records::Statistics {
        schema_count: summary.schemas.len() as u16,
        channel_count: summary.channels.len() as u32,
        chunk_count: chunks.len() as u32,
        message_start_time: chunks.iter().map(|c| c.start).min().unwrap_or(0),
        message_end_time: chunks.iter().map(|c| c.end).max().unwrap_or(0),
        ..Default::default()
    };
    for chunk in chunks {
        for (&conn, &n) in &chunk.counts {
            *stats.channel_message_counts.entry(conn as u16).or_insert(0) += n;
            stats.message_count += n;
        }
    }
    summary.stats = Some(stats);
    Ok(summary)
}
