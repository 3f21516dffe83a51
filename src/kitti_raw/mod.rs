//! A KITTI raw drive, synchronized and rectified (`…/2011_09_26/2011_09_26_drive_0001_sync/`),
//! as the KITTI raw data set ships it:
//!
//! ```text
//! 2011_09_26/calib_imu_to_velo.txt       R: (9 numbers)  T: (3 numbers)
//! 2011_09_26/…_sync/velodyne_points/data/0000000000.bin …
//! 2011_09_26/…_sync/velodyne_points/timestamps.txt   2011-09-26 13:02:25.964389445
//! 2011_09_26/…_sync/oxts/data/0000000000.txt …       one line of 30 values each
//! 2011_09_26/…_sync/oxts/timestamps.txt
//! ```
//!
//! The scans' times are those of `velodyne_points/timestamps.txt`, to the nanosecond, read as
//! UTC. Their poses come from the OXTS records ([`oxts`]) and the IMU → Velodyne calibration.

pub mod oxts;

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::kitti::parse::{numbered_lines, parse_error, parse_numbers};
use crate::math::{Isometry, isometry_from_row_major_3x4};
use oxts::Oxts;

/// A KITTI raw drive, opened and checked: a time, an OXTS record and a pose for every scan.
#[derive(Debug, Clone)]
pub struct RawDrive {
    /// The drive folder (`…_sync`).
    pub dir: PathBuf,
    /// The scan files, in order.
    pub scans: Vec<PathBuf>,
    /// Each scan's time, ns since the epoch.
    pub scan_times_ns: Vec<u64>,
    /// Each OXTS record's time, ns since the epoch.
    pub oxts_times_ns: Vec<u64>,
    /// The OXTS records, one per scan.
    pub oxts: Vec<Oxts>,
    /// The Velodyne's pose in the world (East-North-Up at the first record) at each scan.
    pub world_from_velo: Vec<Isometry>,
    /// `calib_imu_to_velo.txt`: the IMU in the Velodyne's frame.
    pub velo_from_imu: Isometry,
}

/// Whether `dir` is laid out as a KITTI raw drive.
pub fn is_raw_drive(dir: &Path) -> bool {
    dir.join("velodyne_points/data").is_dir() && dir.join("oxts/data").is_dir()
}

impl RawDrive {
    /// Opens the drive in `dir`.
    pub fn open(dir: &Path) -> Result<RawDrive> {
        let fail = |path: &Path, message: String| Error::Dataset {
            path: path.into(),
            message,
        };
        let scans = list(&dir.join("velodyne_points/data"), "bin")?;
        let records = list(&dir.join("oxts/data"), "txt")?;
        if scans.is_empty() {
            return Err(fail(
                &dir.join("velodyne_points/data"),
                "no .bin scans".into(),
            ));
        }
        let scan_times_path = dir.join("velodyne_points/timestamps.txt");
        let scan_times_ns = read_timestamps(&scan_times_path)?;
        let oxts_times_path = dir.join("oxts/timestamps.txt");
        let oxts_times_ns = read_timestamps(&oxts_times_path)?;
        for (path, n, what) in [
            (&scan_times_path, scan_times_ns.len(), "timestamps"),
            (&dir.join("oxts/data"), records.len(), "OXTS records"),
            (&oxts_times_path, oxts_times_ns.len(), "timestamps"),
        ] {
            if n != scans.len() {
                return Err(fail(
                    path,
                    format!(
                        "{n} {what} for {} scans: a synchronized drive has one per scan",
                        scans.len()
                    ),
                ));
            }
        }
        let oxts = records
            .iter()
            .map(|path| {
                let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
                oxts::parse(&text, path)
            })
            .collect::<Result<Vec<_>>>()?;
        let calib = [
            dir.join("../calib_imu_to_velo.txt"),
            dir.join("calib_imu_to_velo.txt"),
        ];
        let Some(calib_path) = calib.iter().find(|p| p.is_file()) else {
            return Err(fail(
                dir,
                "no calib_imu_to_velo.txt beside the drive folder or in it: the Velodyne's \
                 pose needs it"
                    .into(),
            ));
        };
        let text = std::fs::read_to_string(calib_path).map_err(|e| Error::io(calib_path, e))?;
        let velo_from_imu = parse_rigid(&text, calib_path)?;
        let imu_from_velo = velo_from_imu.inverse();
        let world_from_velo = oxts::world_from_imu(&oxts)
            .into_iter()
            .map(|world_from_imu| world_from_imu * imu_from_velo)
            .collect();
        Ok(RawDrive {
            dir: dir.into(),
            scans,
            scan_times_ns,
            oxts_times_ns,
            oxts,
            world_from_velo,
            velo_from_imu,
        })
    }
}

