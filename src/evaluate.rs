//! How far an estimated trajectory is from the truth, as the KITTI odometry devkit measures it
//! (relative errors over segments of fixed path length), and as the absolute trajectory error
//! after a rigid alignment (what `evo_ape` reports without scale).
//!
//! Both trajectories are the poses of one frame at the same instants, pose `i` of one matching
//! pose `i` of the other.

use crate::math::{Isometry, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

/// The devkit's segment lengths for full KITTI drives, m.
pub const KITTI_LENGTHS: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];

/// Segments start at every this many frames, as in the devkit.
pub const SEGMENT_STEP: usize = 10;

/// The segment lengths for a drive whose true path is `length` m: the devkit's when it is
/// longer than 800 m, else eight equal steps up to 80% of it.
///
/// ```
/// assert_eq!(scanmap::evaluate::lengths_for(2000.0), scanmap::evaluate::KITTI_LENGTHS);
/// assert_eq!(scanmap::evaluate::lengths_for(100.0)[..2], [10.0, 20.0]);
/// ```
pub fn lengths_for(length: f64) -> [f64; 8] {
    if length > KITTI_LENGTHS[7] {
        KITTI_LENGTHS
    } else {
        std::array::from_fn(|i| 0.1 * length * (i + 1) as f64)
    }
}

/// The pairs of poses `(truth index, estimate index)` at the same instants: by stamp (within
/// `slack` seconds) when both have stamps, else by position, which needs as many of each.
pub fn pair_up(
    truth_stamps: Option<&[f64]>,
    estimate_stamps: Option<&[f64]>,
    truth_len: usize,
    estimate_len: usize,
    slack: f64,
) -> Result<Vec<(usize, usize)>, String> {
    match (truth_stamps, estimate_stamps) {
        (Some(t), Some(e)) => {
            let mut pairs = Vec::new();
            let mut j = 0;
            for (i, stamp) in t.iter().enumerate() {
                while j + 1 < e.len() && (e[j + 1] - stamp).abs() <= (e[j] - stamp).abs() {
                    j += 1;
                }
                if e.get(j).is_some_and(|s| (s - stamp).abs() <= slack) {
                    pairs.push((i, j));
                }
            }
            Ok(pairs)
        }
        _ if truth_len == estimate_len => Ok((0..truth_len).map(|i| (i, i)).collect()),
        _ => Err(format!(
            "the truth has {truth_len} poses and the estimate {estimate_len}; without stamps in \
             both, poses are paired by line, so the counts must match"
        )),
    }
}

/// The error of one segment of the trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentError {
    /// Its first frame.
    pub first: usize,
    /// Its length along the true path, m (the length asked for).
    pub length: f64,
    /// Translation error over the segment, per metre of it (0.01 is 1%).
    pub translation: f64,
    /// Rotation error over the segment, radians per metre.
    pub rotation: f64,
}

/// The distance along `poses` from the first to each, m.
pub fn path_lengths(poses: &[Isometry]) -> Vec<f64> {
    let mut out = Vec::with_capacity(poses.len());
    let mut total = 0.0;
    for (i, pose) in poses.iter().enumerate() {
        if i > 0 {
            total += (pose.translation.vector - poses[i - 1].translation.vector).norm();
        }
        out.push(total);
    }
    out
}

/// The errors of every segment: one starting at every [`SEGMENT_STEP`]-th frame for each of
/// `lengths`, ending at the first frame more than that length along the true path; segments
/// that would run past the end are left out. The error pose of a segment from `i` to `j` is
/// `(est_i⁻¹ · est_j)⁻¹ · (truth_i⁻¹ · truth_j)`.
pub fn segment_errors(
    truth: &[Isometry],
    estimate: &[Isometry],
    lengths: &[f64],
) -> Vec<SegmentError> {
    let n = truth.len().min(estimate.len());
    let along = path_lengths(&truth[..n]);
    let mut out = Vec::new();
    for first in (0..n).step_by(SEGMENT_STEP) {
        for &length in lengths {
            let Some(last) = (first..n).find(|&j| along[j] > along[first] + length) else {
                continue;
            };
            let true_delta = truth[first].inverse() * truth[last];
            let estimated_delta = estimate[first].inverse() * estimate[last];
            let error = estimated_delta.inverse() * true_delta;
            out.push(SegmentError {
                first,
                length,
                translation: error.translation.vector.norm() / length,
                rotation: rotation_angle(&error) / length,
            });
        }
    }
    out
}

