//! Decoding ROS 1 messages into the same types as ROS 2's. `std_msgs/Header`'s `seq` is read
//! and dropped.

use serde::Deserialize;
use serde::de::{self, DeserializeSeed, SeqAccess, Visitor};

use crate::error::{Error, Result};

/// Decodes a ROS 1 message of type `type_name` (named in errors). Declared lengths are checked
/// against the bytes present before anything is allocated for them, and every byte must be
/// used.
pub fn decode<'a, T: Deserialize<'a>>(bytes: &'a [u8], type_name: &str) -> Result<T> {
    let fail = |message: String| Error::Decode {
        type_name: type_name.to_string(),
        message: format!("{message} (ROS 1 message of {} bytes)", bytes.len()),
    };
    let mut reader = Reader { bytes, at: 0 };
    let message = T::deserialize(&mut reader).map_err(|e| fail(e.0))?;
    if reader.at != bytes.len() {
        return Err(fail(format!(
            "{} bytes left over after the message ended at byte {}",
            bytes.len() - reader.at,
            reader.at
        )));
    }
    Ok(message)
}

/// Why a message does not decode.
#[derive(Debug)]
struct DecodeError(String);

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DecodeError {}

impl de::Error for DecodeError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        DecodeError(msg.to_string())
    }
}

type Decoded<T> = std::result::Result<T, DecodeError>;

struct Reader<'de> {
    bytes: &'de [u8],
    at: usize,
}

impl<'de> Reader<'de> {
    fn take(&mut self, n: usize) -> Decoded<&'de [u8]> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&end| end <= self.bytes.len());
        let Some(end) = end else {
            return Err(DecodeError(format!(
                "{n} bytes needed at byte {}, {} left",
                self.at,
                self.bytes.len() - self.at
            )));
        };
        let taken = &self.bytes[self.at..end];
        self.at = end;
        Ok(taken)
    }

    fn array<const N: usize>(&mut self) -> Decoded<[u8; N]> {
        Ok(self.take(N)?.try_into().expect("took N bytes"))
    }

    /// A length prefix, which may not promise more elements than bytes left.
    fn count(&mut self) -> Decoded<usize> {
        let at = self.at;
        let n = u32::from_le_bytes(self.array()?) as usize;
        let left = self.bytes.len() - self.at;
        if n > left {
            return Err(DecodeError(format!(
                "a length of {n} at byte {at}, with {left} bytes left"
            )));
        }
        Ok(n)
    }
}

macro_rules! primitive {
    ($method:ident, $visit:ident, $t:ty) => {
        fn $method<V: Visitor<'de>>(self, visitor: V) -> Decoded<V::Value> {
            visitor.$visit(<$t>::from_le_bytes(self.array()?))
        }
    };
}

/// Elements in a row: `len` of them.
struct Elements<'a, 'de> {
    reader: &'a mut Reader<'de>,
    len: usize,
}

impl<'de> SeqAccess<'de> for Elements<'_, 'de> {
    type Error = DecodeError;

    fn next_element_seed<T: DeserializeSeed<'de>>(&mut self, seed: T) -> Decoded<Option<T::Value>> {
        if self.len == 0 {
            return Ok(None);
        }
        self.len -= 1;
        seed.deserialize(&mut *self.reader).map(Some)
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.len)
    }
}

