//! The local map that scans are matched against: points in a voxel hash, a few per voxel,
//! and only near the sensor. Voxels farther than the range from the sensor are dropped, so
//! its size is bounded by the neighbourhood, not the drive. A voxel whose points lie on a
//! plane also holds the plane's normal.

use rustc_hash::FxHashMap;

use super::downsample::voxel_of;
use crate::math::Vector3;

/// World-frame points, at most `max_points` a voxel of `voxel` metres.
#[derive(Debug, Clone)]
pub struct LocalMap {
    voxel: f64,
    max_points: usize,
    /// A point closer than this (squared) to one its voxel holds adds nothing.
    min_distance2: f64,
    voxels: FxHashMap<[i32; 3], Voxel>,
}

/// One voxel's points, and their plane's normal if they lie on one.
#[derive(Debug, Clone, Default)]
struct Voxel {
    points: Vec<Vector3<f64>>,
    normal: Option<Vector3<f64>>,
}

/// A correspondence: the nearest map point, its squared distance, and the normal of its
/// voxel's plane, if the voxel is planar.
#[derive(Debug, Clone, Copy)]
pub struct Nearest {
    /// The map point.
    pub point: Vector3<f64>,
    /// Its squared distance from the query.
    pub distance2: f64,
    /// The normal of the plane its voxel's points lie on.
    pub normal: Option<Vector3<f64>>,
}

impl LocalMap {
    /// An empty map of `voxel`-metre voxels holding up to `max_points` each.
    pub fn new(voxel: f64, max_points: usize) -> Self {
        LocalMap {
            voxel,
            max_points: max_points.max(1),
            min_distance2: voxel * voxel / max_points.max(1) as f64,
            voxels: FxHashMap::default(),
        }
    }

    /// Whether the map holds no point.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// Number of points held.
    pub fn len(&self) -> usize {
        self.voxels.values().map(|v| v.points.len()).sum()
    }

    /// Adds world-frame points, where their voxel has room and no point close by.
    pub fn add(&mut self, points: impl IntoIterator<Item = Vector3<f64>>) {
        let mut grown = Vec::new();
        for p in points {
            let p = &p;
            let key = voxel_of(p, self.voxel);
            let held = &mut self.voxels.entry(key).or_default().points;
            if held.len() < self.max_points
                && held
                    .iter()
                    .all(|q| (q - p).norm_squared() >= self.min_distance2)
            {
                held.push(*p);
                grown.push(key);
            }
        }
        grown.sort_unstable();
        grown.dedup();
        let mut around = Vec::new();
        for key in grown {
            let Some(voxel) = self.voxels.get(&key) else {
                continue;
            };
            let mut normal = plane_normal(&voxel.points);
            if normal.is_none() && voxel.points.len() < 3 {
                // Too few to tell: with the voxels above and below, for a surface that runs
                // along a voxel boundary (the ground, most often).
                around.clear();
                around.extend_from_slice(&voxel.points);
                for dz in [-1, 1] {
                    if let Some(v) = self.voxels.get(&[key[0], key[1], key[2] + dz]) {
                        around.extend_from_slice(&v.points);
                    }
                }
                normal = plane_normal(&around);
            }
            if let Some(voxel) = self.voxels.get_mut(&key) {
                voxel.normal = normal;
            }
        }
    }

    /// Drops the voxels whose first point is farther than `range` from `origin`.
    pub fn keep_within(&mut self, origin: &Vector3<f64>, range: f64) {
        let r2 = range * range;
        self.voxels.retain(|_, v| {
            v.points
                .first()
                .is_some_and(|p| (p - origin).norm_squared() <= r2)
        });
    }

    /// The normal of the plane the points of `p`'s voxel lie on, if they do.
    pub fn normal_at(&self, p: &Vector3<f64>) -> Option<Vector3<f64>> {
        self.voxels.get(&voxel_of(p, self.voxel))?.normal
    }

    /// The nearest held point to `q` closer than `within`, and its squared distance: searched
    /// in `q`'s voxel and those of the 26 around it that can hold a closer point.
    pub fn nearest(&self, q: &Vector3<f64>, within: f64) -> Option<Nearest> {
        let key = voxel_of(q, self.voxel);
        let mut best = within * within;
        let mut found: Option<(Vector3<f64>, &Voxel)> = None;
        let mut scan = |k: [i32; 3], best: &mut f64| {
            if let Some(voxel) = self.voxels.get(&k) {
                for p in &voxel.points {
                    let d2 = (p - q).norm_squared();
                    if d2 < *best {
                        *best = d2;
                        found = Some((*p, voxel));
                    }
                }
            }
        };
        scan(key, &mut best);
        // Squared distances from q to its voxel's lower and upper faces, per axis.
        let low = |axis: usize| {
            let d = q[axis] - key[axis] as f64 * self.voxel;
            d * d
        };
        let high = |axis: usize| {
            let d = (key[axis] + 1) as f64 * self.voxel - q[axis];
            d * d
        };
        let gap = |axis: usize, step: i32| match step {
            -1 => low(axis),
            1 => high(axis),
            _ => 0.0,
        };
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if (dx, dy, dz) == (0, 0, 0) {
                        continue;
                    }
                    let reach = gap(0, dx) + gap(1, dy) + gap(2, dz);
                    if reach < best {
                        scan([key[0] + dx, key[1] + dy, key[2] + dz], &mut best);
                    }
                }
            }
        }
        found.map(|(point, voxel)| Nearest {
            point,
            distance2: best,
            normal: voxel.normal,
        })
    }
}

