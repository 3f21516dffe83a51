//! A transform tree built from `/tf` and `/tf_static`, looked up at a time with interpolation
//! between neighbouring samples (linear translation, spherical rotation), as tf2 does.

use std::collections::{HashMap, VecDeque};

use crate::math::Isometry;
use crate::ros2::TFMessage;

/// How far a rotation quaternion's norm may be from 1 and still be taken (normalised) as a
/// rotation: ROS quaternions are only nearly unit, but one of norm 0 or 2 is a fault.
pub const QUATERNION_SLACK: f64 = 0.1;

/// How lookups treat time.
#[derive(Debug, Clone)]
pub struct TfParams {
    /// How far past the first or last sample of a moving transform a lookup may reach, using
    /// that sample, in ns. Default 50 ms.
    pub tolerance_ns: u64,
    /// How much history each moving transform keeps, in ns: samples older than this before
    /// its newest are dropped (but the last two). Default 30 s; `u64::MAX` keeps them all.
    pub history_ns: u64,
}

impl Default for TfParams {
    fn default() -> Self {
        TfParams {
            tolerance_ns: 50_000_000,
            history_ns: 30_000_000_000,
        }
    }
}

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    is_static: bool,
    /// (stamp ns, parent_from_child), by stamp.
    samples: VecDeque<(u64, Isometry)>,
}

/// The transforms seen so far.
#[derive(Debug, Clone, Default)]
pub struct TfBuffer {
    params: TfParams,
    edges: HashMap<String, Edge>,
}

/// Why a lookup failed.
#[derive(Debug, Clone, PartialEq, Eq)]
#[allow(missing_docs)] // Fields name the frames and times involved.
pub enum LookupError {
    /// A frame on the way has no transform to its parent (yet).
    UnknownFrame(String),
    /// The two frames are in different trees.
    NotConnected { target: String, source: String },
    /// A moving transform has no samples near the time.
    OutOfRange {
        parent: String,
        child: String,
        time_ns: u64,
        first_ns: u64,
        last_ns: u64,
    },
}

impl std::fmt::Display for LookupError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LookupError::UnknownFrame(frame) => {
                write!(f, "no transform from frame {frame:?} to a parent")
            }
            LookupError::NotConnected { target, source } => {
                write!(
                    f,
                    "frames {target:?} and {source:?} are not connected by transforms"
                )
            }
            LookupError::OutOfRange {
                parent,
                child,
                time_ns,
                first_ns,
                last_ns,
            } => write!(
                f,
                "transform {parent} -> {child} at {:.6} s is outside its samples ({:.6} .. {:.6} s)",
                *time_ns as f64 / 1e9,
                *first_ns as f64 / 1e9,
                *last_ns as f64 / 1e9
            ),
        }
    }
}

impl TfBuffer {
    /// An empty tree.
    pub fn new(params: TfParams) -> Self {
        TfBuffer {
            params,
            edges: HashMap::new(),
        }
    }

    /// Adds the transforms of a `/tf` (`is_static` false) or `/tf_static` message. A
    /// rotation quaternion is normalised if its norm is within [`QUATERNION_SLACK`] of 1;
    /// one further off (or a non-finite number) is not a rotation, and that transform is left
    /// out — returned, one line each, for a warning.
    pub fn insert(&mut self, message: &TFMessage, is_static: bool) -> Vec<String> {
        let mut rejected = Vec::new();
        for t in &message.transforms {
            let parent = t.header.frame_id.trim_start_matches('/').to_string();
            let child = t.child_frame_id.trim_start_matches('/').to_string();
            let stamp = t.header.stamp.to_nanos();
            let (q, v) = (t.transform.rotation, t.transform.translation);
            let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
            let finite = [v.x, v.y, v.z].iter().all(|c| c.is_finite());
            // A NaN norm is no rotation either.
            let unit = norm.is_finite() && (norm - 1.0).abs() <= QUATERNION_SLACK;
            if !finite || !unit {
                rejected.push(format!(
                    "transform {parent} -> {child} at {:.6} s left out: rotation ({}, {}, {}, {}) \
                     has norm {norm}, not 1, or the translation is not finite",
                    stamp as f64 / 1e9,
                    q.x,
                    q.y,
                    q.z,
                    q.w
                ));
                continue;
            }
            let iso = t.transform.to_isometry();
            let edge = self.edges.entry(child).or_insert_with(|| Edge {
                parent: parent.clone(),
                is_static,
                samples: VecDeque::new(),
            });
            edge.parent = parent;
            edge.is_static = is_static;
            if is_static {
                edge.samples.clear();
                edge.samples.push_back((stamp, iso));
                continue;
            }
            let at = edge.samples.partition_point(|(s, _)| *s <= stamp);
            if at > 0 && edge.samples[at - 1].0 == stamp {
                edge.samples[at - 1].1 = iso;
            } else {
                edge.samples.insert(at, (stamp, iso));
            }
            // Samples are by stamp, so the difference cannot wrap; `history_ns` may be
            // `u64::MAX` (keep every sample).
            let newest = edge.samples.back().map_or(0, |s| s.0);
            while edge.samples.len() > 2 && newest - edge.samples[0].0 > self.params.history_ns {
                edge.samples.pop_front();
            }
        }
        rejected
    }

