//! A chunk's insides, for the reader and the recovery scan alike: the size limit on records,
//! decompression (whole and checked, or as far as a cut-off chunk goes), and one iterator over
//! the records of a stretch of bytes.

use std::io::{Cursor, Read};

use binrw::BinRead;
use mcap::records::{ChunkHeader, Record, op};

/// The largest record (or chunk, decompressed) read: its stated length is checked against this
/// before anything is allocated for it.
pub const MAX_RECORD_BYTES: usize = 1 << 30;

/// One record among a chunk's (or a file's) records: its opcode and body.
#[derive(Debug, Clone, Copy)]
pub struct RawRecord<'a> {
    pub opcode: u8,
    pub body: &'a [u8],
}

/// Where the records stop making sense: the record at `at` is cut short, or claims more bytes
/// than there are (or than [`MAX_RECORD_BYTES`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cut {
    pub at: usize,
    pub what: String,
}

/// The records of `bytes`, one after the other; a [`Cut`] ends them.
pub fn records(bytes: &[u8]) -> impl Iterator<Item = Result<RawRecord<'_>, Cut>> {
    let mut at = 0usize;
    std::iter::from_fn(move || {
        let rest = bytes.get(at..).filter(|r| !r.is_empty())?;
        let start = at;
        let Some((&[opcode], rest)) = rest.split_first_chunk() else {
            unreachable!("rest is not empty")
        };
        at = bytes.len(); // Whatever follows, nothing after a cut.
        let Some((len, rest)) = rest.split_first_chunk() else {
            return Some(Err(Cut {
                at: start,
                what: "is cut short".into(),
            }));
        };
        let len = u64::from_le_bytes(*len);
        if len > MAX_RECORD_BYTES as u64 || len > rest.len() as u64 {
            return Some(Err(Cut {
                at: start,
                what: format!("claims {len} bytes, past the end"),
            }));
        }
        at = start + 9 + len as usize;
        Some(Ok(RawRecord {
            opcode,
            body: &rest[..len as usize],
        }))
    })
}

/// Decompression state kept from chunk to chunk.
#[derive(Default)]
pub struct Unpacker {
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

/// A chunk's records, decompressed and CRC-checked, or what is wrong with it.
pub fn chunk_records(body: &[u8]) -> Result<Vec<u8>, String> {
    let mut records = Vec::new();
    chunk_records_into(body, &mut Unpacker::default(), &mut records)?;
    Ok(records)
}

/// Decompresses and CRC-checks the records of a chunk (`body`, its record after opcode and
/// length) into `records` (whose allocation is reused), or says what is wrong with it.
pub fn chunk_records_into(
    body: &[u8],
    unpacker: &mut Unpacker,
    records: &mut Vec<u8>,
) -> Result<(), String> {
    let Record::Chunk { header, data } =
        mcap::parse_record(op::CHUNK, body).map_err(|e| format!("unreadable header ({e})"))?
    else {
        return Err("not a chunk".into());
    };
    if header.uncompressed_size > MAX_RECORD_BYTES as u64 {
        return Err(format!(
            "claims {} bytes uncompressed, more than the {MAX_RECORD_BYTES} a chunk may hold",
            header.uncompressed_size
        ));
    }
    let want = header.uncompressed_size as usize;
    records.clear();
    match header.compression.as_str() {
        "" => records.extend_from_slice(&data),
        "zstd" => {
            let zstd = match &mut unpacker.zstd {
                Some(d) => d,
                none => {
                    none.insert(zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: {e}"))?)
                }
            };
            records.reserve_exact(want);
            zstd.decompress_to_buffer(&data[..], records)
                .map_err(|e| format!("zstd: {e}"))?;
        }
        "lz4" => {
            records.reserve_exact(want);
            let mut decoder = lz4::Decoder::new(&data[..]).map_err(|e| format!("lz4: {e}"))?;
            std::io::copy(&mut decoder, records).map_err(|e| format!("lz4: {e}"))?;
        }
        other => return Err(format!("unknown compression {other:?}")),
    };
    if records.len() != want {
        return Err(format!(
            "decompresses to {} bytes, not the {want} its header says",
            records.len()
        ));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(records) != header.uncompressed_crc {
        return Err("CRC mismatch".into());
    }
    Ok(())
}

/// What can be decompressed of a chunk whose end is cut off: `body` is its record from the
/// header on, as far as the file goes. Whole records at the start of the result are sound
/// messages (the CRC, of the whole, cannot be checked).
pub fn cut_chunk_records(body: &[u8]) -> Option<Vec<u8>> {
    let mut cursor = Cursor::new(body);
    let header = ChunkHeader::read_le(&mut cursor).ok()?;
    let data = &body[cursor.position() as usize..];
    let limit = header.uncompressed_size.min(MAX_RECORD_BYTES as u64);
    let mut out = Vec::new();
    // Decoding stops with an error where the data does; what came before is kept.
    let _ = match header.compression.as_str() {
        "" => {
            out.extend_from_slice(&data[..data.len().min(limit as usize)]);
            Ok(0)
        }
        "zstd" => zstd::stream::read::Decoder::new(data)
            .ok()?
            .take(limit)
            .read_to_end(&mut out),
        "lz4" => lz4::Decoder::new(data)
            .ok()?
            .take(limit)
            .read_to_end(&mut out),
        _ => return None,
    };
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut out = vec![opcode];
        out.extend_from_slice(&(body.len() as u64).to_le_bytes());
        out.extend_from_slice(body);
        out
    }

    #[test]
    fn records_come_one_after_the_other_and_a_cut_ends_them() {
        let mut bytes = record(op::MESSAGE, b"abc");
        bytes.extend(record(op::SCHEMA, b""));
        let whole: Vec<_> = records(&bytes).map(|r| r.unwrap()).collect();
        assert_eq!(whole.len(), 2);
        assert_eq!((whole[0].opcode, whole[0].body), (op::MESSAGE, &b"abc"[..]));
        assert_eq!((whole[1].opcode, whole[1].body.len()), (op::SCHEMA, 0));
        let cut = &bytes[..bytes.len() - 3];
        let found: Vec<_> = records(cut).collect();
        assert_eq!(found.len(), 2);
        assert_eq!(found[1].clone().unwrap_err().at, 12);
        let mut long = record(op::MESSAGE, b"x");
        long[1..9].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(
            records(&long)
                .next()
                .unwrap()
                .unwrap_err()
                .what
                .contains("past the end")
        );
    }
}
