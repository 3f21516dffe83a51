//! The accumulated cloud, downsampled to one point per voxel: the centroid (and mean
//! intensity) of the points that fell in it. Memory grows with the volume seen, not the scans.

use rustc_hash::FxHashMap;

use crate::pointcloud::Point;

#[derive(Debug, Clone, Copy, Default)]
struct Sum {
    x: f64,
    y: f64,
    z: f64,
    intensity: f64,
    n: u32,
}

/// Points accumulated per voxel of a fixed size.
#[derive(Debug, Clone)]
pub struct VoxelMap {
    size: f64,
    voxels: FxHashMap<(i32, i32, i32), Sum>,
}

impl VoxelMap {
    /// An empty map of `size`-metre voxels.
    pub fn new(size: f64) -> Self {
        VoxelMap {
            size,
            voxels: FxHashMap::default(),
        }
    }

    /// Adds world-frame points.
    pub fn add(&mut self, points: &[Point]) {
        let inv = 1.0 / self.size;
        for p in points {
            let key = (
                (p[0] as f64 * inv).floor() as i32,
                (p[1] as f64 * inv).floor() as i32,
                (p[2] as f64 * inv).floor() as i32,
            );
            let s = self.voxels.entry(key).or_default();
            s.x += p[0] as f64;
            s.y += p[1] as f64;
            s.z += p[2] as f64;
            s.intensity += p[3] as f64;
            s.n += 1;
        }
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.voxels.len()
    }

    /// Whether no point was added.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// One point per voxel, ordered by voxel.
    pub fn points(&self) -> Vec<Point> {
        let mut keyed: Vec<_> = self.voxels.iter().collect();
        keyed.sort_unstable_by_key(|(k, _)| **k);
        keyed
            .into_iter()
            .map(|(_, s)| {
                let n = s.n as f64;
                [
                    (s.x / n) as f32,
                    (s.y / n) as f32,
                    (s.z / n) as f32,
                    (s.intensity / n) as f32,
                ]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_in_one_voxel_become_their_centroid() {
        let mut map = VoxelMap::new(0.5);
        map.add(&[
            [0.1, 0.1, 0.1, 1.0],
            [0.3, 0.2, 0.4, 3.0],
            [1.1, 0.0, 0.0, 5.0],
        ]);
        let points = map.points();
        assert_eq!(points.len(), 2);
        assert!((points[0][0] - 0.2).abs() < 1e-6 && (points[0][3] - 2.0).abs() < 1e-6);
        assert_eq!(points[1], [1.1, 0.0, 0.0, 5.0]);
    }
}