/// The angle of a pose's rotation: what the devkit works out from the trace
/// (`acos((tr R − 1) / 2)`), here from the quaternion's halves, which keeps small angles exact
/// where the arc cosine near 1 would turn rounding into micro-radians.
fn rotation_angle(pose: &Isometry) -> f64 {
    let q = pose.rotation.quaternion();
    2.0 * q.imag().norm().atan2(q.scalar().abs())
}

/// The mean relative translation error over every segment, per metre (0.01 is 1%), and the
/// mean rotation error, radians per metre; `None` if the trajectory is shorter than every
/// length.
pub fn relative_error(
    truth: &[Isometry],
    estimate: &[Isometry],
    lengths: &[f64],
) -> Option<(f64, f64)> {
    let errors = segment_errors(truth, estimate, lengths);
    if errors.is_empty() {
        return None;
    }
    let n = errors.len() as f64;
    let translation = errors.iter().map(|e| e.translation).sum::<f64>() / n;
    let rotation = errors.iter().map(|e| e.rotation).sum::<f64>() / n;
    Some((translation, rotation))
}

/// The rigid transform (rotation and translation, no scale) that best takes the estimated
/// positions onto the true ones, in the least-squares sense (Umeyama 1991, Horn 1987):
/// `truth ≈ aligned · estimate`.
pub fn rigid_alignment(truth: &[Point3<f64>], estimate: &[Point3<f64>]) -> Isometry {
    let n = truth.len().min(estimate.len());
    if n == 0 {
        return Isometry::identity();
    }
    let mean = |points: &[Point3<f64>]| {
        points[..n].iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64
    };
    let (mean_t, mean_e) = (mean(truth), mean(estimate));
    let mut covariance = Matrix3::zeros();
    for (t, e) in truth[..n].iter().zip(&estimate[..n]) {
        covariance += (t.coords - mean_t) * (e.coords - mean_e).transpose();
    }
    let svd = covariance.svd(true, true);
    let (u, v_t) = (svd.u.expect("requested"), svd.v_t.expect("requested"));
    // A reflection is no rotation: flip the axis of the smallest singular value.
    let mut s = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let rotation = nalgebra::Rotation3::from_matrix_unchecked(u * s * v_t);
    let translation = mean_t - rotation * mean_e;
    Isometry::from_parts(
        Translation3::from(translation),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// The absolute trajectory error: the root mean square distance between the true positions and
/// the estimated ones after [`rigid_alignment`], m.
pub fn absolute_error(truth: &[Isometry], estimate: &[Isometry]) -> f64 {
    let n = truth.len().min(estimate.len());
    if n == 0 {
        return 0.0;
    }
    let position = |p: &Isometry| Point3::from(p.translation.vector);
    let t: Vec<Point3<f64>> = truth[..n].iter().map(position).collect();
    let e: Vec<Point3<f64>> = estimate[..n].iter().map(position).collect();
    let aligned = rigid_alignment(&t, &e);
    let squares: f64 = t
        .iter()
        .zip(&e)
        .map(|(t, e)| (t - aligned * e).norm_squared())
        .sum();
    (squares / n as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight drive along x, `step` m a frame, turning by `yaw` a frame in place.
    fn drive(frames: usize, step: f64, yaw: f64) -> Vec<Isometry> {
        (0..frames)
            .map(|i| {
                Isometry::from_parts(
                    Translation3::new(step * i as f64, 0.0, 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw * i as f64),
                )
            })
            .collect()
    }

    #[test]
    fn path_lengths_add_up_the_steps() {
        let lengths = path_lengths(&drive(4, 2.0, 0.0));
        assert_eq!(lengths, [0.0, 2.0, 4.0, 6.0]);
    }

    #[test]
    fn a_perfect_estimate_has_no_error() {
        let truth = drive(300, 1.0, 0.01);
        let (t, r) = relative_error(&truth, &truth, &KITTI_LENGTHS).unwrap();
        assert!(t.abs() < 1e-12 && r.abs() < 1e-12, "{t} {r}");
        assert!(absolute_error(&truth, &truth) < 1e-12);
    }

    #[test]
    fn an_estimate_one_percent_too_long_has_a_translation_error_of_one_percent() {
        // 1 m a frame, estimated 1.01 m: a segment ends at the first frame past its length, so
        // a 100 m segment spans 101 frames, 101 m true and 102.01 m estimated: |E| = 1.01 m.
        let (truth, estimate) = (drive(400, 1.0, 0.0), drive(400, 1.01, 0.0));
        let errors = segment_errors(&truth, &estimate, &[100.0]);
        // Segments start at 0, 10, … and need 101 more frames: starts 0..=290.
        assert_eq!(errors.len(), 30);
        for e in &errors {
            assert!((e.translation - 1.01 / 100.0).abs() < 1e-12, "{e:?}");
            assert!(e.rotation.abs() < 1e-12);
        }
    }

    #[test]
    fn a_trajectory_turned_and_moved_as_a_whole_has_no_error_of_either_kind() {
        // The relative motions are the truth's, and the alignment takes the turn back.
        let truth = drive(200, 1.0, 0.02);
        let moved = Isometry::from_parts(
            Translation3::new(5.0, -1.0, 0.5),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1),
        );
        let estimate: Vec<Isometry> = truth.iter().map(|p| moved * p).collect();
        let (t, r) = relative_error(&truth, &estimate, &[100.0]).unwrap();
        assert!(t < 1e-12 && r < 1e-12, "{t} {r}");
        assert!(absolute_error(&truth, &estimate) < 1e-9);
    }

    #[test]
    fn a_yaw_drift_is_a_rotation_error_per_metre() {
        // 0.001 rad a frame of heading the truth does not have, 1 m a frame: over a segment of
        // 101 frames (100 m asked) the estimate has turned by 0.101 rad.
        let (truth, estimate) = (drive(300, 1.0, 0.0), drive(300, 1.0, 0.001));
        for e in segment_errors(&truth, &estimate, &[100.0]) {
            assert!((e.rotation - 0.101 / 100.0).abs() < 1e-9, "{e:?}");
        }
    }

    #[test]
    fn the_absolute_error_after_alignment_is_the_part_no_rigid_motion_explains() {
        // The corners of a unit square, the estimate lifted by +h and −h in turn: no rigid
        // motion takes that away, and the best one leaves every corner h off.
        let truth: Vec<Isometry> = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
            .iter()
            .map(|&(x, y)| Isometry::translation(x, y, 0.0))
            .collect();
        let h = 0.05;
        let estimate: Vec<Isometry> = truth
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let lift = if i % 2 == 0 { h } else { -h };
                Isometry::translation(0.0, 0.0, lift) * p
            })
            .collect();
        assert!((absolute_error(&truth, &estimate) - h).abs() < 1e-12);
        // Shifted and turned as a whole, the same.
        let moved = Isometry::from_parts(
            Translation3::new(3.0, -2.0, 1.0),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7),
        );
        let far: Vec<Isometry> = estimate.iter().map(|p| moved * p).collect();
        assert!((absolute_error(&truth, &far) - h).abs() < 1e-9);
    }

    #[test]
    fn a_trajectory_shorter_than_every_length_has_no_relative_error() {
        let truth = drive(50, 1.0, 0.0);
        assert_eq!(relative_error(&truth, &truth, &KITTI_LENGTHS), None);
    }
}
