//! Encoding the ROS 2 message types in the ROS 1 wire format. `std_msgs/Header` gains the
//! `uint32 seq` ROS 1 has, written as 0: nothing in a log depends on it, and rosbag records
//! whatever a publisher set.

use serde::Serialize;
use serde::ser::{self, Impossible};

use crate::error::{Error, Result};

/// Encodes `message` as a ROS 1 message.
pub fn encode<T: Serialize>(message: &T) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(256);
    encode_into(message, &mut out)?;
    Ok(out)
}

/// Like [`encode`], into `out` (emptied first), reusing its memory.
pub fn encode_into<T: Serialize>(message: &T, out: &mut Vec<u8>) -> Result<()> {
    out.clear();
    message
        .serialize(&mut Writer { out })
        .map_err(|e| Error::Encode { message: e.0 })
}

/// Why a message does not encode.
#[derive(Debug)]
struct EncodeError(String);

impl std::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for EncodeError {}

impl ser::Error for EncodeError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        EncodeError(msg.to_string())
    }
}

type Encoded = std::result::Result<(), EncodeError>;

struct Writer<'a> {
    out: &'a mut Vec<u8>,
}

impl Writer<'_> {
    fn count(&mut self, n: usize) -> Encoded {
        let n = u32::try_from(n)
            .map_err(|_| EncodeError(format!("{n} elements do not fit ROS 1's 32-bit length")))?;
        self.out.extend_from_slice(&n.to_le_bytes());
        Ok(())
    }
}

fn unsupported(what: &str) -> EncodeError {
    EncodeError(format!("ROS 1 messages have no {what}"))
}

macro_rules! primitive {
    ($method:ident, $t:ty) => {
        fn $method(self, v: $t) -> Encoded {
            self.out.extend_from_slice(&v.to_le_bytes());
            Ok(())
        }
    };
}

impl ser::Serializer for &mut Writer<'_> {
    type Ok = ();
    type Error = EncodeError;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeTupleVariant = Impossible<(), EncodeError>;
    type SerializeMap = Impossible<(), EncodeError>;
    type SerializeStruct = Self;
    type SerializeStructVariant = Impossible<(), EncodeError>;

    fn serialize_bool(self, v: bool) -> Encoded {
        self.out.push(u8::from(v));
        Ok(())
    }

    primitive!(serialize_i8, i8);
    primitive!(serialize_i16, i16);
    primitive!(serialize_i32, i32);
    primitive!(serialize_i64, i64);
    primitive!(serialize_u8, u8);
    primitive!(serialize_u16, u16);
    primitive!(serialize_u32, u32);
    primitive!(serialize_u64, u64);
    primitive!(serialize_f32, f32);
    primitive!(serialize_f64, f64);

    fn serialize_char(self, v: char) -> Encoded {
        let byte = u8::try_from(v).map_err(|_| EncodeError(format!("{v:?} is not one byte")))?;
        self.out.push(byte);
        Ok(())
    }

    fn serialize_str(self, v: &str) -> Encoded {
        self.serialize_bytes(v.as_bytes())
    }

    fn serialize_bytes(self, v: &[u8]) -> Encoded {
        self.count(v.len())?;
        self.out.extend_from_slice(v);
        Ok(())
    }

    fn serialize_none(self) -> Encoded {
        Err(unsupported("optional fields"))
    }

    fn serialize_some<T: ?Sized + Serialize>(self, _value: &T) -> Encoded {
        Err(unsupported("optional fields"))
    }

    fn serialize_unit(self) -> Encoded {
        Ok(())
    }

    fn serialize_unit_struct(self, _name: &'static str) -> Encoded {
        Ok(())
    }

    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Encoded {
        Err(unsupported("enums"))
    }

    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _name: &'static str,
        value: &T,
    ) -> Encoded {
        value.serialize(self)
    }

    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Encoded {
        Err(unsupported("enums"))
    }

    fn serialize_seq(self, len: Option<usize>) -> std::result::Result<Self, EncodeError> {
        let len = len.ok_or_else(|| EncodeError("a sequence of unknown length".into()))?;
        self.count(len)?;
        Ok(self)
    }

    fn serialize_tuple(self, _len: usize) -> std::result::Result<Self, EncodeError> {
        Ok(self)
    }

    fn serialize_tuple_struct(
        self,
        _name: &'static str,
        _len: usize,
    ) -> std::result::Result<Self, EncodeError> {
        Ok(self)
    }

    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> std::result::Result<Self::SerializeTupleVariant, EncodeError> {
        Err(unsupported("enums"))
    }

    fn serialize_map(
        self,
        _len: Option<usize>,
    ) -> std::result::Result<Self::SerializeMap, EncodeError> {
        Err(unsupported("maps"))
    }

    fn serialize_struct(
        self,
        name: &'static str,
        _len: usize,
    ) -> std::result::Result<Self, EncodeError> {
        if name == "Header" {
            // ROS 1's std_msgs/Header starts with a sequence number, which ROS 2 dropped.
            self.out.extend_from_slice(&0u32.to_le_bytes());
        }
        Ok(self)
    }

    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> std::result::Result<Self::SerializeStructVariant, EncodeError> {
        Err(unsupported("enums"))
    }
}

