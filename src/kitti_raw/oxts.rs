//! OXTS RT3003 GPS/IMU records of a KITTI raw drive (`oxts/data/NNNNNNNNNN.txt`, one line of
//! 30 values each) and the poses they give.
//!
//! The pose of a record is the KITTI devkit's (`convertOxtsToPose.m`): a Mercator projection
//! of latitude and longitude, with the scale from the first record's latitude, the altitude
//! as height, and the rotation `Rz(yaw) · Ry(pitch) · Rx(roll)`. The world is East-North-Up
//! with its origin at the first record's position, as pykitti and kitti2bag place it; the
//! devkit's further normalization by the whole first pose would tilt the world by the car's
//! first roll and pitch, and grids need the vertical.

use std::path::Path;

use crate::error::Result;
use crate::kitti::parse::{numbered_lines, parse_error, parse_numbers};
use crate::math::{Isometry, Translation3, UnitQuaternion, Vector3};

/// The Earth radius of the devkit's projection, in m.
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// One OXTS record: the fields scanmap uses of its 30.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Oxts {
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// Altitude, m.
    pub alt: f64,
    /// Roll, rad.
    pub roll: f64,
    /// Pitch, rad.
    pub pitch: f64,
    /// Yaw (heading), rad: 0 is east, counterclockwise positive.
    pub yaw: f64,
    /// Acceleration along the vehicle's forward, left and up axes, m/s².
    pub accel_flu: [f64; 3],
    /// Angular rate about the vehicle's forward, left and up axes, rad/s.
    pub rate_flu: [f64; 3],
    /// Position accuracy (north/east), m.
    pub pos_accuracy: f64,
}

/// Parses one record file's text (`path` names it in errors): one line of 30 numbers.
pub fn parse(text: &str, path: &Path) -> Result<Oxts> {
    let mut lines = numbered_lines(text);
    let Some((line, fields)) = lines.next() else {
        return Err(parse_error(path, 1, "oxts: the file is empty"));
    };
    if let Some((extra, _)) = lines.next() {
        return Err(parse_error(
            path,
            extra,
            "oxts: a second record in one file",
        ));
    }
    let v = parse_numbers::<30>(fields, path, line, "oxts")?;
    Ok(Oxts {
        lat: v[0],
        lon: v[1],
        alt: v[2],
        roll: v[3],
        pitch: v[4],
        yaw: v[5],
        accel_flu: [v[14], v[15], v[16]],
        rate_flu: [v[20], v[21], v[22]],
        pos_accuracy: v[23],
    })
}

/// The Mercator scale of the projection whose first latitude is `lat0` (degrees).
pub fn mercator_scale(lat0: f64) -> f64 {
    (lat0.to_radians()).cos()
}

impl Oxts {
    /// The rotation `Rz(yaw) · Ry(pitch) · Rx(roll)`: the IMU frame in East-North-Up.
    pub fn orientation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), self.pitch)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.roll)
    }

    /// The record's position projected with `scale`, in m.
    pub fn mercator(&self, scale: f64) -> Vector3<f64> {
        let x = scale * self.lon.to_radians() * EARTH_RADIUS_M;
        let y = scale * EARTH_RADIUS_M * ((90.0 + self.lat).to_radians() / 2.0).tan().ln();
        Vector3::new(x, y, self.alt)
    }
}

/// The IMU's pose in the world of each record: East-North-Up, at the first one's position.
pub fn world_from_imu(records: &[Oxts]) -> Vec<Isometry> {
    let Some(first) = records.first() else {
        return Vec::new();
    };
    let scale = mercator_scale(first.lat);
    let origin = first.mercator(scale);
    records
        .iter()
        .map(|r| {
            let t = r.mercator(scale) - origin;
            Isometry::from_parts(Translation3::from(t), r.orientation())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record of 30 values, of the magnitudes of a drive in Karlsruhe.
    const RECORD: &str = "49.015003823272 8.4342971002335 116.43032836914 0.035752 0.00903 -0.60174853071594 -7.4725558498562 -9.2433914525707 11.883663617517 0.061945162709003 -0.11796053128564 0.14545000588969 -0.41318604116426 9.7955331024359 -0.094102659076262 -0.46019312035227 9.8186612751349 -0.013519024001425 0.0076611640893007 -0.0036665521208001 -0.012874651290853 0.0077612719311024 -0.0042005409081228 0.64474409997109 0.17320508075689 4 10 4 4 0\n";

    #[test]
    fn a_record_reads_its_thirty_values() {
        let r = parse(RECORD, Path::new("0000000000.txt")).unwrap();
        assert_eq!(
            (r.lat, r.lon, r.alt),
            (49.015003823272, 8.4342971002335, 116.43032836914)
        );
        assert_eq!(r.yaw, -0.60174853071594);
        assert_eq!(
            r.accel_flu,
            [-0.094102659076262, -0.46019312035227, 9.8186612751349]
        );
        assert_eq!(
            r.rate_flu,
            [-0.012874651290853, 0.0077612719311024, -0.0042005409081228]
        );
    }

    #[test]
    fn a_record_with_the_wrong_count_names_its_file_and_line() {
        let short = RECORD.rsplit_once(' ').unwrap().0;
        let err = parse(short, Path::new("0000000007.txt"))
            .unwrap_err()
            .to_string();
        assert_eq!(err, "0000000007.txt:1: oxts: expected 30 numbers, found 29");
    }

    #[test]
    fn the_first_pose_is_at_the_origin_facing_its_yaw_and_east_is_x() {
        let a = parse(RECORD, Path::new("a")).unwrap();
        // 10 m further east: longitude grows by 10 / (scale · R) radians.
        let scale = mercator_scale(a.lat);
        let b = Oxts {
            lon: a.lon + (10.0 / (scale * EARTH_RADIUS_M)).to_degrees(),
            ..a
        };
        let poses = world_from_imu(&[a, b]);
        assert!(poses[0].translation.vector.norm() < 1e-12);
        let east = poses[1].translation.vector;
        assert!(
            (east - Vector3::new(10.0, 0.0, 0.0)).norm() < 1e-6,
            "{east}"
        );
        let forward = poses[0].rotation * Vector3::x();
        let heading = forward.y.atan2(forward.x);
        assert!((heading - a.yaw).abs() < 1e-3, "{heading}");
    }
}
