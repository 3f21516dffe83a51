//! `scanmap convert`: a dataset (a KITTI odometry sequence, a KITTI raw drive, or a folder of
//! PCD or PLY scans) into one ROS 2 MCAP log.
//!
//! Per scan, in this order and all at the scan's time: `/tf` (world → sensor), the pose, what
//! the dataset recorded beside the scan (a raw drive's GPS fix and IMU, at their own times),
//! then the cloud. A fixed transform (a KITTI sequence's velodyne → camera_0, a raw drive's
//! velo_link → imu_link) comes once, first, on `/tf_static`. A reader thread loads and encodes
//! the next scans while the writer compresses.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Instant;

use crate::cloud_file;
use crate::error::{Error, Result};
use crate::kitti::{self, ScanFile, Sequence};
use crate::kitti_raw::RawDrive;
use crate::math::Isometry;
use crate::mcap_io::{LogWriter, WriterParams};
use crate::names::{
    CAMERA_FRAME, CLOUD_TOPIC, GPS_FIX_TOPIC, IMU_FRAME, IMU_TOPIC, LIDAR_FRAME, POSE_TOPIC,
    RAW_CLOUD_TOPIC, RAW_POSE_TOPIC, SCAN_FRAME, SCANS_CLOUD_TOPIC, SCANS_POSE_TOPIC,
    TF_STATIC_TOPIC, TF_TOPIC, WORLD_FRAME,
};
use crate::pointcloud;
use crate::ros2::{
    self, Header, Imu, NavSatFix, NavSatStatus, PointCloud2, PoseStamped, TFMessage, Time,
    TransformStamped,
};
use crate::scan_folder::ScanFolder;

/// What `convert` reads: scans in order, each with a time and perhaps a pose.
pub trait Dataset: Sync {
    /// The number of scans.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Seconds from the start of scan `index`.
    fn time_of(&self, index: usize) -> f64;
    /// The log time of scan `index` in ns, for a log that starts at `start_ns`: start plus
    /// [`time_of`](Self::time_of), for a dataset whose times are relative.
    fn time_ns(&self, index: usize, start_ns: u64) -> u64 {
        start_ns.saturating_add((self.time_of(index) * 1e9).round() as u64)
    }
    /// The sensor's pose in the world at scan `index`, if the dataset has poses.
    fn world_from_sensor(&self, index: usize) -> Option<Isometry>;
    /// Scan `index` read and encoded as a PointCloud2 at `stamp`.
    fn encode(&self, index: usize, stamp: Time) -> Result<EncodedScan>;
    /// The cloud topic, the pose topic and the sensor frame.
    fn names(&self) -> (&'static str, &'static str, &'static str);
    /// A transform written once on `/tf_static` first: parent, child, `parent_from_child`.
    fn fixed(&self) -> Option<(&'static str, &'static str, Isometry)>;
    /// What was missing and replaced by a default.
    fn warnings(&self) -> &[String];
    /// The topics the dataset records beside its scans, and their types.
    fn beside(&self) -> &'static [(&'static str, Beside)] {
        &[]
    }
    /// What it recorded beside scan `index`: per topic of [`beside`](Self::beside), by its
    /// place there, a message (log time in ns, CDR).
    fn beside_messages(&self, _index: usize) -> Result<Vec<(usize, u64, Vec<u8>)>> {
        Ok(Vec::new())
    }
}

/// A type of message recorded beside the scans.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Beside {
    /// `sensor_msgs/NavSatFix`.
    NavSatFix,
    /// `sensor_msgs/Imu`.
    Imu,
}

impl Dataset for Sequence {
    fn len(&self) -> usize {
        self.scans.len()
    }

    fn time_of(&self, index: usize) -> f64 {
        Sequence::time_of(self, self.scans[index].frame)
    }

    fn world_from_sensor(&self, index: usize) -> Option<Isometry> {
        self.world_from_lidar(self.scans[index].frame)
    }

    fn encode(&self, index: usize, stamp: Time) -> Result<EncodedScan> {
        let scan = read_and_encode(&self.scans[index], stamp, LIDAR_FRAME)?;
        Ok(EncodedScan { index, ..scan })
    }

    fn names(&self) -> (&'static str, &'static str, &'static str) {
        (CLOUD_TOPIC, POSE_TOPIC, LIDAR_FRAME)
    }

    fn fixed(&self) -> Option<(&'static str, &'static str, Isometry)> {
        Some((LIDAR_FRAME, CAMERA_FRAME, self.cam0_from_lidar.inverse()))
    }

    fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

impl Dataset for ScanFolder {
    fn len(&self) -> usize {
        self.files.len()
    }

    fn time_of(&self, index: usize) -> f64 {
        self.times[index]
    }

