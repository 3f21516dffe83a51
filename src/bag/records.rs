//! The records of a ROS 1 bag (format 2.0): each is a header of `name=value` fields and a
//! data part, both length-prefixed. Every length is checked against the bytes there before it
//! is used.

use std::collections::BTreeMap;

/// Record opcodes.
pub mod op {
    pub const MESSAGE_DATA: u8 = 0x02;
    pub const BAG_HEADER: u8 = 0x03;
    pub const CHUNK: u8 = 0x05;
    pub const CHUNK_INFO: u8 = 0x06;
    pub const CONNECTION: u8 = 0x07;
}

/// What is wrong with the bytes at an offset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Fault {
    /// The record runs past the end of the bytes: a file cut short.
    Cut,
    /// The record is malformed: why.
    Bad(String),
}

/// One record: its header fields and its data.
#[derive(Debug, Clone)]
pub struct Record<'a> {
    pub fields: Fields<'a>,
    pub data: &'a [u8],
    /// The offset just past the record.
    pub end: usize,
}

/// The fields of a record header (or of a connection header), by name.
#[derive(Debug, Clone, Default)]
pub struct Fields<'a>(pub BTreeMap<&'a str, &'a [u8]>);

impl<'a> Fields<'a> {
    /// Parses a run of `len name=value` fields.
    pub fn parse(mut bytes: &'a [u8]) -> Result<Fields<'a>, String> {
        let mut fields = BTreeMap::new();
        while !bytes.is_empty() {
            let (field, rest) = take_prefixed(bytes).ok_or_else(|| {
                format!(
                    "a header field runs past its header ({} bytes left)",
                    bytes.len()
                )
            })?;
            let eq = field
                .iter()
                .position(|&b| b == b'=')
                .ok_or("a header field without '='")?;
            let name = std::str::from_utf8(&field[..eq])
                .map_err(|_| "a header field name is not UTF-8".to_string())?;
            fields.insert(name, &field[eq + 1..]);
            bytes = rest;
        }
        Ok(Fields(fields))
    }

    /// The field `name`'s bytes.
    pub fn bytes(&self, name: &str) -> Result<&'a [u8], String> {
        self.0
            .get(name)
            .copied()
            .ok_or_else(|| format!("no {name:?} field"))
    }

    /// The field `name` as text.
    pub fn text(&self, name: &str) -> Result<&'a str, String> {
        std::str::from_utf8(self.bytes(name)?).map_err(|_| format!("field {name:?} is not UTF-8"))
    }

    /// The field `name` as a little-endian integer of `N` bytes.
    fn fixed<const N: usize>(&self, name: &str) -> Result<[u8; N], String> {
        let bytes = self.bytes(name)?;
        bytes
            .try_into()
            .map_err(|_| format!("field {name:?} has {} bytes, not {N}", bytes.len()))
    }

    pub fn op(&self) -> Result<u8, String> {
        Ok(self.fixed::<1>("op")?[0])
    }

    pub fn u32(&self, name: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.fixed(name)?))
    }

    pub fn u64(&self, name: &str) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.fixed(name)?))
    }

    /// A ROS time field (seconds, nanoseconds) in ns.
    pub fn time(&self, name: &str) -> Result<u64, String> {
        time_ns(&self.fixed::<8>(name)?)
    }
}

/// A ROS time (two little-endian `uint32`: seconds, nanoseconds) in ns.
pub fn time_ns(bytes: &[u8; 8]) -> Result<u64, String> {
    let sec = u32::from_le_bytes(bytes[..4].try_into().expect("4 bytes"));
    let nsec = u32::from_le_bytes(bytes[4..].try_into().expect("4 bytes"));
    if nsec >= 1_000_000_000 {
        return Err(format!("a time with {nsec} nanoseconds"));
    }
    Ok(u64::from(sec) * 1_000_000_000 + u64::from(nsec))
}

/// A `uint32` length and that many bytes, and what follows; `None` if they run past the end.
fn take_prefixed(bytes: &[u8]) -> Option<(&[u8], &[u8])> {
    let len = u32::from_le_bytes(bytes.get(..4)?.try_into().ok()?) as usize;
    let rest = &bytes[4..];
    (len <= rest.len()).then(|| rest.split_at(len))
}

