//! Registering the log's schemas and channels, and copying chunks and messages that name
//! them.

use super::*;

impl LogWriter {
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
                Err(Error::IdTaken {
                    what: "schema",
                    id,
                    name: key.0,
                    by: Some("another schema".into()),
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
                // A log holds at most 65535 channels.
                return Err(Error::IdTaken {
                    what: "channel",
                    id: u16::MAX,
                    name: topic.into(),
                    by: None,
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
                Err(Error::IdTaken {
                    what: "channel",
                    id,
                    name: topic.into(),
                    by: Some(existing.topic.clone()),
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

    /// Registers a channel of message type `M` on `topic` (and `M`'s schema, once), in the
    /// log's profile.
    pub fn add_channel<M: RosMessage>(&mut self, topic: &str) -> Result<u16> {
        let profile = self.params.profile;
        let text = profile
            .schema(M::TYPE_NAME)
            .expect("scanmap ships the definition of every type it writes");
        let name = profile.type_name(M::TYPE_NAME);
        let schema_id = self.add_schema(&name, profile.schema_encoding(), text.as_bytes());
        let metadata = profile.channel_metadata(M::TYPE_NAME);
        self.add_raw_channel(topic, schema_id, profile.message_encoding(), &metadata)
    }
}
