//! The output stream of a log being written.

use std::io::{BufWriter, Write};

use super::seal::{Body, Piece, pieces};

/// The output stream, counting bytes and the CRC of the data section as they pass.
pub(super) struct Sink {
    pub out: BufWriter<crate::output::Writeback>,
    pub position: u64,
    pub crc: crc32fast::Hasher,
}

impl Sink {
    pub fn write(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.out.write_all(bytes)?;
        self.crc.update(bytes);
        self.position += bytes.len() as u64;
        Ok(())
    }

    /// Writes `records` with `bodies` in their places, whose CRC is `crc` (a chunk's, computed
    /// where it was sealed).
    pub fn write_hashed(
        &mut self,
        records: &[u8],
        bodies: &[Body],
        crc: &crc32fast::Hasher,
    ) -> std::io::Result<()> {
        for piece in pieces(records, bodies) {
            let bytes = match piece {
                Piece::Inline(bytes) => bytes,
                Piece::Body(body) => &body.data,
            };
            self.out.write_all(bytes)?;
            self.position += bytes.len() as u64;
        }
        self.crc.combine(crc);
        Ok(())
    }
}
