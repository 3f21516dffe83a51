//! What a scan needs no other scan for, done on the thread pool: registering its points,
//! encoding the registered cloud, its own evidence for the grids, and handing its points to
//! the voxel map.

use super::voxel_worker::VoxelFeed;
use crate::error::Result;
use crate::grid::mapper::{self, MapperParams, Observation};
use crate::map3d::{Map3dParams, Observation3d};
use crate::math::{Isometry, Point3};
use crate::pointcloud::{self, Point};
use crate::profile::Profile;
use crate::register::register;
use crate::ros2::Time;

/// Scans registered and observed ahead of the one being finished: enough to keep both cores
/// busy while the map takes scans in order, few enough to bound memory.
pub(super) const IN_FLIGHT: usize = 4;

/// A cloud decoded and waiting for its pose.
pub(super) struct Pending {
    pub index: usize,
    pub log_time: u64,
    pub stamp: Time,
    pub frame: String,
    pub points: Vec<Point>,
    /// Each point's capture time in seconds after the stamp, when wanted and given (else
    /// empty).
    pub times: Vec<f32>,
}

/// Emptied per-scan buffers, reused: a fresh multi-megabyte buffer costs a page fault per
/// 4 KiB.
#[derive(Default)]
pub(super) struct Buffers {
    pub points: Vec<Vec<Point>>,
    pub bytes: Vec<Vec<u8>>,
}

impl Buffers {
    /// Keeps a scan's encoding buffer, as many as the scans in flight need.
    pub fn recycle(&mut self, bytes: Vec<u8>) {
        if self.bytes.len() <= IN_FLIGHT {
            self.bytes.push(bytes);
        }
    }

    /// Keeps a spent point buffer, as many as the scans in flight and the voxel map's queue
    /// need.
    pub fn recycle_points(&mut self, points: Vec<Point>) {
        if self.points.len() <= 2 * IN_FLIGHT {
            self.points.push(points);
        }
    }
}

/// What a scan needs no other scan for: its registered points, their encoded cloud, and its
/// own evidence for the grids.
pub(super) struct Prepared {
    /// The registered points, if an observer wants them (the voxel map has them).
    pub points: Option<Vec<Point>>,
    /// How many there are.
    pub count: usize,
    pub observation: Observation,
    /// Its own evidence for the 3D map, when there is one.
    pub observation3d: Option<Observation3d>,
    pub registered: Result<Vec<u8>>,
    /// The CRC of `registered`, if the log stores it uncompressed (see
    /// [`crate::mcap_io::LogWriter::write_owned`]).
    pub registered_crc: Option<crc32fast::Hasher>,
}

/// What [`prepare`] does with a scan's registered points: hands them to the voxel map as scan
/// `scan`, and keeps a copy if `keep`.
pub(super) struct ToVoxels {
    pub feed: VoxelFeed,
    pub scan: usize,
    pub keep: bool,
}

/// How [`prepare`] encodes the registered cloud: in `profile`, into `bytes` (reused), its CRC
/// taken if `hash`.
pub(super) struct Encoding {
    pub profile: Profile,
    pub bytes: Vec<u8>,
    pub hash: bool,
}

/// Registers `cloud` with `world_from_sensor`, encodes it, observes it for the grids (and the
/// 3D map, with `map3d`), and hands its points on to the voxel map.
pub(super) fn prepare(
    cloud: Pending,
    world_from_sensor: Isometry,
    world: &str,
    mapper: &MapperParams,
    map3d: Option<Map3dParams>,
    encoding: Encoding,
    voxels: ToVoxels,
) -> Prepared {
    let Encoding {
        profile,
        mut bytes,
        hash,
    } = encoding;
    let mut points = cloud.points;
    register(&mut points, &world_from_sensor);
    let sensor = Point3::from(world_from_sensor.translation.vector);
    let observation = mapper::observe(mapper, &points, &sensor);
    let observation3d = map3d.map(|p| p.observe(&points, &sensor));
    let message = pointcloud::xyzi_cloud(&points, world, cloud.stamp);
    bytes.clear();
    bytes.reserve_exact(points.len() * 16 + 256);
    let registered = profile.encode_into(&message, &mut bytes).map(|()| bytes);
    // While the encoding is in this core's cache.
    let registered_crc = match (&registered, hash) {
        (Ok(bytes), true) => {
            let mut crc = crc32fast::Hasher::new();
            crc.update(bytes);
            Some(crc)
        }
        _ => None,
    };
    let (count, kept) = (points.len(), voxels.keep.then(|| points.clone()));
    voxels.feed.add(voxels.scan, points, sensor.x, sensor.y);
    Prepared {
        points: kept,
        count,
        observation,
        observation3d,
        registered,
        registered_crc,
    }
}
