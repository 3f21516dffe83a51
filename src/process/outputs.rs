//! What `process` adds to the log: the channels of its topics, and every write to them, with
//! the pictures and the observer beside them.

use std::collections::BTreeMap;
use std::path::PathBuf;

use super::Observer;
use super::odometry_poses::Matched;
use super::pictures::PictureDir;
use crate::cloud_file::CloudWriter;
use crate::error::Result;
use crate::grid::mapper::{Mapper, ScanGrids};
use crate::grid::{Bands, GridWindow};
use crate::map3d::Map3d;
use crate::math::Isometry;
use crate::mcap_io::LogWriter;
use crate::names::{self, GridKind};
use crate::octomap;
use crate::png::TopView;
use crate::pointcloud::{self, Point};
use crate::profile::Profile;
use crate::ros2::markers::{
    ColorRGBA, LINE_LIST, Marker, MarkerArray, Ros1Marker, Ros1MarkerArray,
};
use crate::ros2::{
    self, Header, OccupancyGrid, Octomap, Odometry, Path as PathMsg, PointCloud2, PoseStamped,
    PoseWithCovariance, TFMessage, Time, TransformStamped, Twist, TwistWithCovariance,
};

/// A 6×6 covariance with only `-1` first: unknown, as ROS messages mark it.
const UNKNOWN: ros2::Covariance = {
    let mut c = [0.0; 36];
    c[0] = -1.0;
    c
};

/// The Odometry message of a matched scan: its pose with the fit's covariance (unknown for a
/// scan that kept its prediction), and its velocity since the last scan, in the sensor frame
/// (covariance unknown).
fn odometry_message(header: Header, frame: &str, pose: &Isometry, matched: &Matched) -> Odometry {
    let (linear, angular) = matched.velocity.unwrap_or_default();
    let vector = |v: [f64; 3]| ros2::Vector3 {
        x: v[0],
        y: v[1],
        z: v[2],
    };
    Odometry {
        header,
        child_frame_id: frame.to_string(),
        pose: PoseWithCovariance {
            pose: pose.into(),
            covariance: matched.estimate.covariance.unwrap_or(UNKNOWN),
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: vector(linear),
                angular: vector(angular),
            },
            covariance: UNKNOWN,
        },
    }
}

/// The markers of the loop closures `lines`: a green line each, 0.3 m wide, in `world`.
fn closure_markers(world: &str, stamp: Time, lines: &[[[f64; 3]; 2]]) -> MarkerArray {
    let point = |p: &[f64; 3]| ros2::Point {
        x: p[0],
        y: p[1],
        z: p[2],
    };
    let markers = lines
        .iter()
        .enumerate()
        .map(|(k, [a, b])| Marker {
            header: Header {
                stamp,
                frame_id: world.to_string(),
            },
            ns: "loop_closures".into(),
            id: k as i32,
            kind: LINE_LIST,
            pose: (&Isometry::identity()).into(),
            scale: ros2::Vector3 {
                x: 0.3,
                y: 0.0,
                z: 0.0,
            },
            color: ColorRGBA {
                r: 0.1,
                g: 0.9,
                b: 0.2,
                a: 1.0,
            },
            points: vec![point(a), point(b)],
            ..Marker::default()
        })
        .collect();
    MarkerArray { markers }
}

/// When a scan was: its index among the clouds, log time and stamp.
#[derive(Debug, Clone, Copy)]
pub(super) struct ScanTime {
    pub index: usize,
    pub log_time: u64,
    pub stamp: Time,
}

/// Output channel ids of the added topics.
struct Channels {
    points_world: u16,
    grids: BTreeMap<GridKind, u16>,
    trajectory: u16,
    map_points: u16,
    /// Odometry and its TF, once a scan is posed by scan matching.
    odometry: Option<(u16, u16)>,
    /// The 3D map, once published.
    octomap: Option<u16>,
}

/// The added topics of the log being written, and who else sees what goes on them.
pub(super) struct Outputs<'p> {
    pub log: LogWriter,
    channels: Channels,
    pictures: Option<PictureDir>,
    top_view: Option<TopView>,
    /// `--map-out`: every voxel map point, as a PLY or PCD file.
    map_file: Option<CloudWriter>,
    pub observer: Option<&'p mut dyn Observer>,
    /// Messages added so far.
    pub added: u64,
    /// Where scan matching's TF goes: `/tf`, unless the input has it.
    tf_topic: &'static str,
}