    fn world_from_sensor(&self, index: usize) -> Option<Isometry> {
        Some(self.poses.as_ref()?[index])
    }

    fn encode(&self, index: usize, stamp: Time) -> Result<EncodedScan> {
        let cloud = cloud_file::read(&self.files[index])?;
        let message = cloud.message(Header {
            stamp,
            frame_id: SCAN_FRAME.into(),
        });
        Ok(EncodedScan {
            index,
            points: cloud.width * cloud.height,
            bytes: cloud.data.len(),
            cloud_cdr: ros2::cdr::encode_with_capacity(&message, cloud.data.len() + 256)?,
            beside: Vec::new(),
        })
    }

    fn names(&self) -> (&'static str, &'static str, &'static str) {
        (SCANS_CLOUD_TOPIC, SCANS_POSE_TOPIC, SCAN_FRAME)
    }

    fn fixed(&self) -> Option<(&'static str, &'static str, Isometry)> {
        None
    }

    fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

impl Dataset for RawDrive {
    fn len(&self) -> usize {
        self.scans.len()
    }

    fn time_of(&self, index: usize) -> f64 {
        self.scan_times_ns[index].saturating_sub(self.scan_times_ns[0]) as f64 * 1e-9
    }

    /// The drive's own times, to the nanosecond, whatever the start.
    fn time_ns(&self, index: usize, _start_ns: u64) -> u64 {
        self.scan_times_ns[index]
    }

    fn world_from_sensor(&self, index: usize) -> Option<Isometry> {
        Some(self.world_from_velo[index])
    }

    fn encode(&self, index: usize, stamp: Time) -> Result<EncodedScan> {
        let file = ScanFile {
            frame: index,
            path: self.scans[index].clone(),
        };
        let scan = read_and_encode(&file, stamp, crate::names::VELO_FRAME)?;
        Ok(EncodedScan { index, ..scan })
    }

    fn names(&self) -> (&'static str, &'static str, &'static str) {
        (RAW_CLOUD_TOPIC, RAW_POSE_TOPIC, crate::names::VELO_FRAME)
    }

    fn fixed(&self) -> Option<(&'static str, &'static str, Isometry)> {
        Some((crate::names::VELO_FRAME, IMU_FRAME, self.velo_from_imu))
    }

    fn warnings(&self) -> &[String] {
        &[]
    }

    fn beside(&self) -> &'static [(&'static str, Beside)] {
        &[(GPS_FIX_TOPIC, Beside::NavSatFix), (IMU_TOPIC, Beside::Imu)]
    }

    /// The OXTS record of the scan as kitti2bag writes it: a GPS fix (status fix, GPS, the
    /// position accuracy as east and north variance) and the IMU's orientation in the
    /// East-North-Up world, angular rate and acceleration in its own frame.
    fn beside_messages(&self, index: usize) -> Result<Vec<(usize, u64, Vec<u8>)>> {
        let (record, time_ns) = (&self.oxts[index], self.oxts_times_ns[index]);
        let header = Header {
            stamp: Time::from_nanos(time_ns),
            frame_id: IMU_FRAME.into(),
        };
        let variance = record.pos_accuracy * record.pos_accuracy;
        let fix = NavSatFix {
            header: header.clone(),
            status: NavSatStatus {
                status: 0,
                service: 1,
            },
            latitude: record.lat,
            longitude: record.lon,
            altitude: record.alt,
            position_covariance: [variance, 0.0, 0.0, 0.0, variance, 0.0, 0.0, 0.0, 0.0],
            position_covariance_type: 1,
        };
        let vector = |v: [f64; 3]| ros2::Vector3 {
            x: v[0],
            y: v[1],
            z: v[2],
        };
        let q = record.orientation();
        let imu = Imu {
            header,
            orientation: ros2::Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
            orientation_covariance: [0.0; 9],
            angular_velocity: vector(record.rate_flu),
            angular_velocity_covariance: [0.0; 9],
            linear_acceleration: vector(record.accel_flu),
            linear_acceleration_covariance: [0.0; 9],
        };
        Ok(vec![
            (0, time_ns, ros2::cdr::encode(&fix)?),
            (1, time_ns, ros2::cdr::encode(&imu)?),
        ])
    }
}

/// What `convert` does beyond the defaults.
#[derive(Debug, Clone, Default)]
pub struct ConvertParams {
    /// Chunking and compression of the output.
    pub writer: WriterParams,
    /// Time of frame 0, in nanoseconds since the epoch. Default 0, so output is deterministic.
    pub start_time_ns: u64,
}

