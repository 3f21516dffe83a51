//! Reading a ROS 1 bag (format 2.0), as rosbag writes it: chunks of connection and message
//! records, uncompressed or bz2 or lz4, then an index of connections and chunk infos at the
//! end.
//!
//! Messages come out in log-time order, chunk by chunk: a chunk is taken when the earliest
//! message not yet given could be in it (its start time from the index has come), so memory
//! holds only the chunks that overlap in time, and the next one each reading thread holds
//! ready (`ahead.rs`). A bag without a sound index — a recording that stopped before rosbag
//! closed it — is scanned record by record first, as far as it is complete, and read the
//! same way from what the scan found.
//!
//! Connections become MCAP channels as `mcap convert` makes them: the id is the connection's,
//! the schema is the type with its `message_definition` (`ros1msg`), the metadata the other
//! fields of the connection header.

mod ahead;
mod connections;
mod records;

use connections::{Connection, chunk_info, summary_of};

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::{Error, Result};
use crate::mcap_io::{InputMessage, LogEvent};
use crate::ros1;
use ahead::InOrder;
use records::{Fault, Fields, Record, op, record_at};

/// The first line of a bag of format 2.0.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// Whether `head` (a file's first bytes) starts like a ROS 1 bag, of any version.
pub fn is_bag(head: &[u8]) -> bool {
    head.starts_with(b"#ROSBAG V")
}

/// A chunk as the index (or the scan) knows it.
#[derive(Debug, Clone)]
struct ChunkInfo {
    /// Offset of its record.
    at: usize,
    start: u64,
    end: u64,
    /// Messages by connection.
    counts: BTreeMap<u32, u64>,
    /// The file ends inside it: only its complete records are read.
    cut: bool,
}

/// A ROS 1 bag opened for reading.
pub struct Bag {
    path: PathBuf,
    bytes: memmap2::Mmap,
    summary: mcap::Summary,
    chunks: Vec<ChunkInfo>,
    /// What reading the bag found wrong, each naming its offset.
    warnings: Vec<String>,
    compressions: BTreeMap<String, (u64, u64, u64)>,
}

