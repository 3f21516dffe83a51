//! The 3D occupancy map: log-odds voxels, ray-cast from the sensor through each return, with
//! OctoMap's sensor model, clamping and threshold, so that its max-likelihood tree is the one
//! OctoMap would build from the same scans. Voxels are kept in bricks of 8³ that exist only
//! where a ray passed, compressed once no ray has passed for a while ([`store`]), so memory
//! follows the mapped volume, not the log's length.

mod cast;
mod encode;
mod store;

pub use cast::{Observation3d, observe};

use crate::grid::logodds::{LogOdds, LogOddsParams};
use std::path::Path;

use crate::octomap::{OcTree, Stream};

/// OctoMap's clamping thresholds, whose log-odds are −2 and 3.5 (the 2D grids round them).
const OCTOMAP_CLAMP_MIN: f64 = 0.1192;
const OCTOMAP_CLAMP_MAX: f64 = 0.971;

/// Voxels on a brick's edge.
const BRICK: usize = 8;

/// A brick's index on each axis: `floor(voxel index / 8)`.
type Brick = [i32; 3];

/// The log-odds of each voxel of a brick, NaN where no ray has been.
type Cells = Box<[f32; cast::BRICK_VOXELS]>;

/// How the 3D map is built.
#[derive(Debug, Clone, Copy)]
pub struct Map3dParams {
    /// Voxel edge in m. Default 0.2.
    pub voxel: f64,
    /// Rays are traced at most this far (in 3D), in m; farther returns clear up to it and
    /// mark nothing occupied. `f64::INFINITY` for no limit. Default 40.
    pub max_range: f64,
    /// The sensor model and clamping. Default OctoMap's: hit 0.7, miss 0.4, clamped to
    /// 0.1192–0.971.
    pub logodds: LogOddsParams,
}

impl Map3dParams {
    /// Observes one scan with these parameters (see [`observe`]).
    pub fn observe(
        &self,
        points: &[crate::pointcloud::Point],
        sensor: &crate::math::Point3<f64>,
    ) -> Observation3d {
        observe(points, sensor, self.voxel, self.max_range)
    }
}

impl Default for Map3dParams {
    fn default() -> Self {
        Map3dParams {
            voxel: 0.2,
            max_range: 40.0,
            logodds: LogOddsParams {
                clamp_min: OCTOMAP_CLAMP_MIN,
                clamp_max: OCTOMAP_CLAMP_MAX,
                ..LogOddsParams::default()
            },
        }
    }
}

/// What a 3D map holds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Map3dSummary {
    /// Voxel edge, m.
    pub voxel: f64,
    /// Voxels occupied.
    pub occupied: usize,
    /// Voxels free.
    pub free: usize,
    /// Bytes the voxels take.
    pub bytes: usize,
}

/// Log-odds voxels, accumulated scan by scan.
#[derive(Debug, Clone)]
pub struct Map3d {
    params: Map3dParams,
    logodds: LogOdds,
    bricks: store::Bricks,
}

impl Map3d {
    /// An empty map.
    pub fn new(params: Map3dParams) -> Map3d {
        Map3d {
            params,
            logodds: params.logodds.into(),
            bricks: store::Bricks::default(),
        }
    }

    /// The parameters it was made with.
    pub fn params(&self) -> &Map3dParams {
        &self.params
    }

    /// Adds one scan: a hit on each voxel a return ended in, a miss on each other voxel a ray
    /// crossed, once each.
    pub fn add(&mut self, observation: &Observation3d) {
        let lo = self.logodds;
        for (brick, free, occupied) in observation.bricks() {
            let cells = self.bricks.cells_mut(brick);
            for (w, (&f, &o)) in free.iter().zip(occupied.iter()).enumerate() {
                let mut any = f | o;
                while any != 0 {
                    let bit = any.trailing_zeros() as usize;
                    any &= any - 1;
                    let cell = &mut cells[w * 64 + bit];
                    let before = if cell.is_nan() { 0.0 } else { *cell };
                    let change = if (o >> bit) & 1 == 1 { lo.hit } else { lo.miss };
                    *cell = (before + change).clamp(lo.min, lo.max);
                }
            }
        }
        self.bricks.end_scan();
    }

    /// Calls `visit` on every voxel a ray has reached, in no particular order: its index on
    /// each axis (`floor(coordinate / voxel)`) and whether it is occupied (log-odds ≥ 0,
    /// OctoMap's threshold of 0.5).
    pub fn for_each_voxel(&self, mut visit: impl FnMut([i64; 3], bool)) {
        self.bricks.for_each(|brick, cells| {
            for (i, l) in cells.iter().enumerate().filter(|(_, l)| !l.is_nan()) {
                let local = [i % BRICK, (i / BRICK) % BRICK, i / (BRICK * BRICK)];
                let v = [0, 1, 2].map(|a| brick[a] as i64 * BRICK as i64 + local[a] as i64);
                visit(v, *l >= 0.0);
            }
        });
    }

