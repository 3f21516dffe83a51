//! Topic and frame names, in one place.

/// The LiDAR scans, `sensor_msgs/PointCloud2` in [`LIDAR_FRAME`].
pub const CLOUD_TOPIC: &str = "/kitti/velodyne_points";
/// The LiDAR pose in the world, `geometry_msgs/PoseStamped`.
pub const POSE_TOPIC: &str = "/kitti/pose";
/// The scans of a folder of PCD or PLY files, `sensor_msgs/PointCloud2` in [`SCAN_FRAME`].
pub const SCANS_CLOUD_TOPIC: &str = "/points";
/// Their sensor's pose in the world, `geometry_msgs/PoseStamped`, when the folder has poses.
pub const SCANS_POSE_TOPIC: &str = "/pose";
/// The frame of the scans of a folder of PCD or PLY files.
pub const SCAN_FRAME: &str = "lidar";
/// The scans of a KITTI raw drive, in [`VELO_FRAME`], named as kitti2bag names them.
pub const RAW_CLOUD_TOPIC: &str = "/kitti/velo/pointcloud";
/// Their Velodyne's pose in the world, from the GPS/IMU.
pub const RAW_POSE_TOPIC: &str = "/kitti/velo/pose";
/// A KITTI raw drive's GPS fixes, `sensor_msgs/NavSatFix` in [`IMU_FRAME`].
pub const GPS_FIX_TOPIC: &str = "/kitti/oxts/gps/fix";
/// Its IMU, `sensor_msgs/Imu` in [`IMU_FRAME`].
pub const IMU_TOPIC: &str = "/kitti/oxts/imu";
/// The Velodyne of a KITTI raw drive.
pub const VELO_FRAME: &str = "velo_link";
/// Its OXTS GPS/IMU: x forward, y left, z up.
pub const IMU_FRAME: &str = "imu_link";
/// Moving transforms, `tf2_msgs/TFMessage`.
pub const TF_TOPIC: &str = "/tf";
/// Fixed transforms, `tf2_msgs/TFMessage`.
pub const TF_STATIC_TOPIC: &str = "/tf_static";

/// The world frame: x forward, y left, z up at the start of the sequence.
pub const WORLD_FRAME: &str = "world";
/// The LiDAR frame of KITTI's Velodyne: x forward, y left, z up.
pub const LIDAR_FRAME: &str = "velodyne";
/// KITTI's left grey camera: x right, y down, z forward.
pub const CAMERA_FRAME: &str = "camera_0";

/// The prefix of every topic `process` adds.
pub const PROCESS_PREFIX: &str = "/scanmap/";
/// Each scan registered in the world frame, `sensor_msgs/PointCloud2`.
pub const POINTS_WORLD_TOPIC: &str = "/scanmap/points_world";
/// The prefix of every grid topic `process` adds.
pub const GRID_PREFIX: &str = "/scanmap/grid/";
/// Each scan's grid, `nav_msgs/OccupancyGrid`.
pub const GRID_SCAN_TOPIC: &str = "/scanmap/grid/scan";
/// The cumulative map, `nav_msgs/OccupancyGrid`.
pub const GRID_MAP_TOPIC: &str = "/scanmap/grid/map";
/// The sensor path so far, `nav_msgs/Path`.
pub const TRAJECTORY_TOPIC: &str = "/scanmap/trajectory";
/// The accumulated cloud, voxel-downsampled, `sensor_msgs/PointCloud2`.
pub const MAP_POINTS_TOPIC: &str = "/scanmap/map_points";
/// Each scan's pose and velocity from scan matching, `nav_msgs/Odometry`.
pub const ODOMETRY_TOPIC: &str = "/scanmap/odometry";
/// The 3D occupancy map, `octomap_msgs/Octomap` (a binary tree, as `octomap_server`'s).
pub const OCTOMAP_TOPIC: &str = "/scanmap/octomap";
/// The accepted loop closures, a line each, `visualization_msgs/MarkerArray`.
pub const LOOP_CLOSURES_TOPIC: &str = "/scanmap/loop_closures";
/// Scan matching's `world → sensor` transforms when the input has a `/tf` of its own,
/// `tf2_msgs/TFMessage`.
pub const SCANMAP_TF_TOPIC: &str = "/scanmap/tf";

/// The grid of the last `n` scans combined, `nav_msgs/OccupancyGrid`.
pub fn grid_window_topic(n: usize) -> String {
    GridKind::Window(n).topic()
}

/// The grids `process` writes, each on a topic of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum GridKind {
    /// Each scan's own grid, [`GRID_SCAN_TOPIC`].
    Scan,
    /// The last `n` scans combined, [`grid_window_topic`].
    Window(usize),
    /// The cumulative map, [`GRID_MAP_TOPIC`].
    Map,
}

impl GridKind {
    /// The last part of its topic: `scan`, `window_5`, `map`.
    ///
    /// ```
    /// use scanmap::names::GridKind;
    /// assert_eq!(GridKind::Window(5).name(), "window_5");
    /// assert_eq!(GridKind::of_topic("/scanmap/grid/window_5"), Some(GridKind::Window(5)));
    /// assert_eq!(GridKind::of_topic("/scanmap/grid/window_x"), None);
    /// ```
    pub fn name(&self) -> String {
        match self {
            GridKind::Scan => "scan".into(),
            GridKind::Window(n) => format!("window_{n}"),
            GridKind::Map => "map".into(),
        }
    }

    /// Its topic.
    pub fn topic(&self) -> String {
        format!("{GRID_PREFIX}{}", self.name())
    }

    /// The grid a `process` topic holds, if it is one.
    pub fn of_topic(topic: &str) -> Option<GridKind> {
        match topic.strip_prefix(GRID_PREFIX)? {
            "scan" => Some(GridKind::Scan),
            "map" => Some(GridKind::Map),
            name => Some(GridKind::Window(
                name.strip_prefix("window_")?.parse().ok()?,
            )),
        }
    }
}