/// The record at `at` in `bytes`.
pub fn record_at(bytes: &[u8], at: usize) -> Result<Record<'_>, Fault> {
    let rest = bytes.get(at..).ok_or(Fault::Cut)?;
    let (header, rest) = take_prefixed(rest).ok_or(Fault::Cut)?;
    let (data, rest) = take_prefixed(rest).ok_or(Fault::Cut)?;
    let fields = Fields::parse(header).map_err(Fault::Bad)?;
    Ok(Record {
        fields,
        data,
        end: bytes.len() - rest.len(),
    })
}

/// The header fields and what there is of the data of a record cut by the end of `bytes`;
/// `None` if its header is not all there.
pub fn cut_record_at(bytes: &[u8], at: usize) -> Option<(Fields<'_>, &[u8])> {
    let rest = bytes.get(at..)?;
    let (header, rest) = take_prefixed(rest)?;
    let fields = Fields::parse(header).ok()?;
    Some((fields, rest.get(4..).unwrap_or(&[])))
}

/// A chunk's records, decompressed as its `compression` field says into `size` bytes.
pub fn decompress(compression: &str, data: &[u8], size: usize) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let mut out = Vec::with_capacity(size);
    let read = match compression {
        "none" => {
            out.extend_from_slice(data);
            Ok(data.len())
        }
        "bz2" => bzip2::read::BzDecoder::new(data)
            .take(size as u64 + 1)
            .read_to_end(&mut out),
        "lz4" => {
            lz4::Decoder::new(data).and_then(|d| d.take(size as u64 + 1).read_to_end(&mut out))
        }
        other => {
            return Err(format!(
                "compression {other:?} is none of none, bz2 and lz4"
            ));
        }
    };
    read.map_err(|e| format!("{compression} data does not decompress: {e}"))?;
    if out.len() != size {
        return Err(format!(
            "{compression} data decompresses to {} bytes, not the {size} its header says",
            out.len()
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    pub fn field(name: &str, value: &[u8]) -> Vec<u8> {
        let mut out = ((name.len() + 1 + value.len()) as u32)
            .to_le_bytes()
            .to_vec();
        out.extend_from_slice(name.as_bytes());
        out.push(b'=');
        out.extend_from_slice(value);
        out
    }

    #[test]
    fn a_record_reads_its_fields_and_data_and_a_cut_one_says_so() {
        let header = [
            field("op", &[op::CHUNK]),
            field("size", &7u32.to_le_bytes()),
        ]
        .concat();
        let mut bytes = (header.len() as u32).to_le_bytes().to_vec();
        bytes.extend_from_slice(&header);
        bytes.extend_from_slice(&3u32.to_le_bytes());
        bytes.extend_from_slice(b"abc");
        let record = record_at(&bytes, 0).unwrap();
        assert_eq!(record.fields.op(), Ok(op::CHUNK));
        assert_eq!(record.fields.u32("size"), Ok(7));
        assert_eq!(record.data, b"abc");
        assert_eq!(record.end, bytes.len());
        assert!(record.fields.u64("size").unwrap_err().contains("not 8"));
        for cut in 0..bytes.len() {
            assert_eq!(
                record_at(&bytes[..cut], 0).unwrap_err(),
                Fault::Cut,
                "{cut}"
            );
        }
    }

    #[test]
    fn chunks_decompress_to_the_size_they_promise() {
        use std::io::Write;
        let records: Vec<u8> = (0..10_000u32)
            .flat_map(|i| (i % 251).to_le_bytes())
            .collect();
        let mut bz2 = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
        bz2.write_all(&records).unwrap();
        let bz2 = bz2.finish().unwrap();
        assert_eq!(decompress("bz2", &bz2, records.len()).unwrap(), records);
        let mut lz4 = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
        lz4.write_all(&records).unwrap();
        let (lz4, done) = lz4.finish();
        done.unwrap();
        assert_eq!(decompress("lz4", &lz4, records.len()).unwrap(), records);
        let short = decompress("bz2", &bz2, records.len() + 1).unwrap_err();
        assert!(short.contains("not the 40001"), "{short}");
        assert!(decompress("bz2", &bz2[..bz2.len() / 2], records.len()).is_err());
        assert!(
            decompress("zstd", &bz2, 1)
                .unwrap_err()
                .contains("\"zstd\"")
        );
    }
}
