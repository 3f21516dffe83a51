//! Reading a ROS 2 bag: a folder with `metadata.yaml` and its storage files, `.db3`
//! (rosbag2's sqlite3 storage, the default before Iron) or `.mcap`, possibly split over
//! several files; or one `.db3` file on its own.
//!
//! The files' topics become one set of MCAP channels, by topic and type, and their messages
//! one stream in log-time order (the files of a split bag are merged by timestamp). A topic's
//! schema is the definition the bag stores (Iron on), else the one scanmap ships for its
//! type, else empty, with a warning.

mod db3;
pub mod metadata;

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::{Error, Result};
use crate::mcap_io::{InputMessage, LogEvent, LogReader};
use crate::ros2;
use db3::Db3;
use metadata::Metadata;

/// The magic of an SQLite 3 file.
pub const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

/// Where a ROS 2 bag's files are.
#[derive(Debug, Clone)]
pub struct Located {
    /// The folder, or the `.db3` file given on its own.
    pub path: PathBuf,
    /// Its `metadata.yaml`, if it has one.
    pub metadata: Option<Metadata>,
    /// `sqlite3` or `mcap`.
    pub storage: String,
    /// The storage files in recording order.
    pub files: Vec<PathBuf>,
}

/// Whether `path` looks like a ROS 2 bag: a folder with `metadata.yaml`, that file itself, or
/// a file starting as SQLite 3 does (`head` is its first bytes).
pub fn is_ros2_bag(path: &Path, head: &[u8]) -> bool {
    path.join("metadata.yaml").is_file()
        || (path.file_name().is_some_and(|n| n == "metadata.yaml") && path.is_file())
        || head.starts_with(SQLITE_MAGIC)
}

/// Finds the bag's files: those `metadata.yaml` lists, or the `.db3` given.
pub fn locate(path: &Path) -> Result<Located> {
    let fail = |message: String| Error::Log {
        path: path.into(),
        message,
    };
    let (dir, yaml) = if path.is_dir() {
        (path.to_path_buf(), path.join("metadata.yaml"))
    } else if path.file_name().is_some_and(|n| n == "metadata.yaml") {
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        (dir, path.to_path_buf())
    } else {
        return Ok(Located {
            path: path.into(),
            metadata: None,
            storage: "sqlite3".into(),
            files: vec![path.into()],
        });
    };
    let metadata = Metadata::read(&yaml)?;
    let storage = metadata.storage_identifier.clone();
    if storage != "sqlite3" && storage != "mcap" {
        return Err(fail(format!(
            "storage {storage:?}: scanmap reads the sqlite3 and mcap storages of rosbag2"
        )));
    }
    if metadata.relative_file_paths.is_empty() {
        return Err(fail("metadata.yaml lists no relative_file_paths".into()));
    }
    let files = metadata
        .relative_file_paths
        .iter()
        .map(|f| {
            // Older rosbag2 wrote the paths with the bag's folder in front.
            let direct = dir.join(f);
            let name = Path::new(f).file_name().map(|n| dir.join(n));
            match name {
                Some(n) if !direct.is_file() && n.is_file() => n,
                _ => direct,
            }
        })
        .collect::<Vec<_>>();
    for file in &files {
        if !file.is_file() {
            return Err(fail(format!(
                "metadata.yaml lists {}, which is not there",
                file.display()
            )));
        }
    }
    Ok(Located {
        path: dir,
        metadata: Some(metadata),
        storage,
        files,
    })
}

/// The storage files of a bag, open, each with its map from its own topic or channel ids to
/// the bag's channels.
enum Storage {
    Sqlite(Vec<(Db3, HashMap<i64, u16>)>),
    Mcap(Vec<(LogReader, HashMap<u16, u16>)>),
}

/// A ROS 2 bag opened for reading.
pub struct Ros2Bag {
    path: PathBuf,
    storage: Storage,
    summary: mcap::Summary,
    warnings: Vec<String>,
    /// Each message is zstd-compressed (compression_mode MESSAGE).
    compressed: bool,
}

/// A channel of the bag, before it has an id.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct ChannelKey {
    topic: String,
    type_name: String,
    encoding: String,
}

