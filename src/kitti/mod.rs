//! The KITTI odometry layout: a sequence folder `…/sequences/NN` with `velodyne/NNNNNN.bin`,
//! `calib.txt` and `times.txt`, and poses in `…/poses/NN.txt`.
//!
//! Scans are matched to poses and times by the frame number in their file name, so an excerpt
//! of a sequence works beside the complete poses and times files.

pub mod parse;

use std::path::{Path, PathBuf};

pub use parse::{
    POINT_BYTES, check_scan, frame_number, parse_calib, parse_poses, parse_times, scan_points,
};

use crate::error::{Error, Result};
use crate::math::{Isometry, rotation_from_rows};

/// Rows of the rotation from KITTI's camera-0 frame (x right, y down, z forward) to scanmap's
/// world frame (x forward, y left, z up), as in the course report.
pub const WORLD_FROM_CAM0_ROWS: [[f64; 3]; 3] =
    [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]];

/// Rows of the ideal LiDAR → camera rotation (no lever arm), used when `calib.txt` has no `Tr`.
pub const IDEAL_CAM_FROM_LIDAR_ROWS: [[f64; 3]; 3] =
    [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]];

/// Scan rate assumed when a sequence has no `times.txt`.
pub const DEFAULT_RATE_HZ: f64 = 10.0;

/// The fixed rotation `world_from_cam0`.
pub fn world_from_cam0() -> Isometry {
    rotation_from_rows(WORLD_FROM_CAM0_ROWS)
}

/// One scan file and its frame number.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScanFile {
    /// The frame number from the file name; indexes poses and times.
    pub frame: usize,
    /// Where the scan is.
    pub path: PathBuf,
}

/// Where to look for the pieces of a sequence.
#[derive(Debug, Clone, Default)]
pub struct SequenceOptions {
    /// A poses file to use instead of `SEQ/poses.txt` or `<root>/poses/NN.txt`.
    pub poses: Option<PathBuf>,
}

/// A KITTI sequence, opened and checked: every scan has a time, and a pose if there are poses.
#[derive(Debug, Clone)]
pub struct Sequence {
    /// The sequence folder.
    pub dir: PathBuf,
    /// The scans, by increasing frame number.
    pub scans: Vec<ScanFile>,
    /// Seconds from the sequence start, by frame number; `None` without `times.txt`.
    pub times: Option<Vec<f64>>,
    /// `cam0_from_cam` by frame number, if the sequence has poses.
    pub poses: Option<Vec<Isometry>>,
    /// The `Tr` calibration, velodyne → camera 0.
    pub cam0_from_lidar: Isometry,
    /// Where the poses came from, if anywhere.
    pub poses_path: Option<PathBuf>,
    /// What was missing and replaced by a default, for the user to see.
    pub warnings: Vec<String>,
}

impl Sequence {
    /// Opens the sequence in `dir`: lists its scans and reads its calibration, times and poses.
    ///
    /// Missing `calib.txt` (or no `Tr:` line), `times.txt` or poses are replaced by defaults
    /// with a warning in [`Sequence::warnings`]; malformed ones are errors.
    pub fn open(dir: &Path, options: &SequenceOptions) -> Result<Sequence> {
        let scans = list_scans(dir)?;
        let mut warnings = Vec::new();

        let calib_path = dir.join("calib.txt");
        let calib = match read_optional(&calib_path)? {
            Some(text) => parse_calib(&text, &calib_path)?,
            None => None,
        };
        let cam0_from_lidar = calib.unwrap_or_else(|| {
            warnings.push(format!(
                "{}: no Tr calibration; using the ideal LiDAR→camera axes with no lever arm",
                calib_path.display()
            ));
            rotation_from_rows(IDEAL_CAM_FROM_LIDAR_ROWS)
        });

        let times_path = dir.join("times.txt");
        let times = match read_optional(&times_path)? {
            Some(text) => {
                let times = parse_times(&text, &times_path)?;
                check_frames(&scans, times.len(), &times_path)?;
                Some(times)
            }
            None => {
                warnings.push(format!(
                    "{}: missing; assuming {DEFAULT_RATE_HZ} Hz from frame 0",
                    times_path.display()
                ));
                None
            }
        };

        let poses_path = find_poses(dir, options);
        let poses = match &poses_path {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
                let poses = parse_poses(&text, path)?;
                check_frames(&scans, poses.len(), path)?;
                Some(poses)
            }
            None => {
                warnings.push(format!(
                    "{}: no poses (looked for --poses, poses.txt, ../../poses/NN.txt); \
                     converting the scans without /tf or /kitti/pose",
                    dir.display()
                ));
                None
            }
        };

