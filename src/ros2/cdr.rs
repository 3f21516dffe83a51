//! CDR encoding as ROS 2 puts it in MCAP: a 4-byte encapsulation header, then the message in
//! plain CDR (XCDR1). Writing is little-endian; reading takes either byte order.

use byteorder::{BigEndian, LittleEndian};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Encapsulation header of little-endian plain CDR (`CDR_LE`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Encodes `message` as a ROS 2 CDR payload, encapsulation header included.
pub fn encode<T: Serialize>(message: &T) -> Result<Vec<u8>> {
    encode_with_capacity(message, 256)
}

/// Like [`encode`], with a first guess of the encoded size so big messages grow their buffer once.
pub fn encode_with_capacity<T: Serialize>(message: &T, capacity: usize) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(capacity + 4);
    out.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut out, message).map_err(|e| {
        Error::Encode {
            message: e.to_string(),
        }
    })?;
    Ok(out)
}

/// Like [`encode`], into `out` (emptied first), reusing its memory.
pub fn encode_into<T: Serialize>(message: &T, out: &mut Vec<u8>) -> Result<()> {
    out.clear();
    out.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut *out, message).map_err(|e| Error::Encode {
        message: e.to_string(),
    })
}

/// Decodes a ROS 2 CDR payload of type `type_name` (named in errors). Declared lengths are
/// checked against the bytes present before anything is allocated for them.
pub fn decode<'a, T: Deserialize<'a>>(bytes: &'a [u8], type_name: &str) -> Result<T> {
    let fail = |message: String| Error::Decode {
        type_name: type_name.to_string(),
        message,
    };
    if bytes.len() < 4 {
        return Err(fail(format!(
            "{} bytes is too short for the 4-byte CDR encapsulation header",
            bytes.len()
        )));
    }
    let body = &bytes[4..];
    let decoded = match (bytes[0], bytes[1]) {
        (0x00, 0x01) => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        (0x00, 0x00) => cdr_encoding::from_bytes::<T, BigEndian>(body),
        (a, b) => {
            return Err(fail(format!(
                "encapsulation {a:#04x}{b:02x} is not plain CDR (expected 0x0001 or 0x0000)"
            )));
        }
    };
    decoded
        .map(|(message, _consumed)| message)
        .map_err(|e| fail(format!("{e} (message is {} bytes)", bytes.len())))
}