impl Ros2Bag {
    /// Opens the bag's files (see [`locate`]).
    pub fn open(located: Located, strict: bool) -> Result<Ros2Bag> {
        let mut warnings = Vec::new();
        let compressed = located
            .metadata
            .as_ref()
            .is_some_and(Metadata::messages_compressed);
        let (storage, summary) = if located.storage == "mcap" {
            let readers = located
                .files
                .iter()
                .map(|f| LogReader::open_or_recover(f, strict))
                .collect::<Result<Vec<_>>>()?;
            for r in &readers {
                let file = r.path().display();
                let found = r.recovered().map_or(&[][..], |rec| &rec.warnings[..]);
                warnings.extend(found.iter().map(|w| format!("{file}: {w}")));
            }
            mcap_channels(readers)
        } else {
            let files = located
                .files
                .iter()
                .map(|f| Db3::open(f))
                .collect::<Result<Vec<_>>>()?;
            sqlite_channels(files, &mut warnings)?
        };
        Ok(Ros2Bag {
            path: located.path,
            storage,
            summary,
            warnings,
            compressed,
        })
    }

    /// The bag's folder (or its one `.db3` file).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Its topics as channels, with their message counts and time range.
    pub fn summary(&self) -> &mcap::Summary {
        &self.summary
    }

    /// What reading it found wrong so far.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The storage files, in recording order.
    pub fn files(&self) -> Vec<&Path> {
        match &self.storage {
            Storage::Sqlite(files) => files.iter().map(|(f, _)| f.path.as_path()).collect(),
            Storage::Mcap(files) => files.iter().map(|(r, _)| r.path()).collect(),
        }
    }