impl<'p> Outputs<'p> {
    /// Adds the channels of `process`'s topics to `log` (windows of the sizes `windows`, the
    /// positive ones, each once, by size).
    pub fn new(
        mut log: LogWriter,
        windows: &[usize],
        pictures: Option<PictureDir>,
        resolution: f64,
        observer: Option<&'p mut dyn Observer>,
    ) -> Result<Self> {
        let mut sizes: Vec<usize> = windows.iter().copied().filter(|&n| n > 0).collect();
        sizes.sort_unstable();
        sizes.dedup();
        let points_world = log.add_channel::<PointCloud2>(names::POINTS_WORLD_TOPIC)?;
        let mut grids = BTreeMap::new();
        let kinds = std::iter::once(GridKind::Scan)
            .chain(sizes.into_iter().map(GridKind::Window))
            .chain([GridKind::Map]);
        for kind in kinds {
            grids.insert(kind, log.add_channel::<OccupancyGrid>(&kind.topic())?);
        }
        let channels = Channels {
            points_world,
            grids,
            trajectory: log.add_channel::<PathMsg>(names::TRAJECTORY_TOPIC)?,
            map_points: log.add_channel::<PointCloud2>(names::MAP_POINTS_TOPIC)?,
            odometry: None,
            octomap: None,
        };
        let top_view = pictures.as_ref().map(|_| TopView::new(resolution));
        Ok(Outputs {
            log,
            channels,
            pictures,
            top_view,
            map_file: None,
            observer,
            added: 0,
            tf_topic: names::TF_TOPIC,
        })
    }

    /// Writes every voxel map point into `file` too.
    pub fn write_map_file(&mut self, file: CloudWriter) {
        self.map_file = Some(file);
    }

    /// Puts the map file, if any, in place, its points in `world`.
    pub fn finish_map_file(&mut self, world: &str) -> Result<()> {
        self.map_file.take().map_or(Ok(()), |f| f.finish(world))
    }

    /// Puts scan matching's TF on [`names::SCANMAP_TF_TOPIC`]: the input has `/tf` of its own.
    pub fn keep_off_tf(&mut self) {
        self.tf_topic = names::SCANMAP_TF_TOPIC;
    }

    /// Writes the Odometry message of a scan posed by scan matching in `world`, and its
    /// `world → frame` transform; with `map` (the corrected frame above `world` and
    /// `map_from_world`), the transforms are `map → world → frame`.
    pub fn odometry(
        &mut self,
        at: &ScanTime,
        world: &str,
        frame: &str,
        matched: &Matched,
        map: Option<(&str, Isometry)>,
    ) -> Result<()> {
        let (odometry, tf) = match self.channels.odometry {
            Some(ids) => ids,
            None => {
                let ids = (
                    self.log.add_channel::<Odometry>(names::ODOMETRY_TOPIC)?,
                    self.log.add_channel::<TFMessage>(self.tf_topic)?,
                );
                self.channels.odometry = Some(ids);
                ids
            }
        };
        let header = |frame_id: &str| Header {
            stamp: at.stamp,
            frame_id: frame_id.to_string(),
        };
        let pose = &matched.estimate.pose;
        let message = odometry_message(header(world), frame, pose, matched);
        self.log.write_message(odometry, at.log_time, &message)?;
        let mut transforms = Vec::with_capacity(2);
        if let Some((map, map_from_odom)) = map {
            transforms.push(TransformStamped {
                header: header(map),
                child_frame_id: world.to_string(),
                transform: (&map_from_odom).into(),
            });
        }
        transforms.push(TransformStamped {
            header: header(world),
            child_frame_id: frame.to_string(),
            transform: pose.into(),
        });
        let transform = TFMessage { transforms };
        self.log.write_message(tf, at.log_time, &transform)?;
        self.added += 2;
        Ok(())
    }