    /// The frames from `frame` up to its root, `frame` first.
    fn chain(&self, frame: &str) -> Vec<String> {
        let mut chain = vec![frame.to_string()];
        while let Some(edge) = self.edges.get(chain.last().unwrap()) {
            if chain.contains(&edge.parent) || chain.len() > 256 {
                break;
            }
            chain.push(edge.parent.clone());
        }
        chain
    }

    /// The longest interval between the last two samples of the moving transforms from
    /// `source` up to its ancestor `target`, in ns: how long the next sample may take to come.
    /// `Some(0)` if every transform on the way is static or `target` is no ancestor; `None` if
    /// a moving one has a single sample so far, so its rate is not known yet.
    pub fn sample_interval(&self, source: &str, target: &str) -> Option<u64> {
        let chain = self.chain(source.trim_start_matches('/'));
        let Some(depth) = chain
            .iter()
            .position(|f| f == target.trim_start_matches('/'))
        else {
            return Some(0);
        };
        chain[..depth]
            .iter()
            .map(|child| &self.edges[child])
            .filter(|edge| !edge.is_static)
            .map(|edge| match edge.samples.len() {
                n @ 2.. => Some(edge.samples[n - 1].0 - edge.samples[n - 2].0),
                _ => None,
            })
            .try_fold(0, |longest, interval| Some(longest.max(interval?)))
    }

