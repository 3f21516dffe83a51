//! Registration: a scan's points from the sensor's frame into the world's.

use crate::math::Isometry;
use crate::pointcloud::Point;

/// `world_from_sensor` applied to each point in place, in f64, stored as f32.
pub fn register(points: &mut [Point], world_from_sensor: &Isometry) {
    let m = world_from_sensor.to_homogeneous();
    let rows: [[f64; 4]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]));
    let mut rest = points;
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        rest = unsafe { lanes::register(rest, &rows) };
    }
    for p in rest {
        let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
        let at = |r: &[f64; 4]| (r[0] * x + r[1] * y + r[2] * z + r[3]) as f32;
        [p[0], p[1], p[2]] = rows.each_ref().map(at);
    }
}

#[cfg(target_arch = "x86_64")]
mod lanes {
    //! Four points at a time with [`super::register`]'s arithmetic, lane by lane: the same
    //! operations in the same order (no fused multiply-add), so the same results.

    use std::arch::x86_64::*;

    use crate::pointcloud::Point;
    use crate::pointcloud::lanes::{columns, store};

    /// [`super::register`] for the points in whole fours, by the rows of the transform;
    /// returns the rest.
    #[target_feature(enable = "avx2")]
    pub(super) fn register<'p>(points: &'p mut [Point], rows: &[[f64; 4]; 3]) -> &'p mut [Point] {
        let m = rows.map(|r| r.map(|v| _mm256_set1_pd(v)));
        let (fours, rest) = points.as_chunks_mut::<4>();
        for four in fours {
            let [xs, ys, zs, intensity] = columns(four);
            let [x, y, z] = [xs, ys, zs].map(|v| _mm256_cvtps_pd(v));
            let at = |r: &[__m256d; 4]| {
                let sum = _mm256_add_pd(_mm256_mul_pd(r[0], x), _mm256_mul_pd(r[1], y));
                let sum = _mm256_add_pd(sum, _mm256_mul_pd(r[2], z));
                _mm256_cvtpd_ps(_mm256_add_pd(sum, r[3]))
            };
            let [xs, ys, zs] = m.each_ref().map(at);
            store([xs, ys, zs, intensity], four);
        }
        rest
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four points at a time (where the CPU can) and one by one: the same bits.
    #[test]
    fn registration_four_at_a_time_is_registration_one_by_one() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let pose = Isometry::from_parts(
            crate::math::Translation3::new(1234.5, -87.25, 3.0),
            crate::math::UnitQuaternion::from_euler_angles(0.01, -0.02, 2.3),
        );
        let points: Vec<Point> = (0..4003)
            .map(|_| {
                let mut c = |s: f32| rng.random_range(-s..s);
                [c(80.0), c(80.0), c(5.0), c(1.0)]
            })
            .collect();
        let mut together = points.clone();
        register(&mut together, &pose);
        let m = pose.to_homogeneous();
        for (p, q) in points.iter().zip(&together) {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            let at = |r: usize| (m[(r, 0)] * x + m[(r, 1)] * y + m[(r, 2)] * z + m[(r, 3)]) as f32;
            let one = [at(0), at(1), at(2), p[3]];
            assert_eq!(one.map(f32::to_bits), q.map(f32::to_bits), "{p:?}");
        }
    }

    #[test]
    fn registration_applies_rotation_then_translation() {
        let pose = Isometry::from_parts(
            crate::math::Translation3::new(1.0, 2.0, 3.0),
            crate::math::UnitQuaternion::from_axis_angle(
                &crate::math::Vector3::z_axis(),
                std::f64::consts::FRAC_PI_2,
            ),
        );
        let mut out = [[1.0, 0.0, 0.0, 0.5]];
        register(&mut out, &pose);
        assert!(
            (out[0][0] - 1.0).abs() < 1e-6
                && (out[0][1] - 3.0).abs() < 1e-6
                && out[0][2] == 3.0
                && out[0][3] == 0.5
        );
    }
}