    /// Calls `visit` with every message in log-time order; only `topics`', if given.
    pub fn for_each(
        &self,
        topics: Option<&[&str]>,
        mut visit: impl FnMut(LogEvent<'_>) -> Result<()>,
    ) -> Result<()> {
        match &self.storage {
            Storage::Mcap(files) => {
                for (reader, ids) in files {
                    reader.for_each_read_ahead_of(topics, 1, |event| match event {
                        LogEvent::Message(m) => {
                            let Some(channel) = ids
                                .get(&m.channel.id)
                                .and_then(|id| self.summary.channels.get(id))
                            else {
                                return Ok(());
                            };
                            visit(LogEvent::Message(InputMessage { channel, ..m }))
                        }
                        LogEvent::Damaged(why) => visit(LogEvent::Damaged(why)),
                        LogEvent::Chunk(_) => Ok(()),
                    })?;
                }
                Ok(())
            }
            Storage::Sqlite(files) => self.for_each_sqlite(files, topics, visit),
        }
    }

    fn for_each_sqlite(
        &self,
        files: &[(Db3, HashMap<i64, u16>)],
        topics: Option<&[&str]>,
        mut visit: impl FnMut(LogEvent<'_>) -> Result<()>,
    ) -> Result<()> {
        let mut statements = Vec::with_capacity(files.len());
        for (file, ids) in files {
            let wanted: Option<Vec<i64>> = topics.map(|topics| {
                ids.iter()
                    .filter(|(_, c)| {
                        self.summary
                            .channels
                            .get(c)
                            .is_some_and(|c| topics.contains(&c.topic.as_str()))
                    })
                    .map(|(&t, _)| t)
                    .collect()
            });
            let query = db3::messages_query(wanted.as_deref());
            statements.push(file.connection.prepare(&query).map_err(|e| file.error(e))?);
        }
        let mut rows = Vec::with_capacity(files.len());
        for (statement, (file, _)) in statements.iter_mut().zip(files) {
            rows.push(statement.query([]).map_err(|e| file.error(e))?);
        }
        // Each file's next message, copied out of its row.
        let mut heads: Vec<Option<Head>> = Vec::with_capacity(files.len());
        for (k, r) in rows.iter_mut().enumerate() {
            heads.push(self.next_head(r, &files[k], Vec::new())?);
        }
        let mut sequences: HashMap<u16, u32> = HashMap::new();
        loop {
            let next = heads
                .iter()
                .enumerate()
                .filter_map(|(k, h)| h.as_ref().map(|h| (h.time, k)))
                .min();
            let Some((_, k)) = next else {
                return Ok(());
            };
            let head = heads[k].take().expect("a head");
            if let Some(channel) = self.summary.channels.get(&head.channel) {
                let sequence = sequences.entry(head.channel).or_insert(0);
                *sequence += 1;
                visit(LogEvent::Message(InputMessage {
                    channel,
                    sequence: *sequence,
                    log_time: head.time,
                    publish_time: head.time,
                    data: &head.data,
                }))?;
            }
            heads[k] = self.next_head(&mut rows[k], &files[k], head.data)?;
        }
    }

    /// The next message of a file's rows, into `data` (reused).
    fn next_head(
        &self,
        rows: &mut rusqlite::Rows<'_>,
        (file, ids): &(Db3, HashMap<i64, u16>),
        mut data: Vec<u8>,
    ) -> Result<Option<Head>> {
        loop {
            let Some(row) = rows.next().map_err(|e| file.error(e))? else {
                return Ok(None);
            };
            let read = |row: &rusqlite::Row<'_>| -> rusqlite::Result<(i64, i64)> {
                Ok((row.get(0)?, row.get(1)?))
            };
            let (topic, time) = read(row).map_err(|e| file.error(e))?;
            let blob = row
                .get_ref(2)
                .and_then(|v| v.as_blob().map_err(Into::into))
                .map_err(|e| file.error(e))?;
            let Some(&channel) = ids.get(&topic) else {
                continue;
            };
            let time = u64::try_from(time).map_err(|_| Error::Log {
                path: file.path.clone(),
                message: format!("a message of topic id {topic} at negative time {time}"),
            })?;
            data.clear();
            if self.compressed {
                use std::io::Read;
                zstd::stream::read::Decoder::new(blob)
                    .and_then(|mut d| d.read_to_end(&mut data))
                    .map_err(|e| Error::Log {
                        path: file.path.clone(),
                        message: format!("a zstd message at {time} ns does not decompress: {e}"),
                    })?;
            } else {
                data.extend_from_slice(blob);
            }
            return Ok(Some(Head {
                time,
                channel,
                data,
            }));
        }
    }
}

/// A file's next message.
struct Head {
    time: u64,
    channel: u16,
    data: Vec<u8>,
}

/// Adds a channel for `key` with schema text `schema` (encoding `schema_encoding`); returns
/// its id.
fn add_channel(
    summary: &mut mcap::Summary,
    key: &ChannelKey,
    schema_encoding: &str,
    schema: &[u8],
    metadata: BTreeMap<String, String>,
) -> u16 {
    let id = summary.channels.len() as u16 + 1;
    let existing = summary
        .schemas
        .values()
        .find(|s| s.name == key.type_name && s.encoding == schema_encoding && *s.data == *schema)
        .cloned();
    let schema = existing.unwrap_or_else(|| {
        let schema_id = summary.schemas.len() as u16 + 1;
        let schema = Arc::new(mcap::Schema {
            id: schema_id,
            name: key.type_name.clone(),
            encoding: schema_encoding.into(),
            data: schema.to_vec().into(),
        });
        summary.schemas.insert(schema_id, schema.clone());
        schema
    });
    summary.channels.insert(
        id,
        Arc::new(mcap::Channel {
            id,
            topic: key.topic.clone(),
            schema: Some(schema),
            message_encoding: key.encoding.clone(),
            metadata,
        }),
    );
    id
}

/// Counts `n` messages from `start` to `end` on channel `id`.
fn count(summary: &mut mcap::Summary, id: u16, n: u64, start: u64, end: u64) {
    let stats = summary.stats.get_or_insert_with(Default::default);
    if n == 0 {
        return;
    }
    if stats.message_count == 0 || start < stats.message_start_time {
        stats.message_start_time = start;
    }
    stats.message_end_time = stats.message_end_time.max(end);
    stats.message_count += n;
    *stats.channel_message_counts.entry(id).or_insert(0) += n;
}

fn sqlite_channels(
    files: Vec<Db3>,
    warnings: &mut Vec<String>,
) -> Result<(Storage, mcap::Summary)> {
    let mut keys = BTreeSet::new();
    for file in &files {
        for t in &file.topics {
            keys.insert(ChannelKey {
                topic: t.name.clone(),
                type_name: t.type_name.clone(),
                encoding: t.serialization_format.clone(),
            });
        }
    }
    let mut summary = mcap::Summary {
        stats: Some(Default::default()),
        ..Default::default()
    };
    let mut ids = BTreeMap::new();
    for key in keys {
        let stored = files
            .iter()
            .find_map(|f| f.definitions.get(&key.type_name).cloned());
        let (encoding, text) = match stored {
            Some(d) => (d.encoding, d.text),
            None => match ros2::schema::full_definition(&key.type_name) {
                Some(text) => (ros2::SCHEMA_ENCODING.to_string(), text),
                None => {
                    warnings.push(format!(
                        "{}: the bag stores no definition of {}, nor does scanmap know it: its \
                         channel has an empty schema",
                        key.topic, key.type_name
                    ));
                    (ros2::SCHEMA_ENCODING.to_string(), String::new())
                }
            },
        };
        // As rosbag2's MCAP storage keeps it, for `ros2 bag play` to offer it again.
        let qos = files.iter().flat_map(|f| &f.topics).find(|t| {
            (t.name == key.topic && t.type_name == key.type_name)
                && !t.offered_qos_profiles.is_empty()
        });
        let metadata = qos
            .map(|t| {
                (
                    "offered_qos_profiles".into(),
                    t.offered_qos_profiles.clone(),
                )
            })
            .into_iter()
            .collect();
        let id = add_channel(&mut summary, &key, &encoding, text.as_bytes(), metadata);
        ids.insert(key, id);
    }
    let mut storage = Vec::with_capacity(files.len());
    for file in files {
        let map: HashMap<i64, u16> = file
            .topics
            .iter()
            .map(|t| {
                let key = ChannelKey {
                    topic: t.name.clone(),
                    type_name: t.type_name.clone(),
                    encoding: t.serialization_format.clone(),
                };
                (t.id, ids[&key])
            })
            .collect();
        for (topic, n, start, end) in file.counts()? {
            if let Some(&id) = map.get(&topic) {
                let (start, end) = (start.max(0) as u64, end.max(0) as u64);
                count(&mut summary, id, n, start, end);
            }
        }
        storage.push((file, map));
    }
    finish_stats(&mut summary);
    Ok((Storage::Sqlite(storage), summary))
}

fn mcap_channels(readers: Vec<LogReader>) -> (Storage, mcap::Summary) {
    let mut summary = mcap::Summary {
        stats: Some(Default::default()),
        ..Default::default()
    };
    let mut ids: BTreeMap<(ChannelKey, Vec<u8>), u16> = BTreeMap::new();
    let mut storage = Vec::with_capacity(readers.len());
    for reader in readers {
        let mut map = HashMap::new();
        let mut channels: Vec<_> = reader.summary().channels.values().cloned().collect();
        channels.sort_by_key(|c| c.id);
        for c in channels {
            let (type_name, schema_encoding, data) = c.schema.as_ref().map_or_else(
                || (String::new(), String::new(), Vec::new()),
                |s| (s.name.clone(), s.encoding.clone(), s.data.to_vec()),
            );
            let key = ChannelKey {
                topic: c.topic.clone(),
                type_name,
                encoding: c.message_encoding.clone(),
            };
            let id = *ids.entry((key.clone(), data.clone())).or_insert_with(|| {
                let metadata = c.metadata.clone();
                add_channel(&mut summary, &key, &schema_encoding, &data, metadata)
            });
            map.insert(c.id, id);
            if let Some(stats) = &reader.summary().stats {
                let n = stats
                    .channel_message_counts
                    .get(&c.id)
                    .copied()
                    .unwrap_or(0);
                let (start, end) = (stats.message_start_time, stats.message_end_time);
                count(&mut summary, id, n, start, end);
            }
        }
        storage.push((reader, map));
    }
    finish_stats(&mut summary);
    (Storage::Mcap(storage), summary)
}

fn finish_stats(summary: &mut mcap::Summary) {
    let (schemas, channels) = (summary.schemas.len(), summary.channels.len());
    let stats = summary.stats.get_or_insert_with(Default::default);
    stats.schema_count = schemas as u16;
    stats.channel_count = channels as u32;
}
