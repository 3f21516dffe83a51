//! Trajectory files, as evo, KISS-ICP and the KITTI devkit read and write them: TUM
//! (`stamp x y z qx qy qz qw`, a pose a line) and KITTI (the 12 numbers of a row-major 3×4
//! `[R|t]` a line, no stamps).

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};
use crate::math::{Isometry, Quaternion, Translation3, UnitQuaternion, row_major_3x4};

/// A trajectory file's layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TrajectoryFormat {
    /// `stamp x y z qx qy qz qw`, the stamp in seconds with nanosecond digits.
    #[default]
    Tum,
    /// The 12 numbers of a row-major 3×4 `[R|t]`.
    Kitti,
}

/// A pose at a time: nanoseconds since the epoch, and the pose.
pub type StampedPose = (u64, Isometry);

/// Writes `poses` to `out` in `format`, a line each. Numbers are written with all the digits
/// an f64 needs to read back the same.
pub fn write(
    out: &mut impl Write,
    format: TrajectoryFormat,
    poses: &[StampedPose],
) -> std::io::Result<()> {
    for (stamp_ns, pose) in poses {
        match format {
            TrajectoryFormat::Tum => {
                let t = pose.translation.vector;
                let q = pose.rotation.coords; // x, y, z, w
                writeln!(
                    out,
                    "{}.{:09} {} {} {} {} {} {} {}",
                    stamp_ns / 1_000_000_000,
                    stamp_ns % 1_000_000_000,
                    t.x,
                    t.y,
                    t.z,
                    q.x,
                    q.y,
                    q.z,
                    q.w
                )?;
            }
            TrajectoryFormat::Kitti => {
                let numbers = row_major_3x4(pose).map(|v| v.to_string());
                writeln!(out, "{}", numbers.join(" "))?;
            }
        }
    }
    Ok(())
}

/// Parses a TUM trajectory: `stamp x y z qx qy qz qw` a line, stamps in seconds; blank lines
/// and lines starting with `#` are skipped. An error names the line.
pub fn parse_tum(text: &str, path: &Path) -> Result<Vec<(f64, Isometry)>> {
    let mut out = Vec::new();
    for (index, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fail = |message: String| Error::Parse {
            path: path.into(),
            line: index + 1,
            message,
        };
        let numbers: Vec<f64> = line
            .split_whitespace()
            .map(|token| {
                token
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| fail(format!("{token:?} is not a finite number")))
            })
            .collect::<Result<_>>()?;
        let [stamp, x, y, z, qx, qy, qz, qw] = numbers[..] else {
            return Err(fail(format!(
                "expected 8 numbers (stamp x y z qx qy qz qw), found {}",
                numbers.len()
            )));
        };
        let q = Quaternion::new(qw, qx, qy, qz);
        if (q.norm() - 1.0).abs() > crate::tf::QUATERNION_SLACK {
            return Err(fail(format!("quaternion has norm {}, not 1", q.norm())));
        }
        let pose = Isometry::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_quaternion(q),
        );
        out.push((stamp, pose));
    }
    Ok(out)
}

/// A trajectory read from a file: its poses, and their stamps (seconds) if the file has them.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// The poses, in file order.
    pub poses: Vec<Isometry>,
    /// Their stamps, from a TUM file; `None` from a KITTI one.
    pub stamps: Option<Vec<f64>>,
}

/// Reads a TUM or KITTI trajectory file, told apart by the numbers on its first pose line (8
/// or 12).
pub fn read(path: &Path) -> Result<Trajectory> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let first = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'));
    let Some(first) = first else {
        return Err(Error::Dataset {
            path: path.into(),
            message: "no poses in the file".into(),
        });
    };
    match first.split_whitespace().count() {
        12 => Ok(Trajectory {
            poses: crate::kitti::parse::parse_poses(&text, path)?,
            stamps: None,
        }),
        _ => {
            let stamped = parse_tum(&text, path)?;
            Ok(Trajectory {
                stamps: Some(stamped.iter().map(|(t, _)| *t).collect()),
                poses: stamped.into_iter().map(|(_, p)| p).collect(),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vector3;

    fn pose() -> Isometry {
        Isometry::from_parts(
            Translation3::new(1.5, -2.25, 0.125),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5),
        )
    }

    #[test]
    fn a_tum_line_holds_the_stamp_to_the_nanosecond_then_position_then_quaternion_xyzw() {
        let mut out = Vec::new();
        write(
            &mut out,
            TrajectoryFormat::Tum,
            &[(1_700_000_000_000_000_123, pose())],
        )
        .unwrap();
        let line = String::from_utf8(out).unwrap();
        let fields: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(
            fields[..4],
            ["1700000000.000000123", "1.5", "-2.25", "0.125"]
        );
        let q: Vec<f64> = fields[4..].iter().map(|f| f.parse().unwrap()).collect();
        assert!((q[2] - 0.25f64.sin()).abs() < 1e-15 && (q[3] - 0.25f64.cos()).abs() < 1e-15);
        assert!(q[0] == 0.0 && q[1] == 0.0);
        let back = parse_tum(&line, "t.txt".as_ref()).unwrap();
        assert_eq!(back.len(), 1);
        assert!((back[0].0 - 1_700_000_000.0).abs() < 1e-6);
        assert!((back[0].1.translation.vector - pose().translation.vector).norm() == 0.0);
        assert!(back[0].1.rotation.angle_to(&pose().rotation) < 1e-15);
    }

    #[test]
    fn a_kitti_line_is_the_row_major_3x4_that_the_poses_parser_reads_back() {
        let mut out = Vec::new();
        write(
            &mut out,
            TrajectoryFormat::Kitti,
            &[(0, pose()), (1, Isometry::identity())],
        )
        .unwrap();
        let text = String::from_utf8(out).unwrap();
        assert_eq!(text.lines().nth(1).unwrap(), "1 0 0 0 0 1 0 0 0 0 1 0");
        let back = crate::kitti::parse_poses(&text, "p.txt".as_ref()).unwrap();
        assert!((back[0].translation.vector - pose().translation.vector).norm() < 1e-15);
        assert!(back[0].rotation.angle_to(&pose().rotation) < 1e-12);
    }

    #[test]
    fn a_tum_file_with_a_short_line_or_a_bad_quaternion_is_an_error_naming_the_line() {
        let path: &Path = "t.txt".as_ref();
        let err = parse_tum("# header\n0 1 2 3 0 0 0 1\n1 2 3\n", path).unwrap_err();
        assert!(
            err.to_string().starts_with("t.txt:3: expected 8 numbers"),
            "{err}"
        );
        let err = parse_tum("0 1 2 3 0 0 0 2\n", path).unwrap_err();
        assert!(
            err.to_string().contains("t.txt:1: quaternion has norm 2"),
            "{err}"
        );
        let err = parse_tum("0 1 x 3 0 0 0 1\n", path).unwrap_err();
        assert!(
            err.to_string().contains("\"x\" is not a finite number"),
            "{err}"
        );
    }
}
