//! A folder of scan files (`.pcd`, `.ply`) as mapping and SLAM tools export them, in name
//! order, with optional poses (TUM or KITTI 3×4, the sensor in the world) and times.

use std::path::{Path, PathBuf};

use crate::cloud_file;
use crate::error::{Error, Result};
use crate::kitti::parse_times;
use crate::math::Isometry;
use crate::trajectory;

/// Scan rate assumed without times.
pub const DEFAULT_RATE_HZ: f64 = 10.0;

/// Where a folder's poses and times come from.
#[derive(Debug, Clone, Default)]
pub struct ScanFolderOptions {
    /// A TUM or KITTI 3×4 file of the sensor's poses in the world, one per scan in order.
    pub poses: Option<PathBuf>,
    /// One time per scan in seconds, a line each (KITTI's `times.txt`).
    pub times: Option<PathBuf>,
    /// Scans per second without times (default [`DEFAULT_RATE_HZ`]).
    pub rate: Option<f64>,
}

/// A folder of scans, opened and checked: one time per scan, and a pose if there are poses.
#[derive(Debug, Clone)]
pub struct ScanFolder {
    /// The folder.
    pub dir: PathBuf,
    /// The scan files, in name order.
    pub files: Vec<PathBuf>,
    /// Seconds from the first scan, one per file.
    pub times: Vec<f64>,
    /// `world_from_sensor`, one per file, if the folder has poses.
    pub poses: Option<Vec<Isometry>>,
    /// What was missing and replaced by a default.
    pub warnings: Vec<String>,
}

/// Whether `dir` holds scan files.
pub fn holds_scans(dir: &Path) -> bool {
    list(dir).is_ok_and(|files| !files.is_empty())
}

fn list(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::Dataset {
        path: dir.into(),
        message: format!("cannot list the folder: {e}"),
    })?;
    let mut files = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        if path.is_file() && cloud_file::is_cloud_file(&path) {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

impl ScanFolder {
    /// Opens `dir`: lists its `.pcd` and `.ply` files and reads the poses and times.
    pub fn open(dir: &Path, options: &ScanFolderOptions) -> Result<ScanFolder> {
        let files = list(dir)?;
        if files.is_empty() {
            return Err(Error::Dataset {
                path: dir.into(),
                message: "no .pcd or .ply scans in this folder".into(),
            });
        }
        let count = |path: &Path, n: usize, what: &str| {
            if n == files.len() {
                Ok(())
            } else {
                Err(Error::Dataset {
                    path: path.into(),
                    message: format!(
                        "{n} {what} for the {} scans of {}",
                        files.len(),
                        dir.display()
                    ),
                })
            }
        };
        let mut warnings = Vec::new();
        let mut stamps = None;
        let poses = match &options.poses {
            Some(path) => {
                let read = trajectory::read(path)?;
                count(path, read.poses.len(), "poses")?;
                stamps = read.stamps;
                Some(read.poses)
            }
            None => {
                warnings.push(format!(
                    "{}: no --poses; converting the scans without /tf or {}",
                    dir.display(),
                    crate::names::SCANS_POSE_TOPIC
                ));
                None
            }
        };
        let times = match (&options.times, stamps) {
            (Some(path), _) => {
                let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
                let times = parse_times(&text, path)?;
                count(path, times.len(), "times")?;
                times
            }
            (None, Some(stamps)) => {
                let first = stamps[0];
                stamps.iter().map(|t| t - first).collect()
            }
            (None, None) => {
                let rate = options.rate.unwrap_or(DEFAULT_RATE_HZ);
                if !(rate.is_finite() && rate > 0.0) {
                    return Err(Error::Dataset {
                        path: dir.into(),
                        message: format!(
                            "--rate {rate} is not a positive number of scans a second"
                        ),
                    });
                }
                if options.rate.is_none() {
                    warnings.push(format!(
                        "{}: no --times or TUM stamps; assuming {rate} Hz (--rate)",
                        dir.display()
                    ));
                }
                (0..files.len()).map(|i| i as f64 / rate).collect()
            }
        };
        if let Some(pair) = times.windows(2).position(|w| w[1] < w[0]) {
            return Err(Error::Dataset {
                path: dir.into(),
                message: format!(
                    "the time of {} goes back from the scan before it",
                    files[pair + 1].display()
                ),
            });
        }
        Ok(ScanFolder {
            dir: dir.into(),
            files,
            times,
            poses,
            warnings,
        })
    }
}
