//! From the solved keyframes to every scan: each node's correction `map_from_odom` (its
//! solved pose times the inverse of its odometry pose), blended between the two nodes around a
//! scan by how far along the path between them it lies.

use crate::math::{Isometry, Translation3};

/// `map_from_odom` at every scan: `nodes` holds, per graph node, the scan it is at and its
/// correction; `paths` the path driven at every scan. Scans before the first node take its
/// correction, scans after the last the last's.
pub fn per_scan(nodes: &[(usize, Isometry)], paths: &[f64]) -> Vec<Isometry> {
    let mut out = Vec::with_capacity(paths.len());
    let mut next = 0;
    for (scan, path) in paths.iter().enumerate() {
        while next < nodes.len() && nodes[next].0 < scan {
            next += 1;
        }
        let correction = match (next.checked_sub(1).map(|k| &nodes[k]), nodes.get(next)) {
            (_, Some((at, c))) if *at == scan => *c,
            (Some((a, ca)), Some((b, cb))) => {
                let span = paths[*b] - paths[*a];
                let f = if span > 1e-9 {
                    (path - paths[*a]) / span
                } else {
                    (scan - a) as f64 / (b - a) as f64
                };
                blend(ca, cb, f.clamp(0.0, 1.0))
            }
            (Some((_, c)), None) | (None, Some((_, c))) => *c,
            (None, None) => Isometry::identity(),
        };
        out.push(correction);
    }
    out
}

/// `a` moved the share `f` of the way to `b`: translation linearly, rotation along the arc.
fn blend(a: &Isometry, b: &Isometry, f: f64) -> Isometry {
    let t = a.translation.vector * (1.0 - f) + b.translation.vector * f;
    Isometry::from_parts(Translation3::from(t), a.rotation.slerp(&b.rotation, f))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{UnitQuaternion, Vector3};

    #[test]
    fn a_scan_halfway_along_the_path_takes_half_of_each_correction() {
        let a = Isometry::identity();
        let b = Isometry::from_parts(
            Translation3::new(2.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.2),
        );
        // Scans 0..=4, nodes at 0 and 4; scan 1 is halfway along the path.
        let paths = [0.0, 5.0, 6.0, 8.0, 10.0, 11.0];
        let c = per_scan(&[(0, a), (4, b)], &paths);
        assert_eq!(c.len(), 6);
        assert!((c[1].translation.vector.x - 1.0).abs() < 1e-12);
        assert!((c[1].rotation.angle() - 0.1).abs() < 1e-12);
        assert_eq!(c[4], b);
        assert_eq!(c[5], b);
        assert_eq!(c[0], a);
    }
}