    /// Publishes the 3D map on `/scanmap/octomap` as a binary OctoMap tree at the time of scan
    /// `at`, and shows its occupied voxels to the observer. Returns the tree.
    pub fn octomap(&mut self, at: &ScanTime, world: &str, map: &Map3d) -> Result<octomap::Stream> {
        if let Some(observer) = self.observer.as_deref_mut() {
            let voxel = map.params().voxel;
            observer.voxels(
                at.index,
                at.stamp.to_nanos(),
                &map.occupied_centres(),
                voxel,
            )?;
        }
        let mut stream = map.stream();
        let message = Octomap {
            header: Header {
                stamp: at.stamp,
                frame_id: world.to_string(),
            },
            binary: true,
            id: octomap::TREE_ID.to_string(),
            resolution: stream.resolution,
            data: std::mem::take(&mut stream.data),
        };
        let id = match self.channels.octomap {
            Some(id) => id,
            None => *self
                .channels
                .octomap
                .insert(self.log.add_channel::<Octomap>(names::OCTOMAP_TOPIC)?),
        };
        self.log.write_message(id, at.log_time, &message)?;
        stream.data = message.data;
        self.added += 1;
        Ok(stream)
    }

    /// Writes the accepted loop closures on `/scanmap/loop_closures`, a line each between the
    /// two places, in `world`, at the time of scan `at`.
    pub fn loop_closures(
        &mut self,
        at: &ScanTime,
        world: &str,
        lines: &[[[f64; 3]; 2]],
    ) -> Result<()> {
        if let Some(observer) = self.observer.as_deref_mut() {
            observer.loop_closures(at.stamp.to_nanos(), lines)?;
        }
        let markers = closure_markers(world, at.stamp, lines);
        let data = match self.log.profile() {
            Profile::Ros2 => {
                let id = self
                    .log
                    .add_channel::<MarkerArray>(names::LOOP_CLOSURES_TOPIC)?;
                (id, self.log.profile().encode(&markers)?)
            }
            Profile::Ros1 => {
                let ros1 = Ros1MarkerArray {
                    markers: markers.markers.iter().map(Ros1Marker::from).collect(),
                };
                let id = self
                    .log
                    .add_channel::<Ros1MarkerArray>(names::LOOP_CLOSURES_TOPIC)?;
                (id, self.log.profile().encode(&ros1)?)
            }
        };
        self.log.write(data.0, at.log_time, &data.1)?;
        self.added += 1;
        Ok(())
    }

    /// Writes a grid message (and its picture) at the time of scan `at`.
    fn grid(
        &mut self,
        kind: GridKind,
        at: &ScanTime,
        world: &str,
        window: &GridWindow,
        cells: &[i8],
    ) -> Result<()> {
        if let Some(pictures) = &mut self.pictures {
            pictures.grid(&picture_name(kind, at.index), window, cells)?;
        }
        if let Some(observer) = self.observer.as_deref_mut() {
            observer.grid(at.index, at.stamp.to_nanos(), kind, window, cells)?;
        }
        self.write_grid(kind, at, world, window, &mut |out| out(cells))
    }

