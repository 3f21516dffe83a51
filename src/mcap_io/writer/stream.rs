//! A chunk of one message compressed as the message is made: a map grid larger than a chunk is
//! never held whole, uncompressed ([`super::LogWriter::write_with`]).

use std::collections::BTreeMap;
use std::io::Write;

use mcap::records::{self, MessageIndexEntry};

use super::Compression;
use super::seal::{SealedChunk, zstd_compressor_params};

enum Encoder {
    Zstd(zstd::stream::write::Encoder<'static, Vec<u8>>),
    Lz4(lz4::Encoder<Vec<u8>>),
}

/// The records of a chunk, compressed as they are written, with their CRC and length.
pub(super) struct StreamedChunk {
    encoder: Encoder,
    compression: Compression,
    crc: crc32fast::Hasher,
    written: u64,
    size: u64,
}

impl StreamedChunk {
    /// A chunk of `size` uncompressed bytes, compressed with `compression` (zstd or lz4) at
    /// `level`.
    pub fn new(compression: Compression, level: u32, size: u64) -> std::io::Result<Self> {
        let encoder = match compression {
            Compression::Zstd => {
                let level = level as i32;
                let mut encoder = zstd::stream::write::Encoder::new(Vec::new(), level)?;
                for parameter in zstd_compressor_params(level) {
                    encoder.set_parameter(parameter)?;
                }
                encoder.include_contentsize(true)?;
                encoder.set_pledged_src_size(Some(size))?;
                Encoder::Zstd(encoder)
            }
            Compression::Lz4 => {
                Encoder::Lz4(lz4::EncoderBuilder::new().level(level).build(Vec::new())?)
            }
            Compression::None => unreachable!("uncompressed chunks are written as they are"),
        };
        Ok(StreamedChunk {
            encoder,
            compression,
            crc: crc32fast::Hasher::new(),
            written: 0,
            size,
        })
    }

    /// The chunk sealed: `bounds` its message times, `indexes` its messages. An error if fewer
    /// or more bytes were written than promised.
    pub fn seal(
        self,
        bounds: (u64, u64),
        indexes: BTreeMap<u16, Vec<MessageIndexEntry>>,
    ) -> std::io::Result<SealedChunk> {
        if self.written != self.size {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "a message promised {} bytes of records and gave {}",
                    self.size, self.written
                ),
            ));
        }
        let data = match self.encoder {
            Encoder::Zstd(encoder) => encoder.finish()?,
            Encoder::Lz4(encoder) => {
                let (data, result) = encoder.finish();
                result?;
                data
            }
        };
        let mut data_crc = crc32fast::Hasher::new();
        data_crc.update(&data);
        Ok(SealedChunk {
            header: records::ChunkHeader {
                message_start_time: bounds.0,
                message_end_time: bounds.1,
                uncompressed_size: self.size,
                uncompressed_crc: self.crc.finalize(),
                compression: self.compression.record_name().into(),
                compressed_size: data.len() as u64,
            },
            data,
            bodies: Vec::new(),
            data_crc,
            indexes,
            spare: Vec::new(),
        })
    }
}

impl Write for StreamedChunk {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        let n = match &mut self.encoder {
            Encoder::Zstd(encoder) => encoder.write(bytes)?,
            Encoder::Lz4(encoder) => encoder.write(bytes)?,
        };
        self.crc.update(&bytes[..n]);
        self.written += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}
