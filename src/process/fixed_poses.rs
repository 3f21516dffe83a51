//! The poses of a pass that writes after a first: what the first pass found for each cloud,
//! corrected by loop closure; or, for the writer beside the first pass, each as it is found.
//! A cloud the first pass could not pose is skipped again, for the same reason.

use std::cell::OnceCell;
use std::sync::Arc;

use super::feed::{Feed, FirstPose, Frames};
use super::odometry_poses::Matched;
use super::pose_mode::PoseMode;
use super::prepare::Pending;
use crate::math::Isometry;
use crate::odometry::deskew;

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

/// Poses from a first pass.
pub(super) struct FixedPoses {
    /// Per cloud index, known before the pass; empty when they come from `feed`.
    poses: Vec<Option<Result<FixedPose, String>>>,
    /// The first pass's poses as it finds them, uncorrected.
    feed: Option<Arc<Feed>>,
    first: OnceCell<FirstPass>,
    mode: PoseMode,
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
                        corrected(p, c, split)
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
            feed: None,
            mode: first.mode,
            first: OnceCell::from(first),
            deskews,
        }
    }

    /// The poses of a first pass still running in `mode`, as `feed` brings them, with the
    /// clouds' point times wanted if it `deskews`.
    pub fn fed(feed: Arc<Feed>, mode: PoseMode, deskews: bool) -> Self {
        FixedPoses {
            poses: Vec::new(),
            feed: Some(feed),
            first: OnceCell::new(),
            mode,
            deskews,
        }
    }

    /// What the first pass decided for the whole log (waited for, when fed).
    fn first(&self) -> &FirstPass {
        self.first.get_or_init(|| {
            let frames = self.feed.as_ref().and_then(|f| f.wait_frames());
            let frames = frames.unwrap_or(Frames {
                world: String::new(),
                odom_frame: None,
                mode: self.mode,
                fixed_below: Vec::new(),
            });
            FirstPass {
                poses: Vec::new(),
                world: frames.world,
                odom_frame: frames.odom_frame,
                mode: frames.mode,
                fixed_below: frames.fixed_below,
                odometry_counts: None,
            }
        })
    }

    /// The world frame.
    pub fn world(&self) -> &str {
        &self.first().world
    }

    /// The odometry frame below the world frame, when loop closure corrects odometry's own.
    pub fn odom_frame(&self) -> Option<&str> {
        self.first().odom_frame.as_deref()
    }

    /// Where the poses came from.
    pub fn mode(&self) -> PoseMode {
        self.first().mode
    }

    /// The frames fixed below the first cloud's frame.
    pub fn fixed_below(&self) -> &[(String, Isometry)] {
        &self.first().fixed_below
    }

    /// Scan matching's counts: predicted, degenerate, seconds (waited for, when fed).
    pub fn odometry_counts(&self) -> Option<(usize, usize, f64)> {
        match &self.feed {
            Some(feed) => feed.wait_counts(),
            None => self.first().odometry_counts,
        }
    }

    /// The corrected pose of every mapped scan, in order (none when fed).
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
        let unreached = || "the first pass did not reach it".to_string();
        let pose = match &self.feed {
            Some(feed) => {
                let found = feed
                    .wait_pose(cloud.index)
                    .flatten()
                    .ok_or_else(unreached)?;
                let split = self.odom_frame().is_some();
                corrected(found?, Isometry::identity(), split)
            }
            None => {
                let Some(Some(found)) = self.poses.get(cloud.index) else {
                    return Err(unreached());
                };
                found.clone()?
            }
        };
        let deskew_by = pose.matched.as_ref().and_then(|m| m.estimate.deskewed_by);
        if let Some((motion, dt)) = deskew_by {
            if cloud.times.len() == cloud.points.len() {
                deskew::deskew(&mut cloud.points, &cloud.times, &motion, dt);
            }
        }
        Ok(pose)
    }
}

/// `first` corrected by `map_from_odom`; `split` when the world frame is a corrected `map`
/// above `odom`, which keeps odometry's own poses.
fn corrected(first: FirstPose, map_from_odom: Isometry, split: bool) -> FixedPose {
    let c = map_from_odom;
    let mut matched = first.matched;
    if let Some(m) = &mut matched {
        m.warning = None;
        if !split {
            m.estimate.pose = c * m.estimate.pose;
        }
    }
    FixedPose {
        world_from_sensor: c * first.world_from_sensor,
        matched,
        map_from_odom: split.then_some(c),
    }
}