macro_rules! elements {
    ($trait:ident, $method:ident) => {
        impl ser::$trait for &mut Writer<'_> {
            type Ok = ();
            type Error = EncodeError;
            fn $method<T: ?Sized + Serialize>(&mut self, value: &T) -> Encoded {
                value.serialize(&mut **self)
            }
            fn end(self) -> Encoded {
                Ok(())
            }
        }
    };
}

elements!(SerializeSeq, serialize_element);
elements!(SerializeTuple, serialize_element);
elements!(SerializeTupleStruct, serialize_field);

impl ser::SerializeStruct for &mut Writer<'_> {
    type Ok = ();
    type Error = EncodeError;
    fn serialize_field<T: ?Sized + Serialize>(&mut self, _key: &'static str, value: &T) -> Encoded {
        value.serialize(&mut **self)
    }
    fn end(self) -> Encoded {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Isometry;
    use crate::ros2::{Header, OccupancyGrid, PointCloud2, PointField, TFMessage, Time};
    use crate::ros2::{MapMetaData, TransformStamped};

    fn header() -> Header {
        Header {
            stamp: Time::from_nanos(1_500_000_000_250),
            frame_id: "world".into(),
        }
    }

    #[test]
    fn a_header_is_laid_out_as_ros_1_has_it() {
        let bytes = encode(&header()).unwrap();
        let mut expected = vec![0, 0, 0, 0]; // seq
        expected.extend_from_slice(&1500u32.to_le_bytes());
        expected.extend_from_slice(&250u32.to_le_bytes());
        expected.extend_from_slice(&5u32.to_le_bytes());
        expected.extend_from_slice(b"world");
        assert_eq!(bytes, expected);
    }

    #[test]
    fn what_is_encoded_decodes_to_the_same_message() {
        let data: Vec<u8> = (0..48).collect();
        let cloud = PointCloud2 {
            header: header(),
            height: 1,
            width: 3,
            fields: vec![PointField {
                name: "x".into(),
                offset: 0,
                datatype: 7,
                count: 1,
            }],
            is_bigendian: false,
            point_step: 16,
            row_step: 48,
            data: &data,
            is_dense: true,
        };
        let bytes = encode(&cloud).unwrap();
        let back: PointCloud2 = super::super::decode(&bytes, "sensor_msgs/PointCloud2").unwrap();
        assert_eq!(back, cloud);

        let tf = TFMessage {
            transforms: vec![TransformStamped {
                header: header(),
                child_frame_id: "lidar".into(),
                transform: (&Isometry::translation(1.0, 2.0, 3.0)).into(),
            }],
        };
        let back: TFMessage =
            super::super::decode(&encode(&tf).unwrap(), "tf2_msgs/TFMessage").unwrap();
        assert_eq!(back, tf);

        let grid = OccupancyGrid {
            header: header(),
            info: MapMetaData::default(),
            data: vec![-1, 0, 100],
        };
        let bytes = encode(&grid).unwrap();
        assert_eq!(&bytes[bytes.len() - 7..], &[3, 0, 0, 0, 255, 0, 100]);
        let back: OccupancyGrid = super::super::decode(&bytes, "nav_msgs/OccupancyGrid").unwrap();
        assert_eq!(back, grid);
    }
}
