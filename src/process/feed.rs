//! The first pass's poses as it finds them, for the writer that maps the scans beside it
//! ([`super::passes`]). The writer waits for each cloud's pose; the first pass abandons it
//! when a loop closes, as its outputs would then be from poses the closure changes.

use std::sync::{Condvar, Mutex, MutexGuard, PoisonError};

use super::odometry_poses::Matched;
use super::pose_mode::PoseMode;
use crate::math::Isometry;

/// A cloud as the first pass posed it.
#[derive(Debug, Clone)]
pub(super) struct FirstPose {
    /// `world_from_sensor`.
    pub world_from_sensor: Isometry,
    /// With scan matching, what its Odometry message needs (the pose in the odometry frame).
    pub matched: Option<Matched>,
}

/// A cloud's pose as the first pass decided it, or why it has none; `None` if the cloud was
/// malformed.
pub(super) type Decided = Option<Result<FirstPose, String>>;

/// The frames the first pass poses in, known once it has posed its first scan.
#[derive(Debug, Clone)]
pub(super) struct Frames {
    /// The world frame.
    pub world: String,
    /// The odometry frame below it, when loop closure corrects odometry's own frame.
    pub odom_frame: Option<String>,
    /// Where the poses come from.
    pub mode: PoseMode,
    /// The frames fixed below the first cloud's frame.
    pub fixed_below: Vec<(String, Isometry)>,
}

/// What the first pass has told so far.
#[derive(Debug, Default)]
struct Told {
    frames: Option<Frames>,
    /// By cloud index; taken out as the writer uses them.
    poses: Vec<Option<Decided>>,
    /// Scan matching's counts (predicted, degenerate, seconds), once the pass is over.
    counts: Option<(usize, usize, f64)>,
    over: bool,
    abandoned: bool,
    /// The writer failed: the first pass stops.
    failed: bool,
}

/// Poses from the first pass to the writer beside it.
#[derive(Debug, Default)]
pub(super) struct Feed {
    told: Mutex<Told>,
    changed: Condvar,
}

impl Feed {
    fn lock(&self) -> MutexGuard<'_, Told> {
        self.told.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn tell(&self, f: impl FnOnce(&mut Told)) {
        f(&mut self.lock());
        self.changed.notify_all();
    }

    /// Waits until `ready` gives something; `None` once the feed is abandoned, or over
    /// without it.
    fn wait<T>(&self, mut ready: impl FnMut(&mut Told) -> Option<T>) -> Option<T> {
        let mut told = self.lock();
        loop {
            if told.abandoned {
                return None;
            }
            if let Some(found) = ready(&mut told) {
                return Some(found);
            }
            if told.over {
                return None;
            }
            told = self
                .changed
                .wait(told)
                .unwrap_or_else(PoisonError::into_inner);
        }
    }

    /// The first pass's frames, once it has posed its first scan.
    pub fn frames(&self, frames: Frames) {
        self.tell(|t| t.frames = Some(frames));
    }

    /// The pose of cloud `index`.
    pub fn pose(&self, index: usize, decided: Decided) {
        self.tell(|t| {
            if t.poses.len() <= index {
                t.poses.resize_with(index + 1, || None);
            }
            t.poses[index] = Some(decided);
        });
    }

    /// The first pass is over: its frames (if no scan told them) and its counts.
    pub fn done(&self, frames: Frames, counts: Option<(usize, usize, f64)>) {
        self.tell(|t| {
            t.frames.get_or_insert(frames);
            t.counts = counts;
            t.over = true;
        });
    }

    /// The writer is to stop: a loop closed, or the first pass failed. Too late once the pass
    /// is over.
    pub fn abandon(&self) {
        self.tell(|t| t.abandoned |= !t.over);
    }

    /// Whether the writer is to stop.
    pub fn abandoned(&self) -> bool {
        self.lock().abandoned
    }

    /// The writer failed on its own (not abandoned): the first pass is to stop.
    pub fn fail(&self) {
        self.tell(|t| t.failed |= !t.abandoned);
    }

    /// Whether the writer failed on its own.
    pub fn failed(&self) -> bool {
        self.lock().failed
    }

    /// The frames, once told.
    pub fn wait_frames(&self) -> Option<Frames> {
        self.wait(|t| t.frames.clone())
    }

    /// The pose of cloud `index`, once decided (taken: it is asked for once).
    pub fn wait_pose(&self, index: usize) -> Option<Decided> {
        self.wait(|t| t.poses.get_mut(index).and_then(Option::take))
    }

    /// Scan matching's counts, once the pass is over.
    pub fn wait_counts(&self) -> Option<(usize, usize, f64)> {
        self.wait(|t| t.over.then_some(t.counts).flatten())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames() -> Frames {
        Frames {
            world: "map".into(),
            odom_frame: Some("odom".into()),
            mode: PoseMode::Odometry,
            fixed_below: Vec::new(),
        }
    }

    #[test]
    fn a_pose_told_later_is_waited_for() {
        let feed = Feed::default();
        std::thread::scope(|s| {
            let waiter = s.spawn(|| feed.wait_pose(3));
            std::thread::sleep(std::time::Duration::from_millis(20));
            feed.pose(3, Some(Err("no TF".into())));
            assert!(matches!(waiter.join().unwrap(), Some(Some(Err(w))) if w == "no TF"));
        });
        // Taken: a second ask waits until the pass is over, and gets nothing.
        feed.done(frames(), Some((1, 2, 0.5)));
        assert!(feed.wait_pose(3).is_none());
        assert_eq!(feed.wait_counts(), Some((1, 2, 0.5)));
        assert_eq!(feed.wait_frames().unwrap().world, "map");
    }

    #[test]
    fn abandoning_wakes_the_writer_but_not_after_the_pass() {
        let feed = Feed::default();
        std::thread::scope(|s| {
            let waiter = s.spawn(|| feed.wait_frames());
            std::thread::sleep(std::time::Duration::from_millis(20));
            feed.abandon();
            assert!(waiter.join().unwrap().is_none());
        });
        assert!(feed.abandoned());
        let over = Feed::default();
        over.done(frames(), None);
        over.abandon();
        assert!(!over.abandoned());
        assert!(over.wait_counts().is_none());
    }
}