    /// The centres of the occupied voxels, in m.
    pub fn occupied_centres(&self) -> Vec<[f64; 3]> {
        let size = self.params.voxel;
        let mut out = Vec::new();
        self.for_each_voxel(|v, occupied| {
            if occupied {
                out.push(v.map(|i| (i as f64 + 0.5) * size));
            }
        });
        out
    }

    /// How many voxels are occupied and free, and the memory they take.
    pub fn summary(&self) -> Map3dSummary {
        let (mut occupied, mut free) = (0, 0);
        self.for_each_voxel(|_, o| if o { occupied += 1 } else { free += 1 });
        Map3dSummary {
            voxel: self.params.voxel,
            occupied,
            free,
            bytes: self.bricks.bytes(),
        }
    }

    /// The max-likelihood tree, pruned, as OctoMap's binary stream: voxels outside
    /// OctoMap's ±32768 keys are left out.
    pub fn stream(&self) -> Stream {
        encode::stream(self)
    }

    /// The max-likelihood tree, pruned (as [`stream`](Self::stream), read back).
    pub fn to_octree(&self) -> OcTree {
        let stream = self.stream();
        crate::octomap::read_data(&stream.data, stream.resolution, Path::new("3D map"), 0)
            .expect("the stream this map wrote")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Point3;

    /// The tree set a voxel at a time, then pruned.
    fn voxel_by_voxel(map: &Map3d) -> OcTree {
        let mut tree = OcTree::new(map.params().voxel);
        map.for_each_voxel(|v, occupied| tree.set(&v.map(|i| (i + 32768) as u16), occupied));
        tree.prune();
        tree
    }

    #[test]
    fn the_stream_written_from_the_bricks_is_the_tree_set_a_voxel_at_a_time() {
        let mut map = Map3d::new(Map3dParams::default());
        // Rays fanning out over the ground and up a wall, from two places.
        for sensor in [Point3::new(0.3, -0.2, 1.7), Point3::new(4.1, 1.3, 1.7)] {
            let points: Vec<_> = (0..2000)
                .map(|i| {
                    let a = i as f32 * 0.0031;
                    let r = 3.0 + (i % 37) as f32 * 0.4;
                    [r * a.cos(), r * a.sin(), (i % 11) as f32 * 0.3 - 0.05, 0.0]
                })
                .collect();
            let obs = map.params().observe(&points, &sensor);
            map.add(&obs);
        }
        let tree = map.to_octree();
        assert!(tree.node_count() > 1000);
        assert_eq!(tree, voxel_by_voxel(&map));
        // Scans far off leave these bricks idle: compressed, they are the same voxels.
        let hot = map.summary();
        let far = map
            .params()
            .observe(&[[500.0, 0.0, 1.0, 0.0]], &Point3::new(499.0, 0.0, 1.0));
        for _ in 0..70 {
            map.add(&far);
        }
        let cold = map.summary();
        assert!(cold.bytes * 5 < hot.bytes, "{hot:?} {cold:?}");
        assert_eq!(cold.occupied, hot.occupied + 1);
        let far_tree = map.to_octree();
        assert_eq!(far_tree, voxel_by_voxel(&map));
        // A ray through a compressed brick thaws it, and counts as it would have.
        let mut again = map.clone();
        let obs = map
            .params()
            .observe(&[[3.0, 0.0, 0.1, 0.0]], &Point3::new(0.3, -0.2, 1.7));
        again.add(&obs);
        assert_ne!(again.to_octree(), far_tree);
        assert_eq!(again.to_octree(), voxel_by_voxel(&again));
    }

    #[test]
    fn hits_win_over_misses_of_the_same_scan_and_misses_clear_over_scans() {
        let mut map = Map3d::new(Map3dParams {
            voxel: 1.0,
            ..Default::default()
        });
        let sensor = Point3::new(0.5, 0.5, 0.5);
        // One scan: a return at voxel 3, and a longer ray through it.
        let obs = map
            .params()
            .observe(&[[3.5, 0.5, 0.5, 0.0], [6.5, 0.5, 0.5, 0.0]], &sensor);
        map.add(&obs);
        let occupied = |m: &Map3d| {
            let mut v = Vec::new();
            m.for_each_voxel(|x, o| {
                if o {
                    v.push(x[0])
                }
            });
            v.sort();
            v
        };
        assert_eq!(occupied(&map), [3, 6]);
        assert_eq!(map.summary().free + map.summary().occupied, 7);
        // Three scans of the long ray alone clear voxel 3 (0.85 − 3 × 0.41 < 0).
        let obs = map.params().observe(&[[6.5, 0.5, 0.5, 0.0]], &sensor);
        for _ in 0..3 {
            map.add(&obs);
        }
        assert_eq!(occupied(&map), [6]);
        let tree = map.to_octree();
        assert_eq!(tree, voxel_by_voxel(&map));
        assert_eq!(tree.get(&[32768 + 6, 32768, 32768]), Some(true));
        assert_eq!(tree.get(&[32768 + 3, 32768, 32768]), Some(false));
        assert_eq!(tree.get(&[32768 + 7, 32768, 32768]), None);
    }
}