impl<'de> de::Deserializer<'de> for &mut Reader<'de> {
    type Error = DecodeError;

    fn deserialize_any<V: Visitor<'de>>(self, _visitor: V) -> Decoded<V::Value> {
        Err(DecodeError(
            "ROS 1 messages are not self-describing; a type is needed".into(),
        ))
    }

    fn deserialize_bool<V: Visitor<'de>>(self, visitor: V) -> Decoded<V::Value> {
        visitor.visit_bool(self.array::<1>()?[0] != 0)
    }

    primitive!(deserialize_i8, visit_i8, i8);
    primitive!(deserialize_i16, visit_i16, i16);
    primitive!(deserialize_i32, visit_i32, i32);
    primitive!(deserialize_i64, visit_i64, i64);
    primitive!(deserialize_u8, visit_u8, u8);
    primitive!(deserialize_u16, visit_u16, u16);
    primitive!(deserialize_u32, visit_u32, u32);
    primitive!(deserialize_u64, visit_u64, u64);
    primitive!(deserialize_f32, visit_f32, f32);
    primitive!(deserialize_f64, visit_f64, f64);

    fn deserialize_char<V: Visitor<'de>>(self, visitor: V) -> Decoded<V::Value> {
        visitor.visit_char(self.array::<1>()?[0] as char)
    }

    fn deserialize_str<V: Visitor<'de>>(self, visitor: V) -> Decoded<V::Value> {
        let at = self.at;
        let n = self.count()?;
        let bytes = self.take(n)?;
        let text = std::str::from_utf8(bytes)
            .map_err(|e| DecodeError(format!("the string at byte {at} is not UTF-8: {e}")))?;
        visitor.visit_borrowed_str(text)
    }

    fn deserialize_string<V: Visitor<'de>>(self, visitor: V) -> Decoded<V::Value> {
        self.deserialize_str(visitor)
    }

    fn deserialize_bytes<V: Visitor<'de>>(self, visitor: V) -> Decoded<V::Value> {
        let n = self.count()?;
        visitor.visit_borrowed_bytes(self.take(n)?)
    }

    fn deserialize_byte_buf<V: Visitor<'de>>(self, visitor: V) -> Decoded<V::Value> {
        self.deserialize_bytes(visitor)
    }

    fn deserialize_option<V: Visitor<'de>>(self, _visitor: V) -> Decoded<V::Value> {
        Err(DecodeError("ROS 1 has no optional fields".into()))
    }

    fn deserialize_unit<V: Visitor<'de>>(self, visitor: V) -> Decoded<V::Value> {
        visitor.visit_unit()
    }

    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Decoded<V::Value> {
        visitor.visit_unit()
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Decoded<V::Value> {
        visitor.visit_newtype_struct(self)
    }

    fn deserialize_seq<V: Visitor<'de>>(self, visitor: V) -> Decoded<V::Value> {
        let len = self.count()?;
        visitor.visit_seq(Elements { reader: self, len })
    }

    fn deserialize_tuple<V: Visitor<'de>>(self, len: usize, visitor: V) -> Decoded<V::Value> {
        visitor.visit_seq(Elements { reader: self, len })
    }

    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        len: usize,
        visitor: V,
    ) -> Decoded<V::Value> {
        self.deserialize_tuple(len, visitor)
    }

    fn deserialize_map<V: Visitor<'de>>(self, _visitor: V) -> Decoded<V::Value> {
        Err(DecodeError("ROS 1 has no maps".into()))
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Decoded<V::Value> {
        if name == "Header" {
            // ROS 1's std_msgs/Header starts with a sequence number, which ROS 2 dropped.
            self.array::<4>()?;
        }
        visitor.visit_seq(Elements {
            reader: self,
            len: fields.len(),
        })
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        _visitor: V,
    ) -> Decoded<V::Value> {
        Err(DecodeError("ROS 1 has no enums".into()))
    }

    fn deserialize_identifier<V: Visitor<'de>>(self, _visitor: V) -> Decoded<V::Value> {
        Err(DecodeError("ROS 1 fields have no names on the wire".into()))
    }

    fn deserialize_ignored_any<V: Visitor<'de>>(self, _visitor: V) -> Decoded<V::Value> {
        Err(DecodeError("ROS 1 fields cannot be skipped".into()))
    }

    fn is_human_readable(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::{Header, PointCloud2, TFMessage, Time};

    /// A ROS 1 std_msgs/Header, laid out by hand.
    fn header(seq: u32, sec: u32, nsec: u32, frame: &str) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend(seq.to_le_bytes());
        b.extend(sec.to_le_bytes());
        b.extend(nsec.to_le_bytes());
        b.extend((frame.len() as u32).to_le_bytes());
        b.extend(frame.as_bytes());
        b
    }

    #[test]
    fn a_header_drops_its_sequence_number() {
        let bytes = header(7, 12, 345, "os1_lidar");
        let h: Header = decode(&bytes, "std_msgs/Header").unwrap();
        assert_eq!(
            h,
            Header {
                stamp: Time {
                    sec: 12,
                    nanosec: 345
                },
                frame_id: "os1_lidar".into()
            }
        );
    }

    #[test]
    fn a_cloud_borrows_its_data_and_fields_keep_their_order() {
        let mut b = header(1, 2, 3, "lidar");
        b.extend(1u32.to_le_bytes()); // height
        b.extend(2u32.to_le_bytes()); // width
        b.extend(1u32.to_le_bytes()); // one field
        b.extend(1u32.to_le_bytes());
        b.extend(b"x");
        b.extend(0u32.to_le_bytes());
        b.push(7);
        b.extend(1u32.to_le_bytes());
        b.push(0); // is_bigendian
        b.extend(4u32.to_le_bytes()); // point_step
        b.extend(8u32.to_le_bytes()); // row_step
        b.extend(8u32.to_le_bytes());
        b.extend(1.5f32.to_le_bytes());
        b.extend((-2.0f32).to_le_bytes());
        b.push(1); // is_dense
        let cloud: PointCloud2 = decode(&b, "sensor_msgs/PointCloud2").unwrap();
        assert_eq!((cloud.height, cloud.width, cloud.point_step), (1, 2, 4));
        assert_eq!(cloud.fields[0].name, "x");
        assert_eq!(cloud.fields[0].datatype, 7);
        assert_eq!(cloud.data.len(), 8);
        assert!(cloud.is_dense && !cloud.is_bigendian);
        // Cut anywhere, it fails, naming the position; a byte too many, too.
        for cut in [3, 20, b.len() - 1] {
            let err = decode::<PointCloud2>(&b[..cut], "sensor_msgs/PointCloud2").unwrap_err();
            assert!(err.to_string().contains("byte"), "{err}");
        }
        let mut long = b.clone();
        long.push(0);
        let err = decode::<PointCloud2>(&long, "sensor_msgs/PointCloud2").unwrap_err();
        assert!(err.to_string().contains("1 bytes left over"), "{err}");
    }

    #[test]
    fn a_length_past_the_end_fails_before_allocating() {
        let mut b = Vec::new();
        b.extend(u32::MAX.to_le_bytes());
        let err = decode::<TFMessage>(&b, "tf2_msgs/TFMessage").unwrap_err();
        assert!(err.to_string().contains("a length of 4294967295"), "{err}");
    }
}