    /// The frames fixed (by `/tf_static`) directly below `parent`, each with
    /// `parent_from_child`, by name.
    pub fn static_children(&self, parent: &str) -> Vec<(String, Isometry)> {
        let mut out: Vec<(String, Isometry)> = self
            .edges
            .iter()
            .filter(|(_, e)| e.is_static && e.parent == parent)
            .filter_map(|(child, e)| Some((child.clone(), e.samples.front()?.1)))
            .collect();
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    /// The root of `frame`'s tree (itself if it has no parent).
    pub fn root_of(&self, frame: &str) -> String {
        self.chain(frame.trim_start_matches('/'))
            .pop()
            .unwrap_or_default()
    }

    /// Whether `frame` appears in the tree, as a child or a parent.
    pub fn has_frame(&self, frame: &str) -> bool {
        self.edges.contains_key(frame) || self.edges.values().any(|e| e.parent == frame)
    }

    /// Whether `target` is an ancestor of `source` and every moving transform between them has
    /// a sample at or after `time_ns`, so that a lookup at that time interpolates rather than
    /// extrapolates.
    pub fn covers(&self, source: &str, target: &str, time_ns: u64) -> bool {
        let chain = self.chain(source.trim_start_matches('/'));
        let Some(depth) = chain
            .iter()
            .position(|f| f == target.trim_start_matches('/'))
        else {
            return false;
        };
        chain[..depth].iter().all(|child| {
            let edge = &self.edges[child];
            edge.is_static || edge.samples.back().is_some_and(|s| s.0 >= time_ns)
        })
    }

    fn parent_from_child(
        &self,
        child: &str,
        edge: &Edge,
        time_ns: u64,
    ) -> Result<Isometry, LookupError> {
        if edge.is_static {
            return Ok(edge.samples[0].1);
        }
        let (first, last) = (edge.samples[0], *edge.samples.back().unwrap());
        let out_of_range = || LookupError::OutOfRange {
            parent: edge.parent.clone(),
            child: child.to_string(),
            time_ns,
            first_ns: first.0,
            last_ns: last.0,
        };
        if time_ns <= first.0 {
            return if first.0 - time_ns <= self.params.tolerance_ns {
                Ok(first.1)
            } else {
                Err(out_of_range())
            };
        }
        if time_ns >= last.0 {
            return if time_ns - last.0 <= self.params.tolerance_ns {
                Ok(last.1)
            } else {
                Err(out_of_range())
            };
        }
        let after = edge.samples.partition_point(|(s, _)| *s < time_ns);
        let (t0, a) = edge.samples[after - 1];
        let (t1, b) = edge.samples[after];
        let f = (time_ns - t0) as f64 / (t1 - t0) as f64;
        Ok(a.lerp_slerp(&b, f))
    }

    /// `root_from_frame` at `time_ns`, and the root's name.
    fn root_from(&self, frame: &str, time_ns: u64) -> Result<(String, Isometry), LookupError> {
        let chain = self.chain(frame);
        let mut root_from_frame = Isometry::identity();
        for child in chain[..chain.len() - 1].iter().rev() {
            let edge = &self.edges[child];
            root_from_frame *= self.parent_from_child(child, edge, time_ns)?;
        }
        Ok((chain.last().unwrap().clone(), root_from_frame))
    }

    /// `target_from_source` at `time_ns`.
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        time_ns: u64,
    ) -> Result<Isometry, LookupError> {
        let (target, source) = (
            target.trim_start_matches('/'),
            source.trim_start_matches('/'),
        );
        if target == source {
            return Ok(Isometry::identity());
        }
        if !self.has_frame(source) {
            return Err(LookupError::UnknownFrame(source.to_string()));
        }
        let (root_s, root_from_source) = self.root_from(source, time_ns)?;
        let (root_t, root_from_target) = self.root_from(target, time_ns)?;
        if root_s != root_t {
            return Err(LookupError::NotConnected {
                target: target.into(),
                source: source.into(),
            });
        }
        Ok(root_from_target.inverse() * root_from_source)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Translation3, UnitQuaternion, Vector3};
    use crate::ros2::{Header, Time, TransformStamped};

