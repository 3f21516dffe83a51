//! What one scan says about 3D space on its own: the voxels its rays cross (free) and the
//! voxels its returns end in (occupied), each once, as OctoMap's `computeUpdate` with
//! `discretize` (one ray per end voxel). Scans are
//! observed in parallel; [`super::Map3d::add`] merges them in order.
//!
//! The voxels are bits of a box around the scan, laid out brick by brick (8³ voxels, eight
//! words a brick), so that merging visits each of the map's bricks once.

use super::{BRICK, Brick};
use crate::math::Point3;
use crate::pointcloud::Point;

/// Voxels in a brick.
pub(super) const BRICK_VOXELS: usize = BRICK * BRICK * BRICK;
pub(super) const WORDS: usize = BRICK_VOXELS / 64;

/// One scan's free and occupied voxels.
#[derive(Debug, Clone)]
pub struct Observation3d {
    /// The lowest brick of the box.
    origin: Brick,
    /// The box's size in bricks.
    dims: [usize; 3],
    /// Bit per voxel of the box, x fastest, then y, then z: a ray crossed it.
    free: Vec<u64>,
    /// Bit per voxel: a return ended in it.
    occupied: Vec<u64>,
}

/// A voxel's integer index on each axis: `floor(coordinate / voxel)`.
fn voxel_of(c: f64) -> i64 {
    c.floor() as i64
}

/// Observes one scan of world-frame `points` seen from `sensor`: rays up to `max_range`
/// metres, in voxels of `voxel` metres. Returns farther than `max_range` clear up to it and
/// mark nothing occupied.
pub fn observe(
    points: &[Point],
    sensor: &Point3<f64>,
    voxel: f64,
    max_range: f64,
) -> Observation3d {
    let inv = 1.0 / voxel;
    let s = [sensor.x * inv, sensor.y * inv, sensor.z * inv];
    let reach = max_range * inv;
    // The rays' ends in voxel units, and whether each ends in a return.
    let mut ends: Vec<([f64; 3], bool)> = Vec::with_capacity(points.len());
    let (mut lo, mut hi) = (s.map(voxel_of), s.map(voxel_of));
    for p in points {
        let d = [
            p[0] as f64 * inv - s[0],
            p[1] as f64 * inv - s[1],
            p[2] as f64 * inv - s[2],
        ];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if !len.is_finite() || len == 0.0 {
            continue;
        }
        let (scale, hit) = if len > reach {
            (reach / len, false)
        } else {
            (1.0, true)
        };
        let e = [0, 1, 2].map(|a| s[a] + d[a] * scale);
        for a in 0..3 {
            let v = voxel_of(e[a]);
            lo[a] = lo[a].min(v);
            hi[a] = hi[a].max(v);
        }
        ends.push((e, hit));
    }
    let b = BRICK as i64;
    let origin = lo.map(|v| v.div_euclid(b));
    let top = hi.map(|v| v.div_euclid(b));
    let dims = [0, 1, 2].map(|a| (top[a] - origin[a] + 1) as usize);
    let words = dims[0] * dims[1] * dims[2] * WORDS;
    let mut obs = Observation3d {
        origin: origin.map(|v| v as i32),
        dims,
        free: vec![0; words],
        occupied: vec![0; words],
    };
    let base = origin.map(|v| v * b);
    let stride = [1, dims[0] as i64 * b, (dims[0] * dims[1]) as i64 * b * b];
    let index = |v: [i64; 3]| -> i64 { (0..3).map(|a| (v[a] - base[a]) * stride[a]).sum() };
    let sensor_at = index(s.map(voxel_of));
    // One walk per end voxel: the rays into one voxel cross nearly the same voxels, and
    // near the sensor a voxel holds many returns (OctoMap's `discretize`).
    let mut walked = vec![0u64; words];
    for (e, hit) in ends {
        let end = index(e.map(voxel_of)) as usize;
        let bit = 1 << (end % 64);
        if hit {
            obs.occupied[end / 64] |= bit;
        }
        if walked[end / 64] & bit != 0 {
            continue;
        }
        walked[end / 64] |= bit;
        let free = &mut obs.free;
        walk(s, e, stride, sensor_at, |i| {
            let i = i as usize;
            free[i / 64] |= 1 << (i % 64);
        });
    }
    obs
}

