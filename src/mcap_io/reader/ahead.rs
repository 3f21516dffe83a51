//! Chunks fetched for the reader: read and decompressed on this thread when asked for, or
//! ahead of it on threads of their own, taking turns.

use std::collections::HashMap;
use std::path::PathBuf;

use super::LogReader;
use crate::error::{Error, Result};
use crate::mcap_io::chunk::{self, Unpacker};

/// A chunk as fetched: its index in the summary, its bytes as stored (the record and its
/// message indexes), and its records decompressed, or what is wrong with them.
pub(super) struct Fetched {
    pub index: usize,
    pub raw: Vec<u8>,
    pub unpacked: Vec<u8>,
    pub records: std::result::Result<(), String>,
}

impl Default for Fetched {
    fn default() -> Self {
        Fetched {
            index: 0,
            raw: Vec::new(),
            unpacked: Vec::new(),
            records: Ok(()),
        }
    }
}

/// Where [`LogReader::for_each`] gets its chunks: read here when asked for, into buffers
/// kept from chunk to chunk, or from a thread reading ahead.
pub(super) enum Chunks {
    Here(Box<(Fetched, Unpacker)>),
    Ahead(ReadAhead),
}

impl Chunks {
    /// Chunk `k` of the summary.
    pub fn take(&mut self, reader: &LogReader, k: usize) -> Result<Fetched> {
        match self {
            Chunks::Here(here) => {
                let (f, unpacker) = &mut **here;
                let mut f = std::mem::take(f);
                reader.fetch(k, &mut f, unpacker)?;
                Ok(f)
            }
            Chunks::Ahead(ahead) => ahead.take(k),
        }
    }

    /// Hands a chunk's buffers back for the next one.
    pub fn recycle(&mut self, f: Fetched) {
        match self {
            Chunks::Here(here) => here.0 = f,
            Chunks::Ahead(ahead) => {
                let _ = ahead.recycle.send(f);
            }
        }
    }
}

/// The reading side of [`LogReader::read_ahead`].
pub(super) struct ReadAhead {
    fetched: std::sync::mpsc::Receiver<Result<Fetched>>,
    recycle: std::sync::mpsc::Sender<Fetched>,
    /// Chunks that arrived before they were asked for.
    early: HashMap<usize, Result<Fetched>>,
    path: PathBuf,
}

impl ReadAhead {
    /// The chunk with summary index `k`.
    fn take(&mut self, k: usize) -> Result<Fetched> {
        if let Some(f) = self.early.remove(&k) {
            return f;
        }
        loop {
            let Ok(f) = self.fetched.recv() else {
                return Err(Error::Log {
                    path: self.path.clone(),
                    message: format!("chunk {k} of the summary was asked for twice"),
                });
            };
            let f = f?;
            if f.index == k {
                return Ok(f);
            }
            self.early.insert(f.index, Ok(f));
        }
    }
}

impl LogReader {
    /// Reads chunk `k` of the summary into `f` and decompresses its records.
    pub(super) fn fetch(&self, k: usize, f: &mut Fetched, unpacker: &mut Unpacker) -> Result<()> {
        f.index = k;
        let chunk = self.read_chunk(&self.summary.chunk_indexes[k], &mut f.raw)?;
        f.records = chunk::chunk_records_into(
            chunk.record.get(9..).unwrap_or_default(),
            unpacker,
            &mut f.unpacked,
        );
        Ok(())
    }

    /// Starts reading and decompressing the chunks, in the order the indexed reader asks for
    /// them, on `readers` threads of `scope`, each holding the next chunk of its share ready.
    /// The first chunk is read on this thread meanwhile, which has nothing else to do until
    /// it has it: the threads start on the second.
    pub(super) fn read_ahead<'scope>(
        &'scope self,
        scope: &'scope std::thread::Scope<'scope, '_>,
        readers: usize,
        order: Vec<usize>,
    ) -> ReadAhead {
        let (sender, fetched) = std::sync::mpsc::sync_channel(0);
        let (recycle, recycled) = std::sync::mpsc::channel::<Fetched>();
        // Shared by the reading threads, which outlive this call.
        let (order, recycled) = (
            std::sync::Arc::new(order),
            std::sync::Arc::new(std::sync::Mutex::new(recycled)),
        );
        for first in 0..readers {
            let (sender, order, recycled) = (sender.clone(), order.clone(), recycled.clone());
            scope.spawn(move || {
                let mut unpacker = Unpacker::default();
                for &k in order.iter().skip(1 + first).step_by(readers) {
                    let spare = recycled.lock().ok().and_then(|r| r.try_recv().ok());
                    let mut f = spare.unwrap_or_default();
                    let done = self.fetch(k, &mut f, &mut unpacker).map(|()| f);
                    if sender.send(done).is_err() {
                        return; // the reader stopped
                    }
                }
            });
        }
        let mut early = HashMap::new();
        if let Some(&k) = order.first() {
            let mut f = Fetched::default();
            let done = self.fetch(k, &mut f, &mut Unpacker::default());
            early.insert(k, done.map(|()| f));
        }
        ReadAhead {
            fetched,
            recycle,
            early,
            path: self.path.clone(),
        }
    }
}
