//! Topic and frame names, in one place.

/// The LiDAR scans, `sensor_msgs/PointCloud2` in [`LIDAR_FRAME`].
pub const CLOUD_TOPIC: &str = "/kitti/velodyne_points";
/// The LiDAR pose in the world, `geometry_msgs/PoseStamped`.
pub const POSE_TOPIC: &str = "/kitti/pose";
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

/// The grid of the last `n` scans combined, `nav_msgs/OccupancyGrid`.
pub fn grid_window_topic(n: usize) -> String {
    format!("/scanmap/grid/window_{n}")
}
