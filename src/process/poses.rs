//! Where each cloud's pose comes from (`--poses`): TF in the log, scan matching, or TF refined
//! by scan matching; `auto` picks TF or scan matching at the first cloud. A source says when a
//! waiting cloud can be posed, poses it, and decides the world frame at the first cloud.

use std::collections::VecDeque;

use super::fixed_poses::FixedPoses;
use super::odometry_poses::{Matched, OdometryPoses};
pub(super) use super::pose_mode::PoseMode;
use super::prepare::Pending;
use super::tf_poses::{TfPoses, Waiting};
use crate::loops::{LoopCloser, LoopParams};
use crate::math::Isometry;
use crate::mcap_io::InputMessage;
use crate::odometry::OdometryParams;
use crate::tf::TfParams;

/// A cloud's pose, and with odometry what its Odometry message needs.
pub(super) struct Posed {
    pub world_from_sensor: Isometry,
    pub matched: Option<Matched>,
    /// `map_from_odom`, when the world frame is a corrected `map` above odometry's `odom`.
    pub map_from_odom: Option<Isometry>,
}

/// Why a cloud got no pose.
pub(super) enum Unposed {
    /// TF has no transform for it.
    Tf(crate::tf::LookupError),
    /// Scan matching skipped it.
    Odometry(crate::odometry::Skipped),
    /// The first pass had no pose for it, for this reason.
    Again(String),
}

impl std::fmt::Display for Unposed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unposed::Tf(e) => e.fmt(f),
            Unposed::Odometry(e) => e.fmt(f),
            Unposed::Again(e) => e.fmt(f),
        }
    }
}

/// Where poses come from, as the run goes.
pub(super) enum PoseSource {
    /// TF in the log.
    Tf(TfPoses),
    /// Scan matching (with TF's guesses, for tf-init).
    Odometry(Box<OdometryPoses>),
    /// TF until the first cloud is ready, then [`PoseSource::Tf`] or [`PoseSource::Odometry`].
    Auto(
        TfPoses,
        Box<(OdometryParams, Option<LoopParams>)>,
        Option<String>,
    ),
    /// What a first pass found, corrected.
    Fixed(Box<FixedPoses>),
}

impl PoseSource {
    /// The source of `mode`, in `asked` (the world frame), with TF of `tf` waiting `wait_ns`;
    /// scan matching closes loops with `loops`.
    pub fn new(
        mode: PoseMode,
        tf: TfParams,
        asked: Option<String>,
        wait_ns: u64,
        odometry: OdometryParams,
        loops: Option<LoopParams>,
    ) -> Self {
        let tf_poses = || TfPoses::new(tf.clone(), asked.clone(), wait_ns);
        match mode {
            PoseMode::Tf => PoseSource::Tf(tf_poses()),
            PoseMode::Odometry => {
                PoseSource::Odometry(Box::new(OdometryPoses::new(odometry, asked, None, loops)))
            }
            PoseMode::TfInit => PoseSource::Odometry(Box::new(OdometryPoses::new(
                odometry,
                None,
                Some(tf_poses()),
                loops,
            ))),
            PoseMode::Auto => PoseSource::Auto(tf_poses(), Box::new((odometry, loops)), asked),
        }
    }

    fn tf(&self) -> Option<&TfPoses> {
        match self {
            PoseSource::Tf(s) | PoseSource::Auto(s, ..) => Some(s),
            PoseSource::Odometry(o) => o.tf.as_ref(),
            PoseSource::Fixed(_) => None,
        }
    }

    /// Whether loop closure has accepted a revisit so far.
    pub fn closed_loop(&self) -> bool {
        match self {
            PoseSource::Odometry(o) => o.loops.as_ref().is_some_and(LoopCloser::closed),
            _ => false,
        }
    }

    /// Whether a loop may close: scan matching with loop closure poses the clouds.
    pub fn closes_loops(&self) -> bool {
        matches!(self, PoseSource::Odometry(o) if o.loops.is_some())
    }

    /// The loop closer, once the run is over.
    pub fn take_loops(&mut self) -> Option<LoopCloser> {
        match self {
            PoseSource::Odometry(o) => o.loops.take(),
            _ => None,
        }
    }

    /// The odometry frame below the world frame, when loop closure corrects odometry's own.
    pub fn odom_frame(&self) -> Option<&str> {
        match self {
            PoseSource::Odometry(o) => o.odom_frame.as_deref(),
            PoseSource::Fixed(f) => f.odom_frame(),
            _ => None,
        }
    }

    /// Takes in what the source learns from a message that is no cloud: `None` if it has
    /// nothing to learn from it, else what was wrong with it.
    pub fn take(&mut self, message: &InputMessage<'_>) -> Option<Vec<String>> {
        match self {
            PoseSource::Tf(s) | PoseSource::Auto(s, ..) => s.take(message),
            PoseSource::Odometry(o) => o.tf.as_mut().and_then(|s| s.take(message)),
            PoseSource::Fixed(_) => None,
        }
    }

    /// Whether `cloud` can be posed now (or has waited long enough) at log time `now`, with
    /// `waiting` clouds waiting.
    pub fn ready(&self, cloud: Waiting<'_>, now: u64, waiting: usize) -> bool {
        self.tf().is_none_or(|s| s.ready(cloud, now, waiting))
    }

