//! The start of a drive: the motion a trial run over the first scans settled on, handed to
//! the real run as its second scan's prediction.

use super::Odometry;
use crate::math::Isometry;

impl Odometry {
    /// The motion from the scan before the last to the last, and the seconds it took: what
    /// the next scan's prediction is scaled from.
    pub fn last_motion(&self) -> Option<(Isometry, f64)> {
        self.motion
    }

    /// Before the first scan: the motion (over `dt` seconds) the second scan's prediction is
    /// scaled from, instead of none. That prediction's error is not counted in the threshold:
    /// it measures the trial's motion, not the model's.
    pub fn seed_motion(&mut self, motion: Isometry, dt: f64) {
        if self.last.is_none() && dt > 0.0 {
            self.motion = Some((motion, dt));
            self.seeded = true;
        }
    }
}