/// The files of `dir` ending in `.ext`, by name.
fn list(dir: &Path, ext: &str) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        if path.extension().is_some_and(|e| e == ext) {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// A `timestamps.txt`: one `YYYY-MM-DD HH:MM:SS.fffffffff` per line, as ns since the epoch
/// (taken as UTC).
fn read_timestamps(path: &Path) -> Result<Vec<u64>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(k, l)| parse_timestamp(l.trim()).map_err(|why| parse_error(path, k + 1, why)))
        .collect()
}

/// `2011-09-26 13:02:25.964389445` as ns since the epoch, UTC.
pub fn parse_timestamp(text: &str) -> std::result::Result<u64, String> {
    let bad = || format!("{text:?} is not a time YYYY-MM-DD HH:MM:SS.fffffffff");
    let (whole, fraction) = text.split_once('.').unwrap_or((text, ""));
    let when =
        chrono::NaiveDateTime::parse_from_str(whole, "%Y-%m-%d %H:%M:%S").map_err(|_| bad())?;
    if fraction.len() > 9 || !fraction.bytes().all(|b| b.is_ascii_digit()) {
        return Err(bad());
    }
    let nanos: u64 = format!("{fraction:0<9}").parse().map_err(|_| bad())?;
    let seconds = u64::try_from(when.and_utc().timestamp()).map_err(|_| bad())?;
    Ok(seconds * 1_000_000_000 + nanos)
}

/// A KITTI rigid calibration (`R:` nine numbers row by row, `T:` three), as `to_from_from`.
fn parse_rigid(text: &str, path: &Path) -> Result<Isometry> {
    let (mut r, mut t) = (None, None);
    for (line, fields) in numbered_lines(text) {
        if let Some(values) = fields.trim_start().strip_prefix("R:") {
            r = Some((line, parse_numbers::<9>(values, path, line, "R")?));
        } else if let Some(values) = fields.trim_start().strip_prefix("T:") {
            t = Some(parse_numbers::<3>(values, path, line, "T")?);
        }
    }
    let last = text.lines().count().max(1);
    let (Some((line, r)), Some(t)) = (r, t) else {
        return Err(parse_error(path, last, "needs an R: line and a T: line"));
    };
    #[rustfmt::skip]
    let rows = [
        r[0], r[1], r[2], t[0],
        r[3], r[4], r[5], t[1],
        r[6], r[7], r[8], t[2],
    ];
    isometry_from_row_major_3x4(&rows).map_err(|why| parse_error(path, line, format!("R: {why}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vector3;

    #[test]
    fn timestamps_keep_their_nanoseconds() {
        let t = parse_timestamp("2011-09-26 13:02:25.964389445").unwrap();
        assert_eq!(t, 1_317_042_145_964_389_445);
        assert_eq!(
            parse_timestamp("2011-09-26 13:02:25.5").unwrap() % 1_000_000_000,
            500_000_000
        );
        assert!(parse_timestamp("2011-09-26 13:02").is_err());
        assert!(parse_timestamp("2011-09-26 13:02:25.1234567890").is_err());
    }

    #[test]
    fn a_calibration_reads_its_rotation_and_translation() {
        let text = "calib_time: 25-May-2012 16:47:16\nR: 1 0 0 0 1 0 0 0 1\nT: -0.8 0.3 -0.9\n";
        let iso = parse_rigid(text, Path::new("calib_imu_to_velo.txt")).unwrap();
        assert_eq!(iso.translation.vector, Vector3::new(-0.8, 0.3, -0.9));
        let err = parse_rigid("R: 1 0 0\n", Path::new("c.txt"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("c.txt:1: R: expected 9 numbers"), "{err}");
    }
}