    fn tf(parent: &str, child: &str, ns: u64, iso: Isometry) -> TFMessage {
        TFMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    stamp: Time::from_nanos(ns),
                    frame_id: parent.into(),
                },
                child_frame_id: child.into(),
                transform: (&iso).into(),
            }],
        }
    }

    fn at(x: f64, yaw: f64) -> Isometry {
        Isometry::from_parts(
            Translation3::new(x, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }

    #[test]
    fn a_chain_through_a_static_transform_interpolates_between_samples() {
        let mut buffer = TfBuffer::new(TfParams::default());
        let _ = buffer.insert(&tf("world", "base", 1_000_000_000, at(0.0, 0.0)), false);
        let _ = buffer.insert(&tf("world", "base", 2_000_000_000, at(10.0, 1.0)), false);
        buffer.insert(
            &tf("base", "lidar", 0, Isometry::translation(0.0, 0.0, 2.0)),
            true,
        );
        let world_from_lidar = buffer.lookup("world", "lidar", 1_500_000_000).unwrap();
        let t = world_from_lidar.translation.vector;
        assert!((t - Vector3::new(5.0, 0.0, 2.0)).norm() < 1e-12, "{t}");
        assert!((world_from_lidar.rotation.angle() - 0.5).abs() < 1e-12);
        assert!(buffer.covers("lidar", "world", 2_000_000_000));
        assert!(!buffer.covers("lidar", "world", 2_000_000_001));
        assert!(!buffer.covers("lidar", "map", 0), "map is not an ancestor");
        assert_eq!(
            buffer.sample_interval("lidar", "world"),
            Some(1_000_000_000)
        );
        assert_eq!(buffer.sample_interval("lidar", "base"), Some(0), "static");
        assert_eq!(
            buffer.sample_interval("lidar", "map"),
            Some(0),
            "no ancestor"
        );
        let _ = buffer.insert(&tf("world", "other", 0, at(0.0, 0.0)), false);
        assert_eq!(buffer.sample_interval("other", "world"), None, "one sample");
        assert_eq!(buffer.root_of("lidar"), "world");
    }

    /// A buffer keeping `history_ns` of `world -> lidar`, with a sample at each of
    /// `seconds` after a real date (1.7e9 s), at x = the second; and that date in ns.
    fn history(history_ns: u64, seconds: &[u64]) -> (TfBuffer, u64) {
        let start = 1_700_000_000 * 1_000_000_000;
        let mut buffer = TfBuffer::new(TfParams {
            history_ns,
            ..TfParams::default()
        });
        for &k in seconds {
            let sample = tf(
                "world",
                "lidar",
                start + k * 1_000_000_000,
                at(k as f64, 0.0),
            );
            let _ = buffer.insert(&sample, false);
        }
        (buffer, start)
    }

    /// Issue 18: `history_ns: u64::MAX` wrapped the eviction test around, so a log stamped at a
    /// real date kept only its last two samples.
    #[test]
    fn an_unbounded_history_keeps_every_sample_of_a_log_at_a_real_date() {
        let (buffer, start) = history(u64::MAX, &(0..100).collect::<Vec<_>>());
        let pose = buffer
            .lookup("world", "lidar", start + 500_000_000)
            .unwrap();
        assert!((pose.translation.vector.x - 0.5).abs() < 1e-12);
    }

    #[test]
    fn samples_older_than_the_history_are_dropped_but_the_last_two() {
        let (buffer, start) = history(10_000_000_000, &(0..=30).collect::<Vec<_>>());
        // 20 s .. 30 s are kept, 19 s is not.
        assert!(
            buffer
                .lookup("world", "lidar", start + 20_000_000_000)
                .is_ok()
        );
        let err = buffer
            .lookup("world", "lidar", start + 19_500_000_000)
            .unwrap_err();
        assert!(matches!(err, LookupError::OutOfRange { .. }), "{err}");
        let (sparse, start) = history(1, &[0, 50, 100]);
        let pose = sparse
            .lookup("world", "lidar", start + 75_000_000_000)
            .unwrap();
        assert!((pose.translation.vector.x - 75.0).abs() < 1e-9);
    }

    #[test]
    fn a_time_outside_the_samples_beyond_the_tolerance_is_an_error() {
        let mut buffer = TfBuffer::new(TfParams::default());
        let _ = buffer.insert(&tf("world", "lidar", 1_000_000_000, at(0.0, 0.0)), false);
        assert!(buffer.lookup("world", "lidar", 1_040_000_000).is_ok());
        let err = buffer.lookup("world", "lidar", 1_100_000_000).unwrap_err();
        assert!(err.to_string().contains("outside its samples"), "{err}");
    }

    #[test]
    fn an_unknown_or_unconnected_frame_is_named() {
        let mut buffer = TfBuffer::new(TfParams::default());
        let _ = buffer.insert(&tf("map", "a", 0, at(0.0, 0.0)), true);
        assert_eq!(
            buffer.lookup("world", "lidar", 0).unwrap_err(),
            LookupError::UnknownFrame("lidar".into())
        );
        assert!(matches!(
            buffer.lookup("world", "a", 0),
            Err(LookupError::NotConnected { .. })
        ));
    }

    #[test]
    fn a_quaternion_far_from_unit_is_left_out_and_a_nearly_unit_one_normalised() {
        let mut buffer = TfBuffer::new(TfParams::default());
        let mut zero = tf("world", "a", 0, at(1.0, 0.0));
        zero.transforms[0].transform.rotation = crate::ros2::Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        let rejected = buffer.insert(&zero, true);
        assert_eq!(rejected.len(), 1);
        assert!(rejected[0].contains("world -> a") && rejected[0].contains("norm 0"));
        assert!(!buffer.has_frame("a"));
        let mut near = tf("world", "b", 0, at(2.0, 0.0));
        near.transforms[0].transform.rotation.w = 0.97;
        assert!(buffer.insert(&near, true).is_empty());
        let pose = buffer.lookup("world", "b", 0).unwrap();
        assert!((pose.rotation.norm() - 1.0).abs() < 1e-12);
        assert!((pose.translation.vector.x - 2.0).abs() < 1e-12);
    }
}
