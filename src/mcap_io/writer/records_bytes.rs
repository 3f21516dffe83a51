//! Record bytes: a body serialised with the `mcap` crate's binrw layout, and a record around
//! it.

use std::io::Cursor;

use binrw::BinWrite;
use mcap::records::{self, op};

/// Serialises an mcap record body with binrw.
pub(super) fn body<T: for<'a> BinWrite<Args<'a> = ()>>(record: &T) -> Vec<u8> {
    let mut buf = Vec::new();
    record
        .write_le(&mut Cursor::new(&mut buf))
        .expect("writing to memory cannot fail");
    buf
}

/// Appends a record: opcode, u64 length, body.
pub(super) fn push_record(out: &mut Vec<u8>, opcode: u8, body: &[u8]) {
    out.push(opcode);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

pub(super) fn schema_record(id: u16, name: &str, encoding: &str, data: &[u8]) -> Vec<u8> {
    let mut b = body(&records::SchemaHeader {
        id,
        name: name.into(),
        encoding: encoding.into(),
    });
    b.extend_from_slice(&(data.len() as u32).to_le_bytes());
    b.extend_from_slice(data);
    let mut out = Vec::with_capacity(b.len() + 9);
    push_record(&mut out, op::SCHEMA, &b);
    out
}

/// A message record up to its data, of `len` bytes of data, onto `out`.
pub(super) fn push_message_head(
    out: &mut Vec<u8>,
    channel_id: u16,
    sequence: u32,
    log_time: u64,
    publish_time: u64,
    len: usize,
) {
    out.push(op::MESSAGE);
    out.extend_from_slice(&(22 + len as u64).to_le_bytes());
    out.extend_from_slice(&channel_id.to_le_bytes());
    out.extend_from_slice(&sequence.to_le_bytes());
    out.extend_from_slice(&log_time.to_le_bytes());
    out.extend_from_slice(&publish_time.to_le_bytes());
}
