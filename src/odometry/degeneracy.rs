//! Directions a scan does not constrain. Point-to-point ICP slides freely along them: the
//! axis of a corridor, both horizontal axes over bare ground. Found from the normals of the
//! surfaces the scan's points lie on, as the local map's voxels hold them.

use crate::math::{Matrix3, Vector3};

use super::local_map::LocalMap;

/// How many of the scan's points are looked at.
const SAMPLES: usize = 1000;

/// The surface normals' spread: the mean of `n nᵀ` over the planar voxels under `points`
/// (world frame), sampled evenly; `None` if fewer than 20 points lie on planar voxels.
pub fn facing(map: &LocalMap, points: &[Vector3<f64>]) -> Option<Matrix3<f64>> {
    let stride = (points.len() / SAMPLES).max(1);
    let mut sum = Matrix3::zeros();
    let mut count = 0usize;
    for p in points.iter().step_by(stride) {
        if let Some(n) = map.normal_at(p) {
            sum += n * n.transpose();
            count += 1;
        }
    }
    (count >= 20).then(|| sum / count as f64)
}

/// The unit directions along which `facing` holds less than `limit` of the normals' weight.
pub fn free_axes(facing: &Matrix3<f64>, limit: f64) -> Vec<Vector3<f64>> {
    let eigen = facing.symmetric_eigen();
    eigen
        .eigenvalues
        .iter()
        .zip(eigen.eigenvectors.column_iter())
        .filter(|(value, _)| **value < limit)
        .map(|(_, axis)| axis.normalize())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walls(with_end: bool) -> LocalMap {
        let mut points = Vec::new();
        for i in 0..200 {
            for j in 0..15 {
                let (a, b) = (i as f64 * 0.2 - 20.0, j as f64 * 0.2);
                points.push(Vector3::new(a, 1.5, b));
                points.push(Vector3::new(a, -1.5, b));
                points.push(Vector3::new(a, b - 1.5, -0.2));
                if with_end {
                    points.push(Vector3::new(5.0, b - 1.5, a / 10.0 + 2.0));
                }
            }
        }
        let mut map = LocalMap::new(1.0, 20);
        map.add(points.iter().copied());
        map
    }

    fn scan() -> Vec<Vector3<f64>> {
        let mut points = Vec::new();
        for i in 0..300 {
            let x = i as f64 * 0.1 - 14.0;
            points.push(Vector3::new(x, 1.5, 1.0));
            points.push(Vector3::new(x, -1.5, 2.0));
            points.push(Vector3::new(x, 0.3, -0.2));
            points.push(Vector3::new(
                5.0,
                (i % 30) as f64 * 0.1 - 1.5,
                (i / 30) as f64 * 0.25,
            ));
        }
        points
    }

    #[test]
    fn a_corridor_leaves_its_axis_free() {
        let map = walls(false);
        let f = facing(&map, &scan()).unwrap();
        let free = free_axes(&f, 0.02);
        assert_eq!(free.len(), 1, "{f}");
        assert!(free[0].x.abs() > 0.99, "{:?}", free[0]);
    }

    #[test]
    fn a_wall_across_the_corridor_constrains_it() {
        let map = walls(true);
        let f = facing(&map, &scan()).unwrap();
        assert!(free_axes(&f, 0.02).is_empty(), "{f}");
    }
}
