//! The second pass's poses: what the first pass found for each cloud, corrected by loop
//! closure. A cloud the first pass could not pose is skipped again, for the same reason.

use super::odometry_poses::Matched;
use super::poses::PoseMode;
use super::prepare::Pending;
use crate::math::Isometry;
use crate::odometry::deskew;

/// A cloud as the first pass posed it.
#[derive(Debug, Clone)]
pub(super) struct FirstPose {
    /// `world_from_sensor`.
    pub world_from_sensor: Isometry,
    /// With scan matching, what its Odometry message needs (the pose in the odometry frame).
    pub matched: Option<Matched>,
}

/// A cloud's pose for the second pass.
#[derive(Debug, Clone)]
pub(super) struct FixedPose {
    /// `world_from_sensor`, corrected.
    pub world_from_sensor: Isometry,
    /// What its Odometry message needs.
    pub matched: Option<Matched>,
    /// `map_from_odom`, where the world frame is a corrected `map` above `odom`.
    pub map_from_odom: Option<Isometry>,
}

/// What the first pass decided, for the second.
#[derive(Debug, Clone)]
pub(super) struct FirstPass {
    /// Per cloud index: its pose, or why it had none (`None` for a malformed cloud).
    pub poses: Vec<Option<Result<FirstPose, String>>>,
    /// The world frame.
    pub world: String,
    /// The odometry frame below it, when loop closure corrects odometry's own frame.
    pub odom_frame: Option<String>,
    /// Where the poses came from.
    pub mode: PoseMode,
    /// The frames fixed below the first cloud's frame.
    pub fixed_below: Vec<(String, Isometry)>,
    /// Scan matching's counts: predicted, degenerate, seconds.
    pub odometry_counts: Option<(usize, usize, f64)>,
}

/// Poses known before the pass.
pub(super) struct FixedPoses {
    poses: Vec<Option<Result<FixedPose, String>>>,
    pub first: FirstPass,
    deskews: bool,
}

impl FixedPoses {
    /// The first pass's poses, each mapped scan's corrected by `map_from_odom` (in mapped
    /// order), if loop closure gave corrections.
    pub fn new(mut first: FirstPass, map_from_odom: Option<&[Isometry]>) -> Self {
        let split = first.odom_frame.is_some();
        let mut corrections = map_from_odom.map(|c| c.iter());
        let poses = std::mem::take(&mut first.poses)
            .into_iter()
            .map(|p| {
                p.map(|p| {
                    p.map(|p| {
                        let c = corrections
                            .as_mut()
                            .and_then(|c| c.next())
                            .copied()
                            .unwrap_or_else(Isometry::identity);
                        let mut matched = p.matched;
                        if let Some(m) = &mut matched {
                            m.warning = None;
                            if !split {
                                m.estimate.pose = c * m.estimate.pose;
                            }
                        }
                        FixedPose {
                            world_from_sensor: c * p.world_from_sensor,
                            matched,
                            map_from_odom: split.then_some(c),
                        }
                    })
                })
            })
            .collect::<Vec<_>>();
        let deskews = poses.iter().flatten().flatten().any(|p| {
            p.matched
                .as_ref()
                .is_some_and(|m| m.estimate.deskewed_by.is_some())
        });
        FixedPoses {
            poses,
            first,
            deskews,
        }
    }

    /// The corrected pose of every mapped scan, in order.
    pub fn mapped_poses(&self) -> Vec<Isometry> {
        self.poses
            .iter()
            .flatten()
            .flatten()
            .map(|p| p.world_from_sensor)
            .collect()
    }

    /// Whether clouds' per-point times are wanted, to deskew them as the first pass did.
    pub fn wants_point_times(&self) -> bool {
        self.deskews
    }

    /// The pose of `cloud`, its points deskewed as the first pass had them; why not, if the
    /// first pass had none.
    pub fn pose(&self, cloud: &mut Pending) -> Result<FixedPose, String> {
        let Some(Some(found)) = self.poses.get(cloud.index) else {
            return Err("the first pass did not reach it".into());
        };
        let pose = found.clone()?;
        let deskew_by = pose.matched.as_ref().and_then(|m| m.estimate.deskewed_by);
        if let Some((motion, dt)) = deskew_by {
            if cloud.times.len() == cloud.points.len() {
                deskew::deskew(&mut cloud.points, &cloud.times, &motion, dt);
            }
        }
        Ok(pose)
    }
}
