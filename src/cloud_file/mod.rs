//! Scan files as mapping and SLAM tools export them, one cloud a file: PCD (ascii, binary,
//! binary_compressed) and PLY (ascii, binary either endian). Each becomes the parts of a
//! `sensor_msgs/PointCloud2`, every field kept with its type. And the other way: a map cloud
//! written as a binary PLY or PCD file ([`CloudWriter`]).

mod lzf;
pub mod pcd;
pub mod ply;
mod write;

pub use write::{CloudFormat, CloudWriter};

use std::path::Path;

use crate::error::{Error, Result};
use crate::ros2::{Header, PointCloud2, PointField, datatype};

/// A cloud read from a file: packed little-endian points, row by row.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudFile {
    /// The named fields, at their offsets in a point.
    pub fields: Vec<PointField>,
    /// Bytes per point.
    pub point_step: usize,
    /// Points per row.
    pub width: usize,
    /// Rows (1 unless the cloud is organized).
    pub height: usize,
    /// `width × height` points of `point_step` bytes.
    pub data: Vec<u8>,
}

impl CloudFile {
    /// The cloud as a PointCloud2 with `header`, borrowing the points.
    pub fn message(&self, header: Header) -> PointCloud2<'_> {
        PointCloud2 {
            header,
            height: self.height as u32,
            width: self.width as u32,
            fields: self.fields.clone(),
            is_bigendian: false,
            point_step: self.point_step as u32,
            row_step: (self.point_step * self.width) as u32,
            data: &self.data,
            is_dense: false,
        }
    }
}

/// `word` of an ascii scan file parsed as a value of PointField `datatype`, its little-endian
/// bytes onto `out`; `Err` if it is not one.
fn push_parsed(datatype: u8, word: &str, out: &mut Vec<u8>) -> std::result::Result<(), ()> {
    macro_rules! put {
        ($t:ty) => {
            out.extend_from_slice(&word.parse::<$t>().map_err(|_| ())?.to_le_bytes())
        };
    }
    match datatype {
        datatype::INT8 => put!(i8),
        datatype::UINT8 => put!(u8),
        datatype::INT16 => put!(i16),
        datatype::UINT16 => put!(u16),
        datatype::INT32 => put!(i32),
        datatype::UINT32 => put!(u32),
        datatype::FLOAT32 => put!(f32),
        datatype::FLOAT64 => put!(f64),
        _ => return Err(()),
    }
    Ok(())
}

/// The kind of scan file at `path`, by its extension: `pcd` or `ply`.
pub fn is_cloud_file(path: &Path) -> bool {
    matches!(extension(path).as_deref(), Some("pcd" | "ply"))
}

fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
}

/// Reads the PCD or PLY file at `path`.
pub fn read(path: &Path) -> Result<CloudFile> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    match extension(path).as_deref() {
        Some("pcd") => pcd::read(&bytes, path),
        Some("ply") => ply::read(&bytes, path),
        _ => Err(Error::Dataset {
            path: path.into(),
            message: "not a .pcd or .ply file".into(),
        }),
    }
}