        Ok(Sequence {
            dir: dir.to_path_buf(),
            scans,
            times,
            poses,
            cam0_from_lidar,
            poses_path,
            warnings,
        })
    }

    /// Seconds from the sequence start of `frame` (checked to exist at open); frame / 10 Hz
    /// without `times.txt`.
    pub fn time_of(&self, frame: usize) -> f64 {
        match &self.times {
            Some(times) => times[frame],
            None => frame as f64 / DEFAULT_RATE_HZ,
        }
    }

    /// The LiDAR pose in the world at `frame`:
    /// `world_from_lidar = world_from_cam0 · cam0_from_cam(frame) · cam_from_lidar`.
    pub fn world_from_lidar(&self, frame: usize) -> Option<Isometry> {
        let cam0_from_cam = self.poses.as_ref()?[frame];
        Some(world_from_cam0() * cam0_from_cam * self.cam0_from_lidar)
    }
}

/// The folder beside `velodyne/` that may hold each scan's per-point capture times,
/// `NNNNNN.bin` of float32 seconds after the scan's stamp, one per point: scanmap's own
/// addition to the layout (`synth --motion-distortion` writes it; `convert` carries it into a
/// `time` field).
pub const POINT_TIMES_DIR: &str = "point_times";

/// Where the per-point times of `scan` would be ([`POINT_TIMES_DIR`]).
pub fn point_times_path(scan: &ScanFile) -> Option<PathBuf> {
    let velodyne = scan.path.parent()?;
    Some(
        velodyne
            .parent()?
            .join(POINT_TIMES_DIR)
            .join(scan.path.file_name()?),
    )
}

/// The `NNNNNN.bin` files of `dir/velodyne`, by frame number; other files are ignored.
pub fn list_scans(dir: &Path) -> Result<Vec<ScanFile>> {
    if !dir.is_dir() {
        return Err(Error::Dataset {
            path: dir.to_path_buf(),
            message: "no such sequence folder".into(),
        });
    }
    let velodyne = dir.join("velodyne");
    let entries = std::fs::read_dir(&velodyne).map_err(|e| Error::Dataset {
        path: velodyne.clone(),
        message: format!("cannot list the scan folder: {e}"),
    })?;
    let mut scans = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(&velodyne, e))?;
        let name = entry.file_name();
        if let Some(frame) = name.to_str().and_then(frame_number) {
            scans.push(ScanFile {
                frame,
                path: entry.path(),
            });
        }
    }
    scans.sort_by_key(|s| s.frame);
    if let Some(pair) = scans.windows(2).find(|w| w[0].frame == w[1].frame) {
        return Err(Error::Dataset {
            path: pair[1].path.clone(),
            message: format!("frame {} is also {}", pair[1].frame, pair[0].path.display()),
        });
    }
    if scans.is_empty() {
        return Err(Error::Dataset {
            path: velodyne,
            message: "no NNNNNN.bin scans in this folder".into(),
        });
    }
    Ok(scans)
}

/// The poses file: `--poses`, else `SEQ/poses.txt`, else `<root>/poses/NN.txt`.
fn find_poses(dir: &Path, options: &SequenceOptions) -> Option<PathBuf> {
    if let Some(path) = &options.poses {
        return Some(path.clone());
    }
    let beside = dir.join("poses.txt");
    if beside.is_file() {
        return Some(beside);
    }
    let dir = std::fs::canonicalize(dir).ok()?;
    let name = dir.file_name()?;
    let official = dir
        .parent()?
        .parent()?
        .join("poses")
        .join(name)
        .with_extension("txt");
    official.is_file().then_some(official)
}

/// The text of `path`, or `None` if it does not exist.
fn read_optional(path: &Path) -> Result<Option<String>> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(Some(text)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(Error::io(path, e)),
    }
}

/// Every scan's frame must have an entry in a file of `available` entries.
fn check_frames(scans: &[ScanFile], available: usize, path: &Path) -> Result<()> {
    match scans.iter().find(|s| s.frame >= available) {
        Some(scan) => Err(Error::FrameOutOfRange {
            path: path.to_path_buf(),
            scan: scan.path.clone(),
            frame: scan.frame,
            available,
        }),
        None => Ok(()),
    }
}
