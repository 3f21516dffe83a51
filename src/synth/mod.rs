//! Synthetic KITTI sequences with ground truth: a 64-beam LiDAR driving down a street of
//! buildings, parked cars and poles. The source of test data and of the demo.
//!
//! [`write_sequence`] writes a sequence folder that [`crate::kitti::Sequence::open`] reads:
//!
//! ```text
//! OUT/velodyne/NNNNNN.bin   float32 x, y, z, reflectance in the LiDAR frame
//! OUT/calib.txt             P0–P3 and Tr (with a lever arm and a small rotation)
//! OUT/times.txt             seconds from the start, 10 Hz with jitter
//! OUT/poses.txt             cam0_from_cam per frame
//! OUT/truth/scene.json      the objects (ground is z = 0)
//! OUT/truth/world_from_lidar.txt   the true LiDAR pose per frame, 3×4 row-major
//! OUT/truth/NNNNNN.bin      per return: float32 world x, y, z and uint32 object id (0 = ground)
//! OUT/truth/revisits.txt    per scan that revisits an earlier place: `i j metres` (0-based)
//! OUT/point_times/NNNNNN.bin  with motion distortion: float32 seconds after the scan's stamp
//! ```

mod lidar;
pub mod route;
pub mod scene;

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use lidar::{LidarParams, SimulatedScan, simulate, simulate_moving};
pub use route::Route;
pub use scene::{Kind, Object, Scene, Shape};

use crate::error::{Error, Result};
use crate::kitti::{self, IDEAL_CAM_FROM_LIDAR_ROWS, world_from_cam0};
use crate::math::{
    Isometry, Translation3, UnitQuaternion, Vector3, rotation_from_rows, row_major_3x4,
};

/// What to generate. Defaults: 30 KITTI-size scans at 10 Hz and 8.6 m/s.
#[derive(Debug, Clone)]
pub struct SynthParams {
    /// Number of scans. Default 30.
    pub scans: usize,
    /// Seed of the scene, the time jitter and the noise. Default 0.
    pub seed: u64,
    /// The LiDAR.
    pub lidar: LidarParams,
    /// Vehicle speed in m/s. Default 8.6 (KITTI 00's 0.86 m a frame).
    pub speed: f64,
    /// Scan rate in Hz. Default 10.
    pub rate_hz: f64,
    /// Height of the LiDAR above the ground in metres. Default 1.73 (KITTI).
    pub sensor_height: f64,
    /// How fast the LiDAR turns about its vertical axis as it drives, in degrees per second,
    /// as a hand-held or legged platform does. Default 0.
    pub turn_rate_deg_s: f64,
    /// Whether the LiDAR moves during each sweep, as a spinning one does: each column is cast
    /// from the pose of its moment, and `point_times/` holds each point's time. Off: every
    /// sweep is a snapshot at its stamp (KITTI odometry's scans are compensated that way).
    pub motion_distortion: bool,
    /// The route driven. Default the curving street.
    pub route: Route,
}

impl Default for SynthParams {
    fn default() -> Self {
        SynthParams {
            scans: 30,
            seed: 0,
            lidar: LidarParams::default(),
            speed: 8.6,
            rate_hz: 10.0,
            sensor_height: 1.73,
            turn_rate_deg_s: 0.0,
            motion_distortion: false,
            route: Route::Street,
        }
    }
}

/// A sequence's geometry: the scene, the true LiDAR poses and the calibration.
#[derive(Debug, Clone)]
pub struct SynthWorld {
    /// What stands on the ground.
    pub scene: Scene,
    /// The true LiDAR pose at each frame.
    pub world_from_lidar: Vec<Isometry>,
    /// The calibration written as `Tr`.
    pub cam0_from_lidar: Isometry,
    /// Seconds from the start of each frame.
    pub times: Vec<f64>,
}

/// KITTI-like calibration: the ideal axes, turned by about half a degree, with the lever arm
/// of KITTI's own rig.
pub fn calibration() -> Isometry {
    let ideal = rotation_from_rows(IDEAL_CAM_FROM_LIDAR_ROWS);
    let tilt = UnitQuaternion::from_euler_angles(0.004, -0.007, 0.003);
    Isometry::from_parts(
        Translation3::new(-0.004, -0.076, -0.272),
        tilt * ideal.rotation,
    )
}