    /// With `auto`, decides between TF and odometry at the first cloud, `frame` at `stamp_ns`:
    /// which, and why, for the user.
    pub fn decide(&mut self, frame: &str, stamp_ns: u64) -> Option<String> {
        let PoseSource::Auto(tf, ..) = self else {
            return None;
        };
        let connected = tf.connects(frame, stamp_ns);
        let PoseSource::Auto(tf, matching, asked) = std::mem::replace(
            self,
            PoseSource::Tf(TfPoses::new(TfParams::default(), None, 0)),
        ) else {
            unreachable!("matched above");
        };
        let (odometry, loops) = *matching;
        if connected {
            *self = PoseSource::Tf(tf);
            Some(format!(
                "poses from TF: it connects frame {frame:?} to a world frame"
            ))
        } else {
            *self =
                PoseSource::Odometry(Box::new(OdometryPoses::new(odometry, asked, None, loops)));
            Some(format!(
                "poses from scan matching: no TF connects frame {frame:?} to a world frame"
            ))
        }
    }

    /// The world frame, deciding it at the first call: with a warning if it falls back to the
    /// root of TF's tree.
    pub fn world(&mut self, sensor_frame: &str) -> (String, Option<String>) {
        match self {
            PoseSource::Tf(s) | PoseSource::Auto(s, ..) => s.world(sensor_frame),
            PoseSource::Odometry(o) => match &mut o.tf {
                Some(s) => {
                    let decided = s.world(sensor_frame);
                    o.world = decided.0.clone();
                    decided
                }
                None => (o.world.clone(), None),
            },
            PoseSource::Fixed(f) => (f.world().to_string(), None),
        }
    }

    /// The world frame decided so far.
    pub fn world_name(&self) -> &str {
        match self {
            PoseSource::Tf(s) | PoseSource::Auto(s, ..) => s.world_name(),
            PoseSource::Odometry(o) => &o.world,
            PoseSource::Fixed(f) => f.world(),
        }
    }

    /// `world_from_sensor` for `cloud`.
    pub fn pose(&mut self, world: &str, cloud: &mut Pending) -> Result<Posed, Unposed> {
        match self {
            PoseSource::Tf(s) | PoseSource::Auto(s, ..) => s
                .pose(world, &cloud.frame, cloud.stamp.to_nanos())
                .map(|world_from_sensor| Posed {
                    world_from_sensor,
                    matched: None,
                    map_from_odom: None,
                })
                .map_err(Unposed::Tf),
            PoseSource::Odometry(o) => {
                let matched = o.pose(cloud).map_err(Unposed::Odometry)?;
                Ok(Posed {
                    world_from_sensor: matched.estimate.pose,
                    map_from_odom: o.odom_frame.as_ref().map(|_| Isometry::identity()),
                    matched: Some(matched),
                })
            }
            PoseSource::Fixed(f) => {
                let fixed = f.pose(cloud).map_err(Unposed::Again)?;
                Ok(Posed {
                    world_from_sensor: fixed.world_from_sensor,
                    matched: fixed.matched,
                    map_from_odom: fixed.map_from_odom,
                })
            }
        }
    }

    /// Whether the first of the clouds `waiting` must wait for more behind it: for odometry's
    /// trial run over the start ([`OdometryPoses::lookahead`]), which runs once they are there
    /// (or the log ends).
    pub fn waits_to_look_ahead(&mut self, waiting: &VecDeque<Pending>, at_end: bool) -> bool {
        let PoseSource::Odometry(o) = self else {
            return false;
        };
        let ahead = o.lookahead();
        if ahead == 0 {
            return false;
        }
        if !at_end && waiting.len() <= ahead {
            return true;
        }
        o.look_ahead(waiting.iter());
        false
    }

    /// Whether clouds' per-point times are wanted: for deskewing, when scan matching may pose
    /// them.
    pub fn wants_point_times(&self) -> bool {
        match self {
            PoseSource::Tf(_) => false,
            PoseSource::Odometry(o) => o.deskews(),
            PoseSource::Auto(_, matching, _) => matching.0.deskew,
            PoseSource::Fixed(f) => f.wants_point_times(),
        }
    }

    /// The frames fixed below `frame`, as `(child, frame_from_child)`.
    pub fn fixed_below(&self, frame: &str) -> Vec<(String, Isometry)> {
        if let PoseSource::Fixed(f) = self {
            return f.fixed_below().to_vec();
        }
        self.tf()
            .map_or_else(Vec::new, |s| s.tf.static_children(frame))
    }

    /// The mode in use: `auto` only before the first cloud.
    pub fn mode(&self) -> PoseMode {
        match self {
            PoseSource::Tf(_) => PoseMode::Tf,
            PoseSource::Odometry(o) if o.tf.is_some() => PoseMode::TfInit,
            PoseSource::Odometry(_) => PoseMode::Odometry,
            PoseSource::Auto(..) => PoseMode::Auto,
            PoseSource::Fixed(f) => f.mode(),
        }
    }

    /// With odometry: scans that kept their prediction, scans with an unconstrained
    /// direction, and the seconds spent matching.
    pub fn odometry_counts(&self) -> Option<(usize, usize, f64)> {
        match self {
            PoseSource::Odometry(o) => Some((o.predicted, o.degenerate, o.seconds)),
            PoseSource::Fixed(f) => f.odometry_counts(),
            _ => None,
        }
    }
}
