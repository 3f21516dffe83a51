//! Voxel downsampling: the first point of each voxel, in the order the points came.

use rustc_hash::FxHashSet;

use crate::math::Vector3;

/// The voxel of `p` for voxels of `size` metres.
pub fn voxel_of(p: &Vector3<f64>, size: f64) -> [i32; 3] {
    let cell = |v: f64| (v / size).floor() as i32;
    [cell(p.x), cell(p.y), cell(p.z)]
}

/// The first of `points` in each voxel of `size` metres, in their order.
///
/// ```
/// use scanmap::math::Vector3;
/// let points = [Vector3::new(0.1, 0.1, 0.1), Vector3::new(0.2, 0.3, 0.1), Vector3::new(1.5, 0.0, 0.0)];
/// let kept = scanmap::odometry::downsample::first_per_voxel(&points, 1.0);
/// assert_eq!(kept, vec![points[0], points[2]]);
/// ```
pub fn first_per_voxel(points: &[Vector3<f64>], size: f64) -> Vec<Vector3<f64>> {
    Thinning::default().first_per_voxel(points, size)
}

/// [`first_per_voxel`] with its table kept from one scan to the next: a fresh one grows
/// and rehashes as each scan fills it.
#[derive(Debug, Clone, Default)]
pub struct Thinning {
    seen: FxHashSet<[i32; 3]>,
}

impl Thinning {
    /// The first of `points` in each voxel of `size` metres, in their order.
    pub fn first_per_voxel(&mut self, points: &[Vector3<f64>], size: f64) -> Vec<Vector3<f64>> {
        self.seen.clear();
        points
            .iter()
            .filter(|p| self.seen.insert(voxel_of(p, size)))
            .copied()
            .collect()
    }
}