/// The LiDAR's true pose `frames` frames into the drive of `params` (a fraction for a moment
/// within a sweep): down the road at the set speed, turned by the turn rate.
pub fn pose_at_frame(params: &SynthParams, frames: f64) -> Isometry {
    let distance = params.speed / params.rate_hz * frames;
    let on_road = params.route.pose_at(distance, params.sensor_height);
    let turn = (params.turn_rate_deg_s * frames / params.rate_hz).to_radians();
    on_road * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn)
}

/// The scene, poses, calibration and times of `params`.
pub fn world(params: &SynthParams) -> SynthWorld {
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let step = params.speed / params.rate_hz;
    let length = step * params.scans.saturating_sub(1) as f64;
    let margin = params.lidar.max_range + 20.0;
    let scene = match params.route {
        Route::Street => scene::street(&mut rng, -margin, length + margin),
        Route::Loop => {
            let lap = Route::Loop.lap_length().expect("a loop has a lap");
            scene::along(&mut rng, Route::Loop, 0.0, lap, true)
        }
        Route::Aliased => {
            let period = route::ALIAS_PERIOD;
            scene::along(&mut rng, Route::Aliased, 0.0, period, true).repeated(
                period,
                -margin,
                length + margin,
            )
        }
    };
    let world_from_lidar = (0..params.scans)
        .map(|i| pose_at_frame(params, i as f64))
        .collect();
    let times = (0..params.scans)
        .map(|i| {
            let jitter = if i == 0 {
                0.0
            } else {
                rng.random_range(-0.001..0.001)
            };
            i as f64 / params.rate_hz + jitter
        })
        .collect();
    SynthWorld {
        scene,
        world_from_lidar,
        cam0_from_lidar: calibration(),
        times,
    }
}

/// Which scans revisit an earlier place, from the true poses: for each scan, the earlier
/// scan nearest to it among those at least `apart` metres back along the path, if it is
/// within `within` metres. As `(i, j, metres)`.
pub fn revisits(
    poses: &[Isometry],
    step: f64,
    apart: f64,
    within: f64,
) -> Vec<(usize, usize, f64)> {
    let back = (apart / step.max(1e-9)).ceil() as usize;
    let mut found = Vec::new();
    for (i, pose) in poses.iter().enumerate() {
        let here = pose.translation.vector;
        let nearest = poses[..i.saturating_sub(back)]
            .iter()
            .enumerate()
            .map(|(j, p)| (j, (p.translation.vector - here).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((j, d)) = nearest.filter(|(_, d)| *d <= within) {
            found.push((i, j, d));
        }
    }
    found
}

/// What [`write_sequence`] wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SynthSummary {
    /// The sequence folder.
    pub dir: PathBuf,
    /// Scans written.
    pub scans: usize,
    /// Returns in all scans.
    pub points: u64,
    /// Objects in the scene.
    pub objects: usize,
}

fn format_row(values: &[f64; 12]) -> String {
    let mut line = String::with_capacity(12 * 20);
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            line.push(' ');
        }
        let _ = write!(line, "{v:.12e}");
    }
    line.push('\n');
    line
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|e| Error::io(path, e))
}