    /// Writes a grid message of `window`, whose cells `cells` hands over in row-major bands:
    /// encoded as they come, never copied whole.
    fn write_grid(
        &mut self,
        kind: GridKind,
        at: &ScanTime,
        world: &str,
        window: &GridWindow,
        cells: &mut dyn FnMut(&mut Bands<'_>) -> std::io::Result<()>,
    ) -> Result<()> {
        let head = grid_head(self.log.profile(), window, world, at.stamp)?;
        let channel = self.channels.grids[&kind];
        self.log.write_with(
            channel,
            at.log_time,
            head.len() + window.len(),
            &mut |out| {
                out.write_all(&head)?;
                cells(&mut |band| out.write_all(bytemuck::cast_slice(band)))
            },
        )?;
        self.added += 1;
        Ok(())
    }

    /// Writes a scan's registered cloud (its encoding, and CRC if the log is uncompressed) and
    /// its grids.
    pub fn scan(
        &mut self,
        at: &ScanTime,
        world: &str,
        registered: Vec<u8>,
        crc: Option<crc32fast::Hasher>,
        grids: ScanGrids,
    ) -> Result<()> {
        self.log
            .write_owned(self.channels.points_world, at.log_time, registered, crc)?;
        self.added += 1;
        let (window, cells) = grids.scan;
        self.grid(GridKind::Scan, at, world, &window, &cells)?;
        for (n, cells) in grids.windows {
            self.grid(GridKind::Window(n), at, world, &window, &cells)?;
        }
        Ok(())
    }

    /// Publishes voxel map points on `/scanmap/map_points` (and adds them to the top view).
    pub fn map_points(&mut self, at: &ScanTime, world: &str, points: &[Point]) -> Result<()> {
        if let Some(view) = &mut self.top_view {
            view.add(points);
        }
        if let Some(file) = &mut self.map_file {
            file.add(points)?;
        }
        if let Some(observer) = self.observer.as_deref_mut() {
            observer.map_points(at.index, at.stamp.to_nanos(), points)?;
        }
        let cloud = pointcloud::xyzi_cloud(points, world, at.stamp);
        let profile = self.log.profile();
        let data = profile.encode_with_capacity(&cloud, points.len() * 16 + 256)?;
        self.log
            .write(self.channels.map_points, at.log_time, &data)?;
        self.added += 1;
        Ok(())
    }

    /// Publishes the map (if there is one) and the trajectory so far at the time of scan `at`.
    pub fn map(
        &mut self,
        at: &ScanTime,
        world: &str,
        mapper: &Mapper,
        trajectory: &[PoseStamped],
    ) -> Result<()> {
        if let Some(window) = mapper.map_window() {
            if self.pictures.is_some() || self.observer.is_some() {
                let (_, cells) = mapper.map().expect("a map with a window has cells");
                self.grid(GridKind::Map, at, world, &window, &cells)?;
            } else {
                // The largest message of a long drive: made as it is written.
                self.write_grid(GridKind::Map, at, world, &window, &mut |out| {
                    mapper.map_cells(&window, out)
                })?;
            }
        }
        let path = PathMsg {
            header: Header {
                stamp: at.stamp,
                frame_id: world.into(),
            },
            poses: trajectory.to_vec(),
        };
        self.log
            .write_message(self.channels.trajectory, at.log_time, &path)?;
        self.added += 1;
        Ok(())
    }

    /// The final map's pictures (and the top view of the map cloud), if pictures are written.
    pub fn final_pictures(&mut self, map: Option<(GridWindow, Vec<i8>)>) -> Result<()> {
        if let (Some(pictures), Some((window, cells))) = (&mut self.pictures, map) {
            pictures.final_map(&window, &cells)?;
            if let Some(view) = &self.top_view {
                pictures.top_down(&window, view)?;
            }
        }
        Ok(())
    }

    /// Finishes the log and puts the pictures in place: the log's size, the picture files
    /// written and where they are.
    pub fn finish(self) -> Result<(u64, usize, Option<PathBuf>)> {
        let bytes = self.log.finish()?;
        let pictures = self.pictures.as_ref().map_or(0, |p| p.written());
        let dir = self.pictures.map(|p| p.commit()).transpose()?;
        Ok((bytes, pictures, dir))
    }
}

/// The encoding of an `OccupancyGrid` of `window` in `profile`, up to its cells: it ends with
/// their count.
fn grid_head(profile: Profile, window: &GridWindow, world: &str, stamp: Time) -> Result<Vec<u8>> {
    let mut head = profile.encode(&window.to_message(Vec::new(), world, stamp))?;
    // An empty sequence ends the encoding with its count (aligned, in CDR), and nothing after.
    head.truncate(head.len() - 4);
    let count = u32::try_from(window.len()).expect("a grid's cells are counted in 32 bits");
    head.extend_from_slice(&count.to_le_bytes());
    Ok(head)
}

/// A picture file name for a grid and scan: the window of 5 at scan 12 →
/// `grid_window_5_000012`.
fn picture_name(kind: GridKind, scan: usize) -> String {
    format!("grid_{}_{scan:06}", kind.name())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_head_and_its_cells_are_the_encoded_message() {
        let stamp = Time {
            sec: 12,
            nanosec: 345,
        };
        for profile in [Profile::Ros2, Profile::Ros1] {
            for (width, world) in [(1, "odom"), (7, "world"), (400, "a_longer_frame_name")] {
                let window = GridWindow::spanning((-3, 5), (width - 4, 9), 0.2);
                let cells: Vec<i8> = (0..window.len()).map(|k| (k % 101) as i8).collect();
                let mut pieces = grid_head(profile, &window, world, stamp).unwrap();
                pieces.extend(cells.iter().map(|&c| c as u8));
                let whole = profile.encode(&window.to_message(cells, world, stamp));
                assert_eq!(
                    pieces,
                    whole.unwrap(),
                    "{profile:?}: {width} × 5 in {world}"
                );
            }
        }
    }

    #[test]
    fn picture_names_follow_topics() {
        assert_eq!(
            picture_name(GridKind::Window(5), 12),
            "grid_window_5_000012"
        );
        assert_eq!(picture_name(GridKind::Scan, 0), "grid_scan_000000");
    }
}
