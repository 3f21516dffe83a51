//! Keyframes: the drive cut into segments of a few metres, each kept as a thinned local map
//! in the frame of its last scan. They are what revisits are recognised and registered on,
//! and the nodes of the pose graph. Points are stored as centimetres in 16 bits, six bytes a
//! point; once a keyframe has looked for its revisits, its points go to a temporary file
//! ([`Store`]), read back only when a later keyframe registers onto it, so that memory does
//! not grow with the drive.

use std::io::Write;
use std::os::unix::fs::FileExt;

use rustc_hash::FxHashSet;

use crate::math::{Isometry, Point3, Vector3};
use crate::odometry::downsample::voxel_of;

/// A keyframe: a place on the drive and the local map around it.
#[derive(Debug, Clone)]
pub struct Keyframe {
    /// The mapped scan it ends at (0-based among the mapped scans).
    pub scan: usize,
    /// Its pose by odometry, `odom_from_sensor`.
    pub odom_from_sensor: Isometry,
    /// Metres driven from the first scan to it, by odometry.
    pub path: f64,
    /// The segment's points in the keyframe's sensor frame, in centimetres.
    points: Vec<[i16; 3]>,
}

impl Keyframe {
    /// The local map's points in the keyframe's frame, in metres.
    pub fn points(&self) -> impl Iterator<Item = Vector3<f64>> + '_ {
        self.points
            .iter()
            .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) * 0.01)
    }

    /// How many points the local map holds.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the local map holds no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Bytes its points take.
    pub fn bytes(&self) -> usize {
        self.points.len() * std::mem::size_of::<[i16; 3]>()
    }
}

/// A keyframe put away: where it is, and where its points are.
#[derive(Debug, Clone)]
pub struct Stored {
    /// The mapped scan it ends at.
    pub scan: usize,
    /// Its pose by odometry.
    pub odom_from_sensor: Isometry,
    /// Metres driven to it.
    pub path: f64,
    points: Held,
}

/// Where a stored keyframe's points are.
#[derive(Debug, Clone)]
enum Held {
    /// In the store's file, from this byte, this many points.
    File(u64, usize),
    /// In memory, where the file could not be written.
    Memory(Vec<[i16; 3]>),
}

/// The keyframes' points, in a temporary file (deleted when the store is dropped).
#[derive(Debug)]
pub struct Store {
    file: Option<std::fs::File>,
    end: u64,
}

impl Default for Store {
    fn default() -> Self {
        Store {
            file: tempfile::tempfile().ok(),
            end: 0,
        }
    }
}

impl Store {
    /// Puts `keyframe` away: its points into the file, or kept in memory if they cannot be
    /// written there.
    pub fn put(&mut self, keyframe: Keyframe) -> Stored {
        let bytes: Vec<u8> = keyframe
            .points
            .iter()
            .flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes()))
            .collect();
        let written = self
            .file
            .as_mut()
            .is_some_and(|f| f.write_all(&bytes).is_ok());
        let points = if written {
            let at = self.end;
            self.end += bytes.len() as u64;
            Held::File(at, keyframe.points.len())
        } else {
            self.file = None;
            Held::Memory(keyframe.points)
        };
        Stored {
            scan: keyframe.scan,
            odom_from_sensor: keyframe.odom_from_sensor,
            path: keyframe.path,
            points,
        }
    }

    /// The keyframe `stored` holds, its points read back (none if they cannot be read).
    pub fn get(&self, stored: &Stored) -> Keyframe {
        let points = match &stored.points {
            Held::Memory(points) => points.clone(),
            Held::File(at, count) => {
                let mut bytes = vec![0u8; count * 6];
                let read = self
                    .file
                    .as_ref()
                    .is_some_and(|f| f.read_exact_at(&mut bytes, *at).is_ok());
                if read {
                    bytes
                        .chunks_exact(6)
                        .map(|b| {
                            let v = |k: usize| i16::from_le_bytes([b[k], b[k + 1]]);
                            [v(0), v(2), v(4)]
                        })
                        .collect()
                } else {
                    Vec::new()
                }
            }
        };
        Keyframe {
            scan: stored.scan,
            odom_from_sensor: stored.odom_from_sensor,
            path: stored.path,
            points,
        }
    }
}

/// How keyframes are cut and thinned.
#[derive(Debug, Clone, Copy)]
pub struct KeyframeParams {
    /// A keyframe ends once the drive has gone this many metres from the last. Default 8:
    /// a revisit then passes within 4 m of a keyframe.
    pub spacing: f64,
    /// Returns farther than this many metres from their scan's sensor are left out. Default
    /// 40 (less than the 327 m that centimetres in 16 bits reach).
    pub range: f64,
    /// The local map keeps the first point in each voxel of this many metres. Default 0.3:
    /// sparser, revisits are measured centimetres short along the road, where a 16-beam
    /// sensor's ground rings pull two maps onto each other (and thinning the far returns
    /// more loses the far ends of buildings, which hold the revisit along the road).
    pub voxel: f64,
}

impl Default for KeyframeParams {
    fn default() -> Self {
        KeyframeParams {
            spacing: 8.0,
            range: 40.0,
            voxel: 0.3,
        }
    }
}