impl Bag {
    /// Opens the bag at `path` and reads its index (or scans it, if it has none).
    pub fn open(path: &Path) -> Result<Bag> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        // SAFETY: the map is read only; a bag changed while it is read is not supported, as
        // with any reader of a file being written.
        let bytes = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
        let fail = |message: String| Error::Log {
            path: path.into(),
            message,
        };
        if !bytes.starts_with(MAGIC) {
            let line: String = bytes
                .iter()
                .take(20)
                .take_while(|&&b| b != b'\n')
                .map(|&b| b as char)
                .collect();
            return Err(fail(format!(
                "the first line is {line:?}, not \"#ROSBAG V2.0\": only bags of format 2.0 \
                 (ROS 1 since 2010) are read"
            )));
        }
        let header = record_at(&bytes, MAGIC.len()).map_err(|fault| {
            fail(format!(
                "the bag header record at byte {}: {}",
                MAGIC.len(),
                describe(&fault)
            ))
        })?;
        let bag_header = header
            .fields
            .op()
            .and_then(|o| match o {
                op::BAG_HEADER => header.fields.u64("index_pos"),
                other => Err(format!(
                    "op {other:#04x} where the bag header (0x03) should be"
                )),
            })
            .map_err(|why| fail(format!("the bag header at byte {}: {why}", MAGIC.len())))?;
        let first_record = header.end;
        let mut bag = Bag {
            path: path.into(),
            bytes,
            summary: mcap::Summary::default(),
            chunks: Vec::new(),
            warnings: Vec::new(),
            compressions: BTreeMap::new(),
        };
        let index_pos = usize::try_from(bag_header).unwrap_or(usize::MAX);
        let connections = match bag.read_index(index_pos, first_record) {
            Ok(connections) => connections,
            Err(Unusable::Wrong(why)) => return Err(fail(why)),
            Err(Unusable::Missing(why)) => {
                bag.warnings.push(format!(
                    "{why}; reading its chunks one by one (the recording may have stopped \
                     before it was closed)"
                ));
                bag.chunks.clear();
                bag.scan(first_record)?
            }
        };
        bag.summary = summary_of(&connections, &bag.chunks, path)?;
        for chunk in &bag.chunks {
            let Ok(record) = record_at(&bag.bytes, chunk.at) else {
                continue;
            };
            let compression = record.fields.text("compression").unwrap_or("?");
            let size = record.fields.u32("size").unwrap_or(0);
            let entry = bag.compressions.entry(compression.to_string()).or_default();
            *entry = (
                entry.0 + 1,
                entry.1 + record.data.len() as u64,
                entry.2 + u64::from(size),
            );
        }
        Ok(bag)
    }

    /// The bag's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Its connections as channels, with their message counts and time range.
    pub fn summary(&self) -> &mcap::Summary {
        &self.summary
    }

    /// What reading it found wrong: a missing index, damaged or cut chunks.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Chunks by compression: (chunks, bytes stored, bytes uncompressed).
    pub fn compressions(&self) -> &BTreeMap<String, (u64, u64, u64)> {
        &self.compressions
    }

    /// Reads the index at `index_pos`: the connections, and the chunk infos into
    /// `self.chunks`. An error says why it cannot be used.
    fn read_index(
        &mut self,
        index_pos: usize,
        first_record: usize,
    ) -> std::result::Result<BTreeMap<u32, Connection>, Unusable> {
        if index_pos == 0 {
            return Err(Unusable::Missing(
                "the bag has no index (its header's index_pos is 0)".into(),
            ));
        }
        if index_pos < first_record || index_pos >= self.bytes.len() {
            return Err(Unusable::Missing(format!(
                "its index position {index_pos} is outside the file ({} bytes)",
                self.bytes.len()
            )));
        }
        let mut connections = BTreeMap::new();
        let mut at = index_pos;
        while at < self.bytes.len() {
            let record = record_at(&self.bytes, at).map_err(|f| {
                Unusable::Missing(format!("the index record at byte {at}: {}", describe(&f)))
            })?;
            let bad =
                |why: String| Unusable::Missing(format!("the index record at byte {at}: {why}"));
            match record.fields.op().map_err(bad)? {
                op::CONNECTION => {
                    let c = Connection::parse(&record).map_err(bad)?;
                    connections.insert(c.id, c);
                }
                op::CHUNK_INFO => {
                    let info = chunk_info(&record).map_err(bad)?;
                    if info.at >= index_pos {
                        let past = format!("a chunk at byte {} past the index", info.at);
                        return Err(bad(past));
                    }
                    self.chunks.push(info);
                }
                other => return Err(bad(format!("op {other:#04x} in the index"))),
            }
            at = record.end;
        }
        for chunk in &self.chunks {
            for id in chunk.counts.keys() {
                if !connections.contains_key(id) {
                    return Err(Unusable::Wrong(format!(
                        "the chunk at byte {} has messages of connection {id}, which the \
                         index does not define",
                        chunk.at
                    )));
                }
            }
        }
        Ok(connections)
    }

    /// Scans the records from `at` on, as far as they are complete: every chunk's connections
    /// and messages, into `self.chunks`.
    fn scan(&mut self, mut at: usize) -> Result<BTreeMap<u32, Connection>> {
        let mut connections = BTreeMap::new();
        while at < self.bytes.len() {
            let record = match record_at(&self.bytes, at) {
                Ok(record) => record,
                Err(Fault::Cut) => {
                    let cut = self.scan_cut_chunk(at, &mut connections);
                    let kept = match &cut {
                        Some(info) => format!(
                            "the {} messages of its complete records are read",
                            info.counts.values().sum::<u64>()
                        ),
                        None => "what follows the last complete chunk is lost".into(),
                    };
                    self.warnings.push(format!(
                        "the file is cut at byte {}, in the record at byte {at}; {kept}",
                        self.bytes.len()
                    ));
                    self.chunks.extend(cut);
                    break;
                }
                Err(Fault::Bad(why)) => {
                    self.warnings.push(format!(
                        "the record at byte {at} is damaged ({why}); the scan stops there"
                    ));
                    break;
                }
            };
            let what = record.fields.op();
            match what {
                Ok(op::CHUNK) => match self.scan_chunk(&record, at, &mut connections) {
                    Ok(info) => self.chunks.push(info),
                    Err(why) => self.warnings.push(format!(
                        "the chunk at byte {at}: {why}; its messages are skipped"
                    )),
                },
                Ok(op::CONNECTION) => match Connection::parse(&record) {
                    Ok(c) => {
                        connections.entry(c.id).or_insert(c);
                    }
                    Err(why) => self
                        .warnings
                        .push(format!("the connection record at byte {at}: {why}")),
                },
                Ok(_) => {}
                Err(why) => self
                    .warnings
                    .push(format!("the record at byte {at}: {why}; skipped")),
            }
            at = record.end;
        }
        Ok(connections)
    }

    /// The complete records of an uncompressed chunk at `at` cut by the end of the file.
    fn scan_cut_chunk(
        &self,
        at: usize,
        connections: &mut BTreeMap<u32, Connection>,
    ) -> Option<ChunkInfo> {
        let (fields, data) = records::cut_record_at(&self.bytes, at)?;
        let uncompressed = fields.op() == Ok(op::CHUNK) && fields.text("compression") == Ok("none");
        if !uncompressed {
            return None;
        }
        let info = scan_records(data, at, true, connections).ok()?;
        (!info.counts.is_empty()).then_some(info)
    }

    /// A chunk met by the scan: its connections go into `connections`.
    fn scan_chunk(
        &self,
        record: &Record<'_>,
        at: usize,
        connections: &mut BTreeMap<u32, Connection>,
    ) -> std::result::Result<ChunkInfo, String> {
        let records = chunk_records(record)?;
        scan_records(&records, at, false, connections)
    }

    /// Calls `visit` with every message in log-time order (ties in file order), and with each
    /// damaged chunk; only the chunks holding messages of `topics`, if given. `readers`
    /// threads read and decompress the next chunks meanwhile, taking turns (none: each chunk
    /// is read on this thread when it is due).
    pub fn for_each(
        &self,
        topics: Option<&[&str]>,
        readers: usize,
        mut visit: impl FnMut(LogEvent<'_>) -> Result<()>,
    ) -> Result<()> {
        let wanted: Option<Vec<u32>> = topics.map(|topics| {
            self.summary
                .channels
                .values()
                .filter(|c| topics.contains(&c.topic.as_str()))
                .map(|c| u32::from(c.id))
                .collect()
        });
        let mut order: Vec<&ChunkInfo> = self
            .chunks
            .iter()
            .filter(|c| {
                wanted
                    .as_ref()
                    .is_none_or(|w| c.counts.keys().any(|id| w.contains(id)))
            })
            .collect();
        order.sort_by_key(|c| (c.start, c.at));
        let load = |k: usize| self.load(order[k]);
        std::thread::scope(|scope| {
            let ahead = InOrder::start(scope, order.len(), readers, &load);
            self.merge(&order, ahead, &mut visit)
        })
    }

    /// Gives the messages of the chunks in `order` (by start time), loaded by `ahead` in that
    /// order, merged by log time: a chunk is loaded when its start time has come.
    fn merge(
        &self,
        order: &[&ChunkInfo],
        mut ahead: InOrder<'_, std::result::Result<Loaded, String>>,
        visit: &mut impl FnMut(LogEvent<'_>) -> Result<()>,
    ) -> Result<()> {
        let mut next_chunk = order.iter().peekable();
        let mut loaded: HashMap<usize, Loaded> = HashMap::new();
        // The next message of each loaded chunk: (log time, chunk order, chunk).
        let mut heads: BinaryHeap<Reverse<(u64, usize, usize)>> = BinaryHeap::new();
        let mut sequences: HashMap<u16, u32> = HashMap::new();
        let mut serial = 0;
        loop {
            while let Some(chunk) = next_chunk.peek() {
                let due = heads
                    .peek()
                    .is_none_or(|Reverse((t, _, _))| chunk.start <= *t);
                if !due {
                    break;
                }
                let chunk = next_chunk.next().expect("peeked");
                match ahead.next().expect("a chunk for each in the order") {
                    Ok(l) if !l.messages.is_empty() => {
                        heads.push(Reverse((l.messages[0].time, serial, chunk.at)));
                        loaded.insert(chunk.at, l);
                        serial += 1;
                    }
                    Ok(_) => {}
                    Err(why) => visit(LogEvent::Damaged(format!(
                        "chunk at byte offset {}: {why}; its {} messages are skipped",
                        chunk.at,
                        chunk.counts.values().sum::<u64>()
                    )))?,
                }
            }
            let Some(Reverse((_, order, at))) = heads.pop() else {
                return Ok(());
            };
            let chunk = loaded.get_mut(&at).expect("a loaded chunk");
            let m = chunk.messages[chunk.next];
            chunk.next += 1;
            let done = chunk.next == chunk.messages.len();
            if !done {
                heads.push(Reverse((chunk.messages[chunk.next].time, order, at)));
            }
            let chunk = &loaded[&at];
            if let Some(channel) = self.summary.channels.get(&m.channel) {
                let sequence = sequences.entry(m.channel).or_insert(0);
                *sequence += 1;
                visit(LogEvent::Message(InputMessage {
                    channel,
                    sequence: *sequence,
                    log_time: m.time,
                    publish_time: m.time,
                    data: &chunk.records[m.data.0..m.data.1],
                }))?;
            }
            if done {
                loaded.remove(&at);
            }
        }
    }

    /// The messages of `chunk`, decompressed, in log-time order.
    fn load(&self, chunk: &ChunkInfo) -> std::result::Result<Loaded, String> {
        let records = if chunk.cut {
            let (_, data) = records::cut_record_at(&self.bytes, chunk.at).ok_or("cut")?;
            data.to_vec()
        } else {
            let record = record_at(&self.bytes, chunk.at).map_err(|f| describe(&f))?;
            if record.fields.op()? != op::CHUNK {
                return Err("the index points at a record that is not a chunk".into());
            }
            chunk_records(&record)?
        };
        let mut messages = Vec::new();
        let mut at = 0;
        while at < records.len() {
            let r = match record_at(&records, at) {
                Ok(r) => r,
                Err(Fault::Cut) if chunk.cut => break,
                Err(f) => return Err(format!("its record at byte {at}: {}", describe(&f))),
            };
            if r.fields.op()? == op::MESSAGE_DATA {
                let conn = r.fields.u32("conn")?;
                let channel = u16::try_from(conn).map_err(|_| format!("connection {conn}"))?;
                let start = r.end - r.data.len();
                messages.push(Message {
                    time: r.fields.time("time")?,
                    channel,
                    data: (start, r.end),
                });
            }
            at = r.end;
        }
        messages.sort_by_key(|m| m.time);
        Ok(Loaded {
            records,
            messages,
            next: 0,
        })
    }
}

/// Why the index is not read.
enum Unusable {
    /// There is none, or it is cut or damaged: the bag is scanned instead.
    Missing(String),
    /// It contradicts itself: the bag is not read.
    Wrong(String),
}

/// Scans a chunk's `records` (of the chunk at `at`; `cut` if the file ends inside it, whose
/// last record may be incomplete): its connections go into `connections`.
fn scan_records(
    records: &[u8],
    at: usize,
    cut: bool,
    connections: &mut BTreeMap<u32, Connection>,
) -> std::result::Result<ChunkInfo, String> {
    let mut info = ChunkInfo {
        at,
        start: u64::MAX,
        end: 0,
        counts: BTreeMap::new(),
        cut,
    };
    let mut inner = 0;
    while inner < records.len() {
        let r = match record_at(records, inner) {
            Ok(r) => r,
            Err(Fault::Cut) if cut => break,
            Err(f) => return Err(format!("its record at byte {inner}: {}", describe(&f))),
        };
        match r.fields.op()? {
            op::CONNECTION => {
                let c = Connection::parse(&r)?;
                connections.entry(c.id).or_insert(c);
            }
            op::MESSAGE_DATA => {
                let conn = r.fields.u32("conn")?;
                if !connections.contains_key(&conn) {
                    return Err(format!(
                        "a message of connection {conn}, which no connection record \
                         before it defines"
                    ));
                }
                let time = r.fields.time("time")?;
                info.start = info.start.min(time);
                info.end = info.end.max(time);
                *info.counts.entry(conn).or_insert(0) += 1;
            }
            _ => {}
        }
        inner = r.end;
    }
    Ok(info)
}

/// A chunk in memory.
struct Loaded {
    records: Vec<u8>,
    messages: Vec<Message>,
    next: usize,
}

#[derive(Debug, Clone, Copy)]
struct Message {
    time: u64,
    channel: u16,
    /// Its bytes in the chunk's records.
    data: (usize, usize),
}

/// A chunk record's records, decompressed.
fn chunk_records(record: &Record<'_>) -> std::result::Result<Vec<u8>, String> {
    let compression = record.fields.text("compression")?;
    let size = record.fields.u32("size")? as usize;
    records::decompress(compression, record.data, size)
}

fn describe(fault: &Fault) -> String {
    match fault {
        Fault::Cut => "it runs past the end of the file (the file is cut short)".into(),
        Fault::Bad(why) => why.clone(),
    }
}