/// What a conversion did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ConvertSummary {
    /// The log written.
    pub output: PathBuf,
    /// Scans converted.
    pub scans: usize,
    /// Points in all scans.
    pub points: u64,
    /// Bytes of scan data read.
    pub input_bytes: u64,
    /// Size of the log.
    pub output_bytes: u64,
    /// Wall time.
    pub seconds: f64,
    /// Scan data read per second, in MB (10⁶ bytes).
    pub mb_per_s: f64,
    /// What was missing from the sequence and replaced by a default.
    pub warnings: Vec<String>,
}

/// One scan read and encoded, ready to write.
pub struct EncodedScan {
    /// Its place in the dataset.
    pub index: usize,
    /// Its points.
    pub points: usize,
    /// The bytes of points read.
    pub bytes: usize,
    /// The PointCloud2, CDR-encoded.
    pub cloud_cdr: Vec<u8>,
    /// What the dataset recorded beside the scan (see [`Dataset::beside_messages`]).
    pub beside: Vec<(usize, u64, Vec<u8>)>,
}

/// A KITTI scan's bytes as a PointCloud2 in `frame`, CDR-encoded: the point data is the `.bin`
/// file's bytes unchanged.
pub fn encode_kitti_cloud(bytes: &[u8], stamp: Time, frame: &str) -> Result<Vec<u8>> {
    let points = bytes.len() / kitti::POINT_BYTES;
    let is_dense = kitti::scan_points(bytes).all(|p| p.iter().all(|v| v.is_finite()));
    let cloud = PointCloud2 {
        header: Header {
            stamp,
            frame_id: frame.into(),
        },
        height: 1,
        width: points as u32,
        fields: pointcloud::xyzi_fields(),
        is_bigendian: false,
        point_step: kitti::POINT_BYTES as u32,
        row_step: bytes.len() as u32,
        data: bytes,
        is_dense,
    };
    ros2::cdr::encode_with_capacity(&cloud, bytes.len() + 256)
}

fn read_and_encode(scan: &ScanFile, stamp: Time, frame: &str) -> Result<EncodedScan> {
    let size = std::fs::metadata(&scan.path)
        .map_err(|e| Error::io(&scan.path, e))?
        .len();
    if size > u64::from(u32::MAX) {
        return Err(Error::Dataset {
            path: scan.path.clone(),
            message: format!("{size} bytes is more than a PointCloud2 can hold (4 GiB)"),
        });
    }
    let bytes = std::fs::read(&scan.path).map_err(|e| Error::io(&scan.path, e))?;
    let points = kitti::check_scan(&bytes, &scan.path)?;
    let times_path = kitti::point_times_path(scan).filter(|p| p.is_file());
    let cloud_cdr = match times_path {
        Some(path) => {
            let times = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
            if times.len() != points * 4 {
                return Err(Error::Dataset {
                    path,
                    message: format!(
                        "{} bytes of float32 times for the {points} points of {}",
                        times.len(),
                        scan.path.display()
                    ),
                });
            }
            encode_timed_cloud(&bytes, &times, stamp, frame)?
        }
        None => encode_kitti_cloud(&bytes, stamp, frame)?,
    };
    Ok(EncodedScan {
        index: 0,
        points,
        bytes: points * kitti::POINT_BYTES,
        cloud_cdr,
        beside: Vec::new(),
    })
}

/// A KITTI scan with per-point times as a PointCloud2: x, y, z, intensity and `time` (float32
/// seconds after the stamp, the Velodyne driver's field), 20 bytes a point.
fn encode_timed_cloud(bytes: &[u8], times: &[u8], stamp: Time, frame: &str) -> Result<Vec<u8>> {
    let mut data = Vec::with_capacity(bytes.len() / 4 * 5);
    for (point, time) in bytes
        .chunks_exact(kitti::POINT_BYTES)
        .zip(times.chunks_exact(4))
    {
        data.extend_from_slice(point);
        data.extend_from_slice(time);
    }
    let mut fields = pointcloud::xyzi_fields();
    fields.push(ros2::PointField {
        name: "time".into(),
        offset: 16,
        datatype: ros2::datatype::FLOAT32,
        count: 1,
    });
    let cloud = PointCloud2 {
        header: Header {
            stamp,
            frame_id: frame.into(),
        },
        height: 1,
        width: (bytes.len() / kitti::POINT_BYTES) as u32,
        fields,
        is_bigendian: false,
        point_step: 20,
        row_step: data.len() as u32,
        data: &data,
        is_dense: kitti::scan_points(bytes).all(|p| p.iter().all(|v| v.is_finite())),
    };
    ros2::cdr::encode_with_capacity(&cloud, data.len() + 256)
}

/// The log time of scan `index`, in nanoseconds.
fn scan_time_ns(data: &dyn Dataset, start_ns: u64, index: usize) -> u64 {
    data.time_ns(index, start_ns)
}

