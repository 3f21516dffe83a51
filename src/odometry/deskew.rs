//! Deskewing: a spinning LiDAR captures its points over the sweep while it moves, so a scan
//! taken as one rigid snapshot is bent by the motion. Each point is moved to where the sensor
//! would have seen it at the cloud's stamp, assuming the sensor kept the velocity of the last
//! motion between scans.

use super::motion::scaled;
use crate::math::{Isometry, Point3};
use crate::pointcloud::Point;

/// Moves each of `points` (sensor frame), captured `offsets[i]` seconds after the stamp
/// (negative: before), into the sensor frame at the stamp, for a sensor that moved by `motion`
/// in `dt` seconds.
///
/// The motion is worked out for [`STEPS`] moments spread over the points' times, and each
/// point takes the nearest: at most 1/(2·STEPS) of the sweep's motion off.
pub fn deskew(points: &mut [Point], offsets: &[f32], motion: &Isometry, dt: f64) {
    let (low, high) = offsets
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &t| {
            (l.min(t), h.max(t))
        });
    if !(low.is_finite() && high.is_finite()) {
        return;
    }
    let span = (high - low) as f64;
    let step = span / (STEPS - 1) as f64;
    // stamp_from_point: where the sensor was at each moment, seen from the stamp.
    let at: Vec<Isometry> = (0..STEPS)
        .map(|i| scaled(motion, dt, low as f64 + step * i as f64))
        .collect();
    for (p, &offset) in points.iter_mut().zip(offsets) {
        let i = if step > 0.0 {
            (((offset - low) as f64 / step).round() as usize).min(STEPS - 1)
        } else {
            0
        };
        let q = at[i] * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        p[0] = q.x as f32;
        p[1] = q.y as f32;
        p[2] = q.z as f32;
    }
}

/// Moments of the sweep the motion is worked out for.
pub const STEPS: usize = 2048;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vector3;

    #[test]
    fn a_point_seen_later_moves_back_by_the_motion_since_the_stamp() {
        // The sensor drives 1 m/s along x; a wall 10 m ahead is seen 0.05 s after the stamp,
        // from 0.05 m further on: 9.95 m away. At the stamp it is 10 m away.
        let motion = Isometry::translation(0.1, 0.0, 0.0);
        let mut points = [[9.95f32, 0.0, 0.0, 0.0]];
        deskew(&mut points, &[0.05], &motion, 0.1);
        assert!((points[0][0] - 10.0).abs() < 1e-5);
        // A turn: seen after a quarter of a 90° turn, the point is turned back.
        let turn = Isometry::rotation(Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        let mut points = [[1.0f32, 0.0, 0.0, 0.0]];
        deskew(&mut points, &[0.25], &turn, 1.0);
        let a = std::f32::consts::FRAC_PI_8;
        assert!((points[0][0] - a.cos()).abs() < 1e-6 && (points[0][1] - a.sin()).abs() < 1e-6);
    }
}
