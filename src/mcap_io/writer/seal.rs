//! A chunk being filled, and sealed: its records compressed (on the pool) with their CRCs.
//! Large message bodies handed over whole stay in buffers of their own in chunks stored
//! uncompressed ([`super::LogWriter::write_owned`]): they are hashed where they were made and
//! written from there, never copied.

use std::collections::BTreeMap;
use std::io::Write;

use mcap::records::{self, MessageIndexEntry};

use super::Compression;

/// A chunk being filled: its records uncompressed, and where each message starts. Large
/// message bodies handed over whole stay in their own buffers (`bodies`), each at its place
/// among the records, when the chunk is stored uncompressed: they are written from there
/// rather than copied in.
#[derive(Default)]
pub(super) struct OpenChunk {
    pub records: Vec<u8>,
    pub bodies: Vec<Body>,
    pub indexes: BTreeMap<u16, Vec<MessageIndexEntry>>,
    pub bounds: Option<(u64, u64)>,
}

/// A message body kept in its own buffer: it goes after the first `at` bytes of its chunk's
/// `records`, and its CRC was worked out where it was made.
pub(super) struct Body {
    pub at: usize,
    pub data: Vec<u8>,
    pub crc: crc32fast::Hasher,
}

impl OpenChunk {
    /// The chunk's length, bodies included.
    pub fn len(&self) -> usize {
        self.records.len() + bodies_len(&self.bodies)
    }
}

/// The bytes of `bodies`.
pub(super) fn bodies_len(bodies: &[Body]) -> usize {
    bodies.iter().map(|body| body.data.len()).sum()
}

/// `records` with `bodies` in their places, in order.
pub(super) fn pieces<'a>(records: &'a [u8], bodies: &'a [Body]) -> Vec<Piece<'a>> {
    let mut out = Vec::with_capacity(2 * bodies.len() + 1);
    let mut from = 0;
    for body in bodies {
        out.push(Piece::Inline(&records[from..body.at]));
        out.push(Piece::Body(body));
        from = body.at;
    }
    out.push(Piece::Inline(&records[from..]));
    out
}

/// A stretch of a chunk: of its records buffer, or a body of its own.
pub(super) enum Piece<'a> {
    Inline(&'a [u8]),
    Body(&'a Body),
}

/// A chunk compressed, ready to write; `spare` is its emptied records buffer, for reuse.
pub(super) struct SealedChunk {
    pub header: records::ChunkHeader,
    /// The chunk's data, or with `bodies` (uncompressed only) its records between them.
    pub data: Vec<u8>,
    pub bodies: Vec<Body>,
    /// The CRC of `data`, for the data section's: computed with the chunk, off the thread
    /// that writes.
    pub data_crc: crc32fast::Hasher,
    pub indexes: BTreeMap<u16, Vec<MessageIndexEntry>>,
    pub spare: Vec<u8>,
}

thread_local! {
    /// Each compression thread's zstd context and its level: its tables are allocated once,
    /// not per chunk.
    static ZSTD: std::cell::RefCell<Option<(i32, zstd::bulk::Compressor<'static>)>> =
        const { std::cell::RefCell::new(None) };
}

/// A zstd compressor at `level`, tuned for point clouds at levels 2 and 3: floats repeat in
/// matches of 4 or 5 bytes (sign and exponent bytes, equal neighbours), and zstd's fast
/// strategy looking for matches of 5 bytes or more finds them as well as the default for these
/// levels, in less time (docs/mcap.md). Level 1 stays zstd's, the fastest (`process`'s
/// default, for topics it can make again). The output is plain zstd.
pub(crate) fn zstd_compressor(level: i32) -> std::io::Result<zstd::bulk::Compressor<'static>> {
    let mut compressor = zstd::bulk::Compressor::new(level)?;
    for parameter in zstd_compressor_params(level) {
        compressor.set_parameter(parameter)?;
    }
    Ok(compressor)
}

/// The parameters [`zstd_compressor`] sets beyond the level.
pub(super) fn zstd_compressor_params(level: i32) -> Vec<zstd::zstd_safe::CParameter> {
    use zstd::zstd_safe::{CParameter, Strategy};
    if (2..=3).contains(&level) {
        vec![
            CParameter::Strategy(Strategy::ZSTD_fast),
            CParameter::MinMatch(5),
        ]
    } else {
        Vec::new()
    }
}

/// Compresses `records` into `out` (emptied first).
pub(super) fn compress(
    records: &[u8],
    compression: Compression,
    level: u32,
    mut out: Vec<u8>,
) -> std::io::Result<Vec<u8>> {
    out.clear();
    match compression {
        Compression::Zstd => {
            out.reserve_exact(zstd::zstd_safe::compress_bound(records.len()));
            ZSTD.with_borrow_mut(|context| {
                let level = level as i32;
                if context.as_ref().is_none_or(|(l, _)| *l != level) {
                    *context = Some((level, zstd_compressor(level)?));
                }
                let (_, compressor) = context.as_mut().expect("set above");
                compressor.compress_to_buffer(records, &mut out)?;
                Ok(out)
            })
        }
        Compression::Lz4 => {
            let mut encoder = lz4::EncoderBuilder::new().level(level).build(out)?;
            encoder.write_all(records)?;
            let (out, result) = encoder.finish();
            result.map(|_| out)
        }
        Compression::None => {
            out.extend_from_slice(records);
            Ok(out)
        }
    }
}

pub(super) fn seal(
    chunk: OpenChunk,
    compression: Compression,
    level: u32,
    out: Vec<u8>,
) -> std::io::Result<SealedChunk> {
    let uncompressed_size = chunk.len() as u64;
    // `write_owned` keeps bodies of their own only in chunks stored uncompressed.
    debug_assert!(compression == Compression::None || chunk.bodies.is_empty());
    let mut records_crc = crc32fast::Hasher::new();
    for piece in pieces(&chunk.records, &chunk.bodies) {
        match piece {
            Piece::Inline(bytes) => records_crc.update(bytes),
            Piece::Body(body) => records_crc.combine(&body.crc),
        }
    }
    // Uncompressed, the records are the data as they are: no copy, and no second CRC.
    let (data, data_crc, mut spare) = match compression {
        Compression::None => (chunk.records, records_crc.clone(), out),
        _ => {
            let data = compress(&chunk.records, compression, level, out)?;
            let mut crc = crc32fast::Hasher::new();
            crc.update(&data);
            (data, crc, chunk.records)
        }
    };
    let (start, end) = chunk.bounds.unwrap_or((0, 0));
    let header = records::ChunkHeader {
        message_start_time: start,
        message_end_time: end,
        uncompressed_size,
        uncompressed_crc: records_crc.finalize(),
        compression: compression.record_name().into(),
        compressed_size: (data.len() + bodies_len(&chunk.bodies)) as u64,
    };
    spare.clear();
    Ok(SealedChunk {
        header,
        data,
        bodies: chunk.bodies,
        data_crc,
        indexes: chunk.indexes,
        spare,
    })
}