fn transform_stamped(
    parent: &str,
    child: &str,
    stamp: Time,
    parent_from_child: &Isometry,
) -> TransformStamped {
    TransformStamped {
        header: Header {
            stamp,
            frame_id: parent.into(),
        },
        child_frame_id: child.into(),
        transform: parent_from_child.into(),
    }
}

/// Channel ids of the converter's topics.
struct Channels {
    cloud: u16,
    tf: u16,
    tf_static: Option<u16>,
    pose: u16,
    /// By the place of its topic in [`Dataset::beside`].
    beside: Vec<u16>,
}

impl Channels {
    fn add(log: &mut LogWriter, data: &dyn Dataset) -> Result<Channels> {
        let (cloud, pose, _) = data.names();
        Ok(Channels {
            tf_static: match data.fixed() {
                Some(_) => Some(log.add_channel::<TFMessage>(TF_STATIC_TOPIC)?),
                None => None,
            },
            tf: log.add_channel::<TFMessage>(TF_TOPIC)?,
            pose: log.add_channel::<PoseStamped>(pose)?,
            beside: data
                .beside()
                .iter()
                .map(|(topic, kind)| match kind {
                    Beside::NavSatFix => log.add_channel::<NavSatFix>(topic),
                    Beside::Imu => log.add_channel::<Imu>(topic),
                })
                .collect::<Result<_>>()?,
            cloud: log.add_channel::<PointCloud2>(cloud)?,
        })
    }
}

/// Converts `data` to a ROS 2 MCAP log at `output`, calling `progress` with the number of
/// scans written so far.
pub fn convert(
    data: &dyn Dataset,
    output: &Path,
    params: &ConvertParams,
    progress: &mut dyn FnMut(usize),
) -> Result<ConvertSummary> {
    let started = Instant::now();
    let mut log = LogWriter::create(output, &params.writer)?;
    let channels = Channels::add(&mut log, data)?;
    let start_ns = params.start_time_ns;

    let first_ns = scan_time_ns(data, start_ns, 0);
    if let (Some(channel), Some((parent, child, parent_from_child))) =
        (channels.tf_static, data.fixed())
    {
        let tf_static = TFMessage {
            transforms: vec![transform_stamped(
                parent,
                child,
                Time::from_nanos(first_ns),
                &parent_from_child,
            )],
        };
        log.write_message(channel, first_ns, &tf_static)?;
    }

    let (sender, receiver) = mpsc::sync_channel::<Result<EncodedScan>>(4);
    let mut points = 0u64;
    let mut input_bytes = 0u64;
    std::thread::scope(|scope| -> Result<()> {
        scope.spawn(move || {
            for index in 0..data.len() {
                let stamp = Time::from_nanos(scan_time_ns(data, start_ns, index));
                let encoded = data.encode(index, stamp).and_then(|scan| {
                    let beside = data.beside_messages(index)?;
                    Ok(EncodedScan { beside, ..scan })
                });
                let failed = encoded.is_err();
                if sender.send(encoded).is_err() || failed {
                    break;
                }
            }
        });
        for (done, encoded) in receiver.iter().enumerate() {
            crate::interrupt::check()?;
            let scan = encoded?;
            write_scan(&mut log, &channels, data, start_ns, &scan)?;
            points += scan.points as u64;
            input_bytes += scan.bytes as u64;
            progress(done + 1);
        }
        Ok(())
    })?;

    let output_bytes = log.finish()?;
    let seconds = started.elapsed().as_secs_f64();
    Ok(ConvertSummary {
        output: output.to_path_buf(),
        scans: data.len(),
        points,
        input_bytes,
        output_bytes,
        seconds,
        mb_per_s: input_bytes as f64 / 1e6 / seconds.max(1e-9),
        warnings: data.warnings().to_vec(),
    })
}

fn write_scan(
    log: &mut LogWriter,
    channels: &Channels,
    data: &dyn Dataset,
    start_ns: u64,
    scan: &EncodedScan,
) -> Result<()> {
    let time_ns = scan_time_ns(data, start_ns, scan.index);
    let stamp = Time::from_nanos(time_ns);
    if let Some(world_from_sensor) = data.world_from_sensor(scan.index) {
        let (_, _, frame) = data.names();
        let tf = TFMessage {
            transforms: vec![transform_stamped(
                WORLD_FRAME,
                frame,
                stamp,
                &world_from_sensor,
            )],
        };
        log.write_message(channels.tf, time_ns, &tf)?;
        let pose = PoseStamped {
            header: Header {
                stamp,
                frame_id: WORLD_FRAME.into(),
            },
            pose: (&world_from_sensor).into(),
        };
        log.write_message(channels.pose, time_ns, &pose)?;
    }
    for (topic, at_ns, data) in &scan.beside {
        log.write(channels.beside[*topic], *at_ns, data)?;
    }
    log.write(channels.cloud, time_ns, &scan.cloud_cdr)
}