/// Calls `visit` on the index of each voxel the segment from `s` to `e` (voxel units)
/// crosses, the one it ends in left out (Amanatides & Woo): `start` is the index of the voxel
/// of `s`, and a step along axis `a` adds `stride[a]`. It takes exactly one step per voxel
/// boundary between the two ends, so it always stops in the end voxel.
fn walk(s: [f64; 3], e: [f64; 3], stride: [i64; 3], start: i64, mut visit: impl FnMut(i64)) {
    let v = s.map(voxel_of);
    let end = e.map(voxel_of);
    let mut delta = [0i64; 3];
    let mut t_max = [f64::INFINITY; 3];
    let mut t_delta = [f64::INFINITY; 3];
    // Boundaries left to cross on each axis.
    let mut left = [0i64; 3];
    for a in 0..3 {
        let d = e[a] - s[a];
        let step = (end[a] - v[a]).signum();
        left[a] = (end[a] - v[a]).abs();
        delta[a] = step * stride[a];
        if step != 0 && d != 0.0 {
            let next = if step > 0 {
                v[a] as f64 + 1.0
            } else {
                v[a] as f64
            };
            t_max[a] = (next - s[a]) / d;
            t_delta[a] = step as f64 / d;
        } else {
            left[a] = 0;
        }
    }
    // In registers, with selects for the axis: the order of the steps is unpredictable.
    let [mut t0, mut t1, mut t2] = t_max;
    let [mut l0, mut l1, mut l2] = left;
    let mut at = start;
    for _ in 0..left[0] + left[1] + left[2] {
        visit(at);
        // The axis whose boundary comes first, among those with boundaries left to cross
        // (axes done are at infinity).
        let first1 = t1 < t0;
        let s2 = t2 < t0.min(t1);
        let s1 = !s2 && first1;
        let s0 = !s2 && !first1;
        at += if s0 { delta[0] } else { 0 }
            + if s1 { delta[1] } else { 0 }
            + if s2 { delta[2] } else { 0 };
        l0 -= i64::from(s0);
        l1 -= i64::from(s1);
        l2 -= i64::from(s2);
        t0 = if l0 == 0 {
            f64::INFINITY
        } else if s0 {
            t0 + t_delta[0]
        } else {
            t0
        };
        t1 = if l1 == 0 {
            f64::INFINITY
        } else if s1 {
            t1 + t_delta[1]
        } else {
            t1
        };
        t2 = if l2 == 0 {
            f64::INFINITY
        } else if s2 {
            t2 + t_delta[2]
        } else {
            t2
        };
    }
}

impl Observation3d {
    /// Each brick the scan touched, with its free and occupied bits (occupied wins), a word
    /// per z of the brick, bit `x + 8 y` of it.
    pub(super) fn bricks(&self) -> impl Iterator<Item = (Brick, [u64; WORDS], [u64; WORDS])> + '_ {
        let [dx, dy, dz] = self.dims;
        let (free, occupied): (&[u8], &[u8]) = (
            bytemuck::cast_slice(&self.free),
            bytemuck::cast_slice(&self.occupied),
        );
        // Bytes per row of the box along x, and rows per z layer.
        let (row, rows) = (dx, dy * BRICK);
        (0..dx * dy * dz).filter_map(move |b| {
            let at = [b % dx, (b / dx) % dy, b / (dx * dy)];
            let (mut f, mut o) = ([0u64; WORDS], [0u64; WORDS]);
            for z in 0..BRICK {
                for y in 0..BRICK {
                    let byte = ((at[2] * BRICK + z) * rows + at[1] * BRICK + y) * row + at[0];
                    f[z] |= (free[byte] as u64) << (8 * y);
                    o[z] |= (occupied[byte] as u64) << (8 * y);
                }
            }
            if f.iter().chain(&o).all(|&w| w == 0) {
                return None;
            }
            let brick = [0, 1, 2].map(|a| self.origin[a] + at[a] as i32);
            Some((brick, f, o))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The voxels a walk visits, through indices in a box of 1000 voxels an axis.
    fn walked(s: [f64; 3], e: [f64; 3]) -> Vec<[i64; 3]> {
        let (n, offset) = (1000i64, 500i64);
        let stride = [1, n, n * n];
        let start: i64 = (0..3).map(|a| (voxel_of(s[a]) + offset) * stride[a]).sum();
        let mut out = Vec::new();
        walk(s, e, stride, start, |i| {
            out.push([i % n - offset, (i / n) % n - offset, i / (n * n) - offset])
        });
        out
    }

    #[test]
    fn a_walk_crosses_each_voxel_once_and_stops_before_the_end() {
        assert_eq!(
            walked([0.5, 0.5, 0.5], [3.5, 0.5, 0.5]),
            [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
        );
        assert_eq!(
            walked([0.5, 0.5, 0.5], [0.7, 0.2, 0.9]),
            Vec::<[i64; 3]>::new()
        );
        let diagonal = walked([0.5, 0.5, 0.5], [-2.5, 3.5, 1.5]);
        assert_eq!(diagonal.len(), 3 + 3 + 1);
        for pair in diagonal.windows(2) {
            let moved: i64 = (0..3).map(|a| (pair[1][a] - pair[0][a]).abs()).sum();
            assert_eq!(moved, 1, "{pair:?}");
        }
    }

    #[test]
    fn a_return_is_occupied_and_its_ray_free() {
        let sensor = Point3::new(0.1, 0.1, 0.1);
        let obs = observe(
            &[[2.1, 0.1, 0.1, 0.0], [100.0, 0.1, 0.1, 0.0]],
            &sensor,
            1.0,
            10.0,
        );
        let mut free = 0;
        let mut occupied = 0;
        for (_, f, o) in obs.bricks() {
            free += f.iter().map(|w| w.count_ones()).sum::<u32>();
            occupied += o.iter().map(|w| w.count_ones()).sum::<u32>();
        }
        // The far return clears voxels 0..=9 (the clipped end, 10, left out); the near one
        // ends in voxel 2.
        assert_eq!((free, occupied), (10, 1));
    }
}