/// Builds keyframes from the scans as they are posed.
#[derive(Debug)]
pub struct Segmenter {
    params: KeyframeParams,
    /// The segment's thinned points so far, in the odometry frame.
    points: Vec<Vector3<f64>>,
    seen: FxHashSet<[i32; 3]>,
    /// Metres driven so far, and where the last scan was.
    path: f64,
    last: Option<Vector3<f64>>,
    /// The path at the last keyframe.
    keyframe_path: Option<f64>,
}

impl Segmenter {
    /// A segmenter of `params`.
    pub fn new(params: KeyframeParams) -> Self {
        Segmenter {
            params,
            points: Vec::new(),
            seen: FxHashSet::default(),
            path: 0.0,
            last: None,
            keyframe_path: None,
        }
    }

    /// Metres driven up to the last scan.
    pub fn path(&self) -> f64 {
        self.path
    }

    /// Takes in mapped scan `scan`, at `odom_from_sensor`, with its sensor-frame `points` (as
    /// odometry's map took them in: thinned, deskewed): a keyframe if it ends a segment (the
    /// first scan always does).
    pub fn add(
        &mut self,
        scan: usize,
        odom_from_sensor: &Isometry,
        points: &[Vector3<f64>],
    ) -> Option<Keyframe> {
        let here = odom_from_sensor.translation.vector;
        if let Some(last) = self.last {
            self.path += (here - last).norm();
        }
        self.last = Some(here);
        let (range, voxel) = (self.params.range, self.params.voxel);
        let within = points.iter().filter(|q| {
            let r2 = q.norm_squared();
            r2.is_finite() && r2 <= range * range
        });
        for q in within {
            let world = (odom_from_sensor * Point3::from(*q)).coords;
            if self.seen.insert(voxel_of(&world, voxel)) {
                self.points.push(world);
            }
        }
        let due = self
            .keyframe_path
            .is_none_or(|at| self.path - at >= self.params.spacing);
        due.then(|| self.cut(scan, odom_from_sensor))
    }

    /// Ends the segment at `scan`: its points in that scan's frame, within reach of 16 bits.
    fn cut(&mut self, scan: usize, odom_from_sensor: &Isometry) -> Keyframe {
        let sensor_from_odom = odom_from_sensor.inverse();
        let limit = i16::MAX as f64 / 100.0;
        let points = self
            .points
            .drain(..)
            .map(|w| (sensor_from_odom * Point3::from(w)).coords)
            .filter(|q| q.amax() < limit)
            .map(|q| q.map(|v| (v * 100.0).round() as i16))
            .map(|q| [q.x, q.y, q.z])
            .collect();
        self.seen.clear();
        self.keyframe_path = Some(self.path);
        Keyframe {
            scan,
            odom_from_sensor: *odom_from_sensor,
            path: self.path,
            points,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Translation3, UnitQuaternion};

    fn moved(x: f64) -> Isometry {
        Isometry::from_parts(
            Translation3::new(x, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
        )
    }

    #[test]
    fn a_keyframe_ends_every_spacing_and_holds_its_segment_in_its_own_frame() {
        let mut segmenter = Segmenter::new(KeyframeParams {
            spacing: 10.0,
            ..KeyframeParams::default()
        });
        let wall: Vec<Vector3<f64>> = (0..20)
            .map(|k| Vector3::new(5.0, k as f64 * 0.6, 0.0))
            .collect();
        let mut keyframes = Vec::new();
        for scan in 0..25 {
            if let Some(k) = segmenter.add(scan, &moved(scan as f64), &wall) {
                keyframes.push(k);
            }
        }
        let at: Vec<usize> = keyframes.iter().map(|k| k.scan).collect();
        assert_eq!(at, [0, 10, 20]);
        // The last scan's own points come back where they were, to the centimetre.
        let last = &keyframes[2];
        let back: Vec<_> = last.points().collect();
        for q in &wall {
            assert!(back.iter().any(|b| (b - q).norm() < 0.01), "{q:?}");
        }
        assert!((last.path - 20.0).abs() < 1e-9);
    }

    #[test]
    fn a_stored_keyframe_reads_back_as_it_was() {
        let mut segmenter = Segmenter::new(KeyframeParams::default());
        let points: Vec<Vector3<f64>> = (0..50)
            .map(|k| Vector3::new(k as f64 * 0.5 - 12.0, 3.0, -1.5))
            .collect();
        let keyframe = segmenter.add(0, &moved(2.0), &points).unwrap();
        let mut store = Store::default();
        let first = store.put(
            segmenter
                .add(1, &moved(3.0), &points[..3])
                .unwrap_or(keyframe.clone()),
        );
        let stored = store.put(keyframe.clone());
        let back = store.get(&stored);
        assert_eq!(back.points, keyframe.points);
        assert_eq!((back.scan, back.path), (keyframe.scan, keyframe.path));
        assert!(!store.get(&first).is_empty());
    }

    #[test]
    fn returns_beyond_the_range_are_left_out() {
        let mut segmenter = Segmenter::new(KeyframeParams::default());
        let far = [Vector3::new(100.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0)];
        let k = segmenter.add(0, &Isometry::identity(), &far).unwrap();
        assert_eq!(k.len(), 1);
    }
}
