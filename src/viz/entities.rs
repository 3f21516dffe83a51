//! Every entity path, timeline and colour scanmap logs to Rerun, in one place.

use crate::names::GridKind;

/// The scan index timeline: 0 for the first cloud.
pub const SCAN_TIMELINE: &str = "scan";
/// The log-time timeline, ns since the epoch (the stamps of the clouds).
pub const TIME_TIMELINE: &str = "time";

/// The world frame: z up, static view coordinates.
pub const WORLD: &str = "world";
/// The sensor pose, a transform per scan; fixed frames (cameras) hang below it.
pub const SENSOR: &str = "world/sensor";
/// The current scan in the world.
pub const SCAN_POINTS: &str = "world/scan";
/// The path so far: one child entity per stretch of [`TRAJECTORY_EVERY`] scans, so that all
/// stay shown and a recording grows linearly with the log.
pub const TRAJECTORY: &str = "world/trajectory";
/// The path since the last stretch, to the current pose.
pub const TRAJECTORY_RECENT: &str = "world/trajectory/recent";
/// The path scan matching estimated (`/scanmap/odometry`), when the log's TF gives another: in
/// stretches like [`TRAJECTORY`], starting where TF's path starts.
pub const ODOMETRY_PATH: &str = "world/odometry_path";
/// The accepted loop closures, a line each between the two places (`/scanmap/loop_closures`).
pub const LOOP_CLOSURES: &str = "world/loop_closures";
/// Grids placed in the world, one entity per grid topic (`grid/scan`, `grid/window_5`, …).
pub const GRIDS: &str = "world/grid";
/// The voxel map cloud, one child entity per increment.
pub const MAP_POINTS: &str = "world/map_points";
/// The 3D map's occupied voxels (`/scanmap/octomap`, or the map `process --rerun` builds),
/// the latest map only.
pub const VOXELS: &str = "world/voxels";
/// The cumulative map as an image, north up, for the 2D view.
pub const MAP_IMAGE: &str = "map";
/// Frames and fixed transforms, as text.
pub const CALIBRATION: &str = "calibration";

/// The entity of a `process` grid: the window of 5 → `world/grid/window_5`.
pub fn grid_entity(kind: GridKind) -> String {
    format!("{GRIDS}/{}", kind.name())
}

/// The entity of the `k`-th stretch of the path.
pub fn trajectory_entity(k: usize) -> String {
    stretch_entity(TRAJECTORY, k)
}

/// The entity of the `k`-th stretch of the path at `path`.
pub fn stretch_entity(path: &str, k: usize) -> String {
    format!("{path}/{k:05}")
}

/// The entity of the `k`-th voxel map increment.
pub fn map_points_entity(k: usize) -> String {
    format!("{MAP_POINTS}/{k:05}")
}

/// Radius of a scan point, m.
pub const POINT_RADIUS: f32 = 0.03;
/// Radius of a voxel map point, m: about half a voxel.
pub const MAP_POINT_RADIUS: f32 = 0.08;
/// The path's colour (amber) and line radius, m.
pub const TRAJECTORY_COLOR: [u8; 3] = [255, 176, 0];
/// The loop closures' colour (green).
pub const LOOP_CLOSURE_COLOR: [u8; 3] = [25, 230, 50];
/// The odometry path's colour (cyan), beside TF's.
pub const ODOMETRY_PATH_COLOR: [u8; 3] = [0, 200, 255];
/// Radius of the path's line, m.
pub const TRAJECTORY_RADIUS: f32 = 0.08;
/// Length of the sensor's axes, m.
pub const AXIS_LENGTH: f32 = 1.5;
/// Heights below and above the sensor that the height colours span, m.
pub const HEIGHT_SPAN: (f32, f32) = (-2.2, 1.5);
/// How far below the sensor's ground estimate a kind of grid is drawn, m, so that they do not
/// fight, and its draw order: the map lowest, the scan's grid on top.
pub fn grid_drop(kind: GridKind) -> (f32, f32) {
    match kind {
        GridKind::Map => (0.06, 0.0),
        GridKind::Window(_) => (0.04, 1.0),
        GridKind::Scan => (0.02, 2.0),
    }
}
/// Opacity of the scan's grid, drawn over the map.
pub const GRID_OPACITY: f32 = 0.7;
/// Opacity of the window grids, between the map and the scan's grid.
pub const WINDOW_OPACITY: f32 = 0.4;
/// Playback rate of the `scan` timeline, scans a second (a 10 Hz LiDAR in real time).
pub const SCAN_FPS: f64 = 10.0;
/// Scans in a stretch of the path.
pub const TRAJECTORY_EVERY: usize = 10;