/// Writes a synthetic sequence in KITTI layout to `dir` (created if needed), calling
/// `progress` after each scan.
pub fn write_sequence(
    dir: &Path,
    params: &SynthParams,
    progress: &mut dyn FnMut(usize),
) -> Result<SynthSummary> {
    let world = world(params);
    let velodyne = dir.join("velodyne");
    let truth = dir.join("truth");
    for d in [&velodyne, &truth] {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }

    let cam0_from_lidar = world.cam0_from_lidar;
    let mut calib = String::new();
    for i in 0..4 {
        let fx = 718.856;
        let tx = [0.0, -386.1448, 45.38225, -337.2877][i];
        let p = [
            fx, 0.0, 607.1928, tx, 0.0, fx, 185.2157, 0.0, 0.0, 0.0, 1.0, 0.0,
        ];
        calib.push_str(&format!("P{i}: {}", format_row(&p)));
    }
    calib.push_str(&format!(
        "Tr: {}",
        format_row(&row_major_3x4(&cam0_from_lidar))
    ));
    write_file(&dir.join("calib.txt"), calib.as_bytes())?;

    let times: String = world.times.iter().map(|t| format!("{t:.6e}\n")).collect();
    write_file(&dir.join("times.txt"), times.as_bytes())?;

    let cam0_from_world = world_from_cam0().inverse();
    let lidar_from_cam0 = cam0_from_lidar.inverse();
    let mut poses = String::new();
    let mut truth_poses = String::new();
    for world_from_lidar in &world.world_from_lidar {
        let cam0_from_cam = cam0_from_world * world_from_lidar * lidar_from_cam0;
        poses.push_str(&format_row(&row_major_3x4(&cam0_from_cam)));
        truth_poses.push_str(&format_row(&row_major_3x4(world_from_lidar)));
    }
    write_file(&dir.join("poses.txt"), poses.as_bytes())?;
    write_file(&truth.join("world_from_lidar.txt"), truth_poses.as_bytes())?;
    let step = params.speed / params.rate_hz;
    let revisited: String = revisits(&world.world_from_lidar, step, 100.0, 1.0)
        .iter()
        .map(|(i, j, d)| format!("{i} {j} {d:.3}\n"))
        .collect();
    write_file(&truth.join("revisits.txt"), revisited.as_bytes())?;
    let scene_json = serde_json::to_vec_pretty(&world.scene).expect("a scene serialises");
    write_file(&truth.join("scene.json"), &scene_json)?;

    let mut points = 0u64;
    for (frame, world_from_lidar) in world.world_from_lidar.iter().enumerate() {
        let seed = params
            .seed
            .wrapping_mul(1_000_003)
            .wrapping_add(frame as u64 + 1);
        let scan = if params.motion_distortion {
            let at = |share: f64| pose_at_frame(params, frame as f64 + share);
            simulate_moving(&world.scene, &at, &params.lidar, seed)
        } else {
            simulate(&world.scene, world_from_lidar, &params.lidar, seed)
        };
        points += scan.points.len() as u64;
        write_scan_files(&velodyne, &truth, frame, &scan)?;
        if params.motion_distortion {
            let times = dir.join(kitti::POINT_TIMES_DIR);
            std::fs::create_dir_all(&times).map_err(|e| Error::io(&times, e))?;
            let seconds: Vec<u8> = scan
                .sweep
                .iter()
                .flat_map(|s| ((*s as f64 / params.rate_hz) as f32).to_le_bytes())
                .collect();
            write_file(&times.join(format!("{frame:06}.bin")), &seconds)?;
        }
        progress(frame + 1);
    }
    Ok(SynthSummary {
        dir: dir.to_path_buf(),
        scans: params.scans,
        points,
        objects: world.scene.objects.len(),
    })
}

fn write_scan_files(
    velodyne: &Path,
    truth: &Path,
    frame: usize,
    scan: &SimulatedScan,
) -> Result<()> {
    let name = format!("{frame:06}.bin");
    let mut bin = Vec::with_capacity(scan.points.len() * 16);
    for p in &scan.points {
        for v in p {
            bin.write_all(&v.to_le_bytes()).expect("writing to a Vec");
        }
    }
    write_file(&velodyne.join(&name), &bin)?;
    let mut labelled = Vec::with_capacity(scan.points.len() * 16);
    for (w, label) in scan.world.iter().zip(&scan.labels) {
        for v in w {
            labelled.extend_from_slice(&(*v as f32).to_le_bytes());
        }
        labelled.extend_from_slice(&label.to_le_bytes());
    }
    write_file(&truth.join(&name), &labelled)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calibration_is_close_to_the_ideal_axes_with_a_lever_arm() {
        let ideal = rotation_from_rows(IDEAL_CAM_FROM_LIDAR_ROWS);
        let tr = calibration();
        let angle = tr.rotation.angle_to(&ideal.rotation).to_degrees();
        assert!(angle > 0.2 && angle < 1.0, "{angle}");
        assert!(tr.translation.vector.norm() > 0.2);
    }

    #[test]
    fn poses_follow_the_road_at_the_set_speed() {
        let world = world(&SynthParams {
            scans: 11,
            ..Default::default()
        });
        let first = world.world_from_lidar[0].translation.vector;
        let last = world.world_from_lidar[10].translation.vector;
        assert!(((last - first).norm() - 8.6).abs() < 0.1);
        assert!((first.z - 1.73).abs() < 1e-12);
    }
}
