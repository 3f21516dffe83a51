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
