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
    let mut seen = FxHashSet::default();
    points
        .iter()
        .filter(|p| seen.insert(voxel_of(p, size)))
        .copied()
        .collect()
}

/// [`first_per_voxel`] for sensor-frame points within a reach of the sensor, with its tables
/// kept from one scan to the next: a bit per voxel of the cube around the sensor (slab by
/// slab in z, so that only the heights a scan has cost memory), and a hash set for what falls
/// outside it.
#[derive(Debug, Clone, Default)]
pub struct Thinning {
    cubes: Vec<Cube>,
    outside: FxHashSet<[i32; 3]>,
}

/// A bit per voxel of `size` metres in the cube of `side` voxels around the sensor.
#[derive(Debug, Clone)]
struct Cube {
    size: f64,
    side: i64,
    bits: Vec<u64>,
    /// Words with a bit set, to clear before the next scan.
    touched: Vec<usize>,
}

/// Most voxels a side of a [`Cube`] has (2¹⁰: 2 × 100 m at 0.2 m); beyond, points go to the
/// hash set.
const MAX_SIDE: i64 = 1024;

impl Thinning {
    /// The first of `points` in each voxel of `size` metres, in their order; `reach` bounds
    /// the points' coordinates for the most part (the range filter's).
    pub fn first_per_voxel(
        &mut self,
        points: impl IntoIterator<Item = Vector3<f64>>,
        size: f64,
        reach: f64,
    ) -> Vec<Vector3<f64>> {
        let side = ((2.0 * reach / size).ceil() as i64 + 2).clamp(2, MAX_SIDE);
        let at = match self
            .cubes
            .iter()
            .position(|c| c.size == size && c.side == side)
        {
            Some(at) => at,
            None => {
                let words = (side * side * side) as usize / 64 + 1;
                self.cubes.push(Cube {
                    size,
                    side,
                    bits: vec![0; words],
                    touched: Vec::new(),
                });
                self.cubes.len() - 1
            }
        };
        let cube = &mut self.cubes[at];
        for word in cube.touched.drain(..) {
            cube.bits[word] = 0;
        }
        self.outside.clear();
        let half = cube.side / 2;
        let mut kept = Vec::new();
        for p in points {
            let v = voxel_of(&p, size);
            let [i, j, k] = v.map(|c| c as i64 + half);
            let first = if (0..cube.side).contains(&i)
                && (0..cube.side).contains(&j)
                && (0..cube.side).contains(&k)
            {
                let bit = ((k * cube.side + i) * cube.side + j) as usize;
                let (word, mask) = (bit / 64, 1u64 << (bit % 64));
                let was = cube.bits[word];
                if was == 0 {
                    cube.touched.push(word);
                }
                cube.bits[word] = was | mask;
                was & mask == 0
            } else {
                self.outside.insert(v)
            };
            if first {
                kept.push(p);
            }
        }
        kept
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bit_cube_keeps_what_the_hash_set_keeps() {
        let mut thinning = Thinning::default();
        for scan in 0..3 {
            let points: Vec<Vector3<f64>> = (0..5000)
                .map(|i| {
                    let a = i as f64 * 0.37 + scan as f64;
                    // Some beyond the reach of 20 m, to go by the hash set.
                    let r = 1.0 + (i % 97) as f64 * 0.3;
                    Vector3::new(r * a.cos(), r * a.sin(), (i % 13) as f64 * 0.4 - 2.0)
                })
                .collect();
            for size in [0.5, 1.5] {
                let by_bits = thinning.first_per_voxel(points.iter().copied(), size, 20.0);
                let by_hash = first_per_voxel(&points, size);
                assert_eq!(by_bits, by_hash, "scan {scan}, size {size}");
            }
        }
    }
}
