//! One file of a ROS 2 bag in rosbag2's sqlite3 storage: tables `topics` (id, name, type,
//! serialization_format, offered_qos_profiles, …), `messages` (id, topic_id, timestamp, data) and, since Iron,
//! `message_definitions`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rusqlite::{Connection, OpenFlags};

use crate::error::{Error, Result};

/// A topic of one file.
#[derive(Debug, Clone)]
pub struct Topic {
    pub id: i64,
    pub name: String,
    pub type_name: String,
    pub serialization_format: String,
    /// The QoS profiles its publishers offered, as rosbag2 writes them (YAML), or empty.
    pub offered_qos_profiles: String,
}

/// A message definition the file stores: its encoding (`ros2msg`, `ros2idl`) and text.
#[derive(Debug, Clone)]
pub struct Definition {
    pub encoding: String,
    pub text: String,
}

/// A `.db3` file, open read-only.
pub struct Db3 {
    pub path: PathBuf,
    pub connection: Connection,
    pub topics: Vec<Topic>,
    /// By type name.
    pub definitions: HashMap<String, Definition>,
}

/// The query that reads messages in log-time order, each topic's id, time and data; only
/// `topics`' if given.
pub fn messages_query(topics: Option<&[i64]>) -> String {
    let only = topics.map_or(String::new(), |ids| {
        let ids: Vec<String> = ids.iter().map(i64::to_string).collect();
        format!(" WHERE topic_id IN ({})", ids.join(","))
    });
    format!("SELECT topic_id, timestamp, data FROM messages{only} ORDER BY timestamp, id")
}

impl Db3 {
    /// Opens the file at `path` and reads its topics and definitions.
    pub fn open(path: &Path) -> Result<Db3> {
        let fail = |message: String| Error::Log {
            path: path.into(),
            message,
        };
        let sql = |e: rusqlite::Error| fail(format!("sqlite: {e}"));
        if !path.is_file() {
            return Err(Error::io(path, std::io::ErrorKind::NotFound.into()));
        }
        let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX;
        let connection = Connection::open_with_flags(path, flags).map_err(sql)?;
        let tables: Vec<String> = connection
            .prepare("SELECT name FROM sqlite_master WHERE type = 'table'")
            .and_then(|mut s| s.query_map([], |r| r.get(0))?.collect())
            .map_err(|e| fail(format!("not an sqlite3 database a ROS 2 bag has: {e}")))?;
        for needed in ["topics", "messages"] {
            if !tables.iter().any(|t| t == needed) {
                return Err(fail(format!(
                    "no table {needed:?} (its tables: {}): not a rosbag2 sqlite3 file",
                    if tables.is_empty() {
                        "none".to_string()
                    } else {
                        tables.join(", ")
                    }
                )));
            }
        }
        let columns: Vec<String> = connection
            .prepare("SELECT name FROM pragma_table_info('topics')")
            .and_then(|mut s| s.query_map([], |r| r.get(0))?.collect())
            .map_err(|e| fail(format!("its topics table: {e}")))?;
        // Bags from before Foxy have no QoS column.
        let qos = if columns.iter().any(|c| c == "offered_qos_profiles") {
            "offered_qos_profiles"
        } else {
            "''"
        };
        let topics = connection
            .prepare(&format!(
                "SELECT id, name, type, serialization_format, {qos} FROM topics ORDER BY id"
            ))
            .and_then(|mut s| {
                s.query_map([], |r| {
                    Ok(Topic {
                        id: r.get(0)?,
                        name: r.get(1)?,
                        type_name: r.get(2)?,
                        serialization_format: r.get(3)?,
                        offered_qos_profiles: r.get::<_, Option<String>>(4)?.unwrap_or_default(),
                    })
                })?
                .collect::<rusqlite::Result<Vec<_>>>()
            })
            .map_err(|e| fail(format!("its topics table: {e}")))?;
        let mut definitions = HashMap::new();
        if tables.iter().any(|t| t == "message_definitions") {
            let rows = connection
                .prepare(
                    "SELECT topic_type, encoding, encoded_message_definition \
                     FROM message_definitions",
                )
                .and_then(|mut s| {
                    s.query_map([], |r| {
                        let name: String = r.get(0)?;
                        let definition = Definition {
                            encoding: r.get(1)?,
                            text: r.get(2)?,
                        };
                        Ok((name, definition))
                    })?
                    .collect::<rusqlite::Result<Vec<_>>>()
                })
                .map_err(|e| fail(format!("its message_definitions table: {e}")))?;
            definitions.extend(rows.into_iter().filter(|(_, d)| !d.text.is_empty()));
        }
        Ok(Db3 {
            path: path.into(),
            connection,
            topics,
            definitions,
        })
    }

    /// Per topic id: messages, first and last timestamp (ns).
    pub fn counts(&self) -> Result<Vec<(i64, u64, i64, i64)>> {
        self.connection
            .prepare(
                "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages \
                 GROUP BY topic_id",
            )
            .and_then(|mut s| {
                s.query_map([], |r| {
                    let n: i64 = r.get(1)?;
                    Ok((r.get(0)?, n.max(0) as u64, r.get(2)?, r.get(3)?))
                })?
                .collect()
            })
            .map_err(|e| self.error(e))
    }

    /// An sqlite error while reading this file.
    pub fn error(&self, e: rusqlite::Error) -> Error {
        Error::Log {
            path: self.path.clone(),
            message: format!("sqlite: {e}"),
        }
    }
}
