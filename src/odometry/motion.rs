//! Motion between scans: the constant-velocity prediction, scaled by the time between them,
//! and the adaptive correspondence threshold from how far predictions were off.

use crate::math::{Isometry, Translation3, UnitQuaternion, Vector3};

/// The motion `delta` (over `dt` seconds) scaled to `to_dt` seconds: its translation and its
/// rotation vector alike. For the small motions between scans this is the constant-velocity
/// motion to second order.
///
/// ```
/// use scanmap::math::{Isometry, Translation3, UnitQuaternion, Vector3};
/// let delta = Isometry::from_parts(
///     Translation3::new(1.0, 0.0, 0.0),
///     UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1),
/// );
/// let twice = scanmap::odometry::motion::scaled(&delta, 0.1, 0.2);
/// assert!((twice.translation.vector.x - 2.0).abs() < 1e-12);
/// assert!((twice.rotation.angle() - 0.2).abs() < 1e-12);
/// ```
pub fn scaled(delta: &Isometry, dt: f64, to_dt: f64) -> Isometry {
    if dt <= 0.0 || !to_dt.is_finite() {
        return *delta;
    }
    let f = to_dt / dt;
    Isometry::from_parts(
        Translation3::from(delta.translation.vector * f),
        UnitQuaternion::from_scaled_axis(delta.rotation.scaled_axis() * f),
    )
}

/// The rigid motion of a small twist `[translation; rotation vector]`, applied on the left.
pub fn exp(twist: &nalgebra::Vector6<f64>) -> Isometry {
    Isometry::from_parts(
        Translation3::new(twist[0], twist[1], twist[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(twist[3], twist[4], twist[5])),
    )
}

/// How far a correction moves points out to `range` metres: its translation plus the chord
/// its rotation sweeps at that range.
pub fn reach(correction: &Isometry, range: f64) -> f64 {
    correction.translation.vector.norm() + 2.0 * range * (correction.rotation.angle() / 2.0).sin()
}

/// The correspondence threshold's scale σ: the root mean square of how far the predictions
/// were off (as [`reach`] at the maximum range), over the scans that moved; a given value
/// before any.
#[derive(Debug, Clone)]
pub struct AdaptiveThreshold {
    initial: f64,
    min_motion: f64,
    range: f64,
    sum_squares: f64,
    count: u64,
}

impl AdaptiveThreshold {
    /// σ starts at `initial`; scans that moved less than `min_motion` do not count; errors are
    /// measured at `range`.
    pub fn new(initial: f64, min_motion: f64, range: f64) -> Self {
        AdaptiveThreshold {
            initial,
            min_motion,
            range,
            sum_squares: 0.0,
            count: 0,
        }
    }

    /// Counts how far `prediction` was from `estimate`, given the `motion` since the last scan.
    pub fn update(&mut self, prediction: &Isometry, estimate: &Isometry, motion: &Isometry) {
        if motion.translation.vector.norm() < self.min_motion {
            return;
        }
        let error = reach(&(prediction.inverse() * estimate), self.range);
        if error.is_finite() {
            self.sum_squares += error * error;
            self.count += 1;
        }
    }

    /// Whether σ is still the initial one: no prediction has been judged yet.
    pub fn is_initial(&self) -> bool {
        self.count == 0
    }

    /// σ now.
    pub fn sigma(&self) -> f64 {
        if self.count == 0 {
            self.initial
        } else {
            (self.sum_squares / self.count as f64).sqrt()
        }
    }
}

/// The median of `values`, if any (the upper one of an even count).
pub fn median(values: &std::collections::VecDeque<f64>) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut sorted: Vec<f64> = values.iter().copied().collect();
    sorted.sort_by(f64::total_cmp);
    Some(sorted[sorted.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_threshold_follows_the_prediction_errors_of_moving_scans() {
        let mut t = AdaptiveThreshold::new(2.0, 0.1, 100.0);
        assert_eq!(t.sigma(), 2.0);
        let moved = Isometry::translation(1.0, 0.0, 0.0);
        let off = |x: f64| Isometry::translation(x, 0.0, 0.0);
        t.update(&off(0.0), &off(0.3), &moved);
        t.update(&off(0.0), &off(0.4), &moved);
        assert!((t.sigma() - (0.125f64).sqrt()).abs() < 1e-12);
        // Standing still does not count.
        t.update(&off(0.0), &off(5.0), &Isometry::identity());
        assert!((t.sigma() - (0.125f64).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn a_rotation_error_counts_as_its_chord_at_the_range() {
        let turn = Isometry::rotation(Vector3::new(0.0, 0.0, 0.01));
        assert!((reach(&turn, 100.0) - 200.0 * 0.005f64.sin()).abs() < 1e-12);
    }
}