/// The normal of the surface `points` lie on, if they show one:
/// - 3 or more points on a plane: its normal (least spread at most a tenth of the next);
/// - 2 or more points on a level line: the vertical, square to the line. A level line in a
///   voxel is mostly a stretch of one of the rings a spinning LiDAR draws on the ground, and
///   rings move with the sensor: matched across, they would hold it still.
///
/// Other lines (poles) and single points have none, and are matched point to point.
fn plane_normal(points: &[Vector3<f64>]) -> Option<Vector3<f64>> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let spread = points
        .iter()
        .map(|q| (q - mean) * (q - mean).transpose())
        .sum::<nalgebra::Matrix3<f64>>()
        / n;
    let eigen = spread.symmetric_eigen();
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let [least, next, most] = order.map(|i| eigen.eigenvalues[i]);
    if points.len() >= 3 && least <= 0.1 * next && next >= 0.1 * most && next > 0.0 {
        return Some(eigen.eigenvectors.column(order[0]).normalize());
    }
    let along = eigen.eigenvectors.column(order[2]).normalize();
    if most > 0.0 && next < 0.1 * most && along.z.abs() < 0.3 {
        let up = Vector3::z() - along * along.z;
        return Some(up.normalize());
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nearest_point_is_found_across_voxel_faces() {
        let mut map = LocalMap::new(1.0, 20);
        map.add([Vector3::new(1.05, 0.5, 0.5), Vector3::new(3.0, 0.5, 0.5)]);
        let found = map.nearest(&Vector3::new(0.95, 0.5, 0.5), 0.5).unwrap();
        assert_eq!(found.point, Vector3::new(1.05, 0.5, 0.5));
        assert!((found.distance2 - 0.01).abs() < 1e-12);
        assert!(map.nearest(&Vector3::new(0.95, 0.5, 0.5), 0.05).is_none());
        assert!(map.nearest(&Vector3::new(-2.0, 0.5, 0.5), 0.9).is_none());
    }

    #[test]
    fn a_voxel_holds_few_points_and_none_close_together() {
        let mut map = LocalMap::new(1.0, 4);
        let points: Vec<_> = (0..10)
            .map(|i| Vector3::new(0.05 + 0.09 * i as f64, 0.5, 0.5))
            .collect();
        map.add(points.iter().copied());
        // The minimum spacing is 1/√4 = 0.5 m: 0.05 and 0.59 only.
        assert_eq!(map.len(), 2);
        map.add([Vector3::new(0.5, 0.1, 0.9), Vector3::new(0.9, 0.9, 0.1)]);
        assert_eq!(map.len(), 4);
    }

    #[test]
    fn planes_and_level_lines_have_normals_poles_do_not() {
        let wall: Vec<_> = (0..9)
            .map(|i| Vector3::new(0.1 * (i % 3) as f64, 0.5, 0.1 * (i / 3) as f64))
            .collect();
        let n = plane_normal(&wall).unwrap();
        assert!(n.y.abs() > 0.999, "{n}");
        let ring: Vec<_> = (0..4)
            .map(|i| Vector3::new(0.2 * i as f64, 0.01 * i as f64, -1.7))
            .collect();
        let n = plane_normal(&ring).unwrap();
        assert!(n.z.abs() > 0.999, "{n}");
        let pole: Vec<_> = (0..4)
            .map(|i| Vector3::new(0.3, 0.3, 0.2 * i as f64))
            .collect();
        assert!(plane_normal(&pole).is_none());
        assert!(plane_normal(&wall[..1]).is_none());
    }

    #[test]
    fn far_voxels_are_dropped() {
        let mut map = LocalMap::new(1.0, 20);
        map.add([Vector3::new(0.5, 0.0, 0.0), Vector3::new(50.5, 0.0, 0.0)]);
        map.keep_within(&Vector3::new(0.0, 0.0, 0.0), 10.0);
        assert_eq!(map.len(), 1);
        assert!(map.nearest(&Vector3::new(50.5, 0.0, 0.0), 1.0).is_none());
    }
}
