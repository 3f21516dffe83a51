//! The accumulated cloud, downsampled to one point per voxel: the centroid (and mean
//! intensity) of the points that fell in it. Voxels far from the sensor can be evicted (and
//! published), so memory stays bounded by the neighbourhood, not the drive.

use rustc_hash::FxHashMap;

use crate::pointcloud::Point;

/// A voxel's points summed: x, y, z as offsets from the voxel's lowest corner (small numbers,
/// so f32 keeps them to well under a millimetre), and intensity. 24 bytes, so that the map of
/// a neighbourhood stays small.
#[derive(Debug, Clone, Copy, Default)]
struct Sum {
    offsets: [f32; 3],
    intensity: f32,
    n: u32,
    /// The scan that last added to it.
    last: u32,
}

type Key = (i32, i32, i32);

impl Sum {
    fn centroid(&self, key: &Key, size: f64) -> Point {
        let n = self.n as f64;
        let at = |k: i32, offset: f32| (k as f64 * size + offset as f64 / n) as f32;
        [
            at(key.0, self.offsets[0]),
            at(key.1, self.offsets[1]),
            at(key.2, self.offsets[2]),
            (self.intensity as f64 / n) as f32,
        ]
    }
}

/// Points accumulated per voxel of a fixed size.
#[derive(Debug, Clone)]
pub struct VoxelMap {
    size: f64,
    scans: u32,
    voxels: FxHashMap<Key, Sum>,
    /// The table's capacity with no markers of removed voxels in it: as last built, or grown.
    room: usize,
}

impl VoxelMap {
    /// An empty map of `size`-metre voxels.
    pub fn new(size: f64) -> Self {
        VoxelMap {
            size,
            scans: 0,
            voxels: FxHashMap::default(),
            room: 0,
        }
    }

    /// Adds one scan's world-frame points within `range` (horizontally) of `(x, y)`.
    pub fn add_near(&mut self, points: &[Point], x: f64, y: f64, range: f64) {
        let r2 = (range * range) as f32;
        let (x, y) = (x as f32, y as f32);
        self.add_all(
            points
                .iter()
                .filter(|p| (p[0] - x).powi(2) + (p[1] - y).powi(2) <= r2),
        );
    }

    /// Adds one scan's world-frame points.
    pub fn add(&mut self, points: &[Point]) {
        self.add_all(points.iter());
    }

    fn add_all<'p>(&mut self, points: impl Iterator<Item = &'p Point>) {
        self.scans += 1;
        let scan = self.scans;
        let inv = 1.0 / self.size;
        let size = self.size;
        for p in points {
            let cell = |v: f32| (v as f64 * inv).floor();
            let (i, j, k) = (cell(p[0]), cell(p[1]), cell(p[2]));
            let s = self
                .voxels
                .entry((i as i32, j as i32, k as i32))
                .or_default();
            s.offsets[0] += (p[0] as f64 - i * size) as f32;
            s.offsets[1] += (p[1] as f64 - j * size) as f32;
            s.offsets[2] += (p[2] as f64 - k * size) as f32;
            s.intensity += p[3];
            s.n += 1;
            s.last = scan;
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
        in_voxel_order(
            self.voxels
                .iter()
                .map(|(k, s)| (*k, s.centroid(k, self.size))),
        )
    }

    /// Removes the voxels left behind — no point added in the last `stale` scans, and centroid
    /// more than `radius` from `(x, y)` horizontally — and returns their points, ordered by
    /// voxel. Voxels ahead, still being seen, stay and keep refining.
    pub fn evict_behind(&mut self, x: f64, y: f64, radius: f64, stale: u32) -> Vec<Point> {
        let r2 = radius * radius;
        let newest = self.scans;
        let size = self.size;
        // The table's capacity counts its free places: a marker of a removed voxel takes one.
        self.room = self.room.max(self.voxels.capacity());
        // Staleness first: it is one comparison, and most voxels near the sensor fail it.
        let far = |k: &Key, s: &Sum| {
            s.last + stale <= newest && {
                let c = s.centroid(k, size);
                let (dx, dy) = (c[0] as f64 - x, c[1] as f64 - y);
                dx * dx + dy * dy > r2
            }
        };
        let behind = in_voxel_order(
            self.voxels
                .extract_if(|k, s| far(k, s))
                .map(|(k, s)| (k, s.centroid(&k, size))),
        );
        // Removed voxels can leave markers that take up the table's room. Once they leave
        // less than an eighth of the voxels' number free, the table would double the next
        // time it fills, though the voxels have not grown: it is rebuilt at its size instead.
        // (Not when the markers are few: the table is then full of voxels, and grows.)
        let (len, capacity) = (self.voxels.len(), self.voxels.capacity());
        if capacity - len < len / 8 && self.room - capacity >= len / 8 {
            let mut rebuilt =
                FxHashMap::with_capacity_and_hasher(len + len / 8, Default::default());
            rebuilt.extend(self.voxels.drain());
            self.voxels = rebuilt;
            self.room = self.voxels.capacity();
        }
        behind
    }
}

/// The points of `voxels` ordered by voxel, lexicographically: by a radix sort of the voxel
/// packed into 63 bits beside its point where it fits (within a million voxels of the origin
/// on each axis), which takes a third of the time of comparing keys on a large map, and by
/// comparing otherwise. The packed key is worked out as the voxels come, once, not on every
/// pass of the sort. Before the sort, each axis is repacked from its lowest voxel in as many
/// bits as its span needs: the sort makes a pass per byte of the key that varies, 3 on the
/// 30-scan bench log's map instead of 8.
fn in_voxel_order(voxels: impl Iterator<Item = (Key, Point)>) -> Vec<Point> {
    const HALF: i64 = 1 << 20;
    const BITS: u32 = 21;
    const MASK: u64 = (1 << BITS) - 1;
    let fields = |k: &Key| {
        let fields = [k.0, k.1, k.2].map(|c| c as i64 + HALF);
        fields
            .iter()
            .all(|c| (0..2 * HALF).contains(c))
            .then(|| fields.map(|c| c as u64))
    };
    let pack = |[i, j, k]: [u64; 3], widths: [u32; 2]| (i << widths[0] | j) << widths[1] | k;
    let unpack = |v: u64| {
        let c = |shift: u32| ((v >> shift) & MASK) as i64 - HALF;
        (c(2 * BITS) as i32, c(BITS) as i32, c(0) as i32)
    };
    let mut packed: Vec<(u64, Point)> = Vec::with_capacity(voxels.size_hint().0);
    let mut far: Vec<(Key, Point)> = Vec::new();
    let (mut low, mut high) = ([MASK; 3], [0; 3]);
    for (key, point) in voxels {
        match fields(&key) {
            Some(f) if far.is_empty() => {
                for a in 0..3 {
                    low[a] = low[a].min(f[a]);
                    high[a] = high[a].max(f[a]);
                }
                packed.push((pack(f, [BITS, BITS]), point));
            }
            _ => far.push((key, point)),
        }
    }
    if far.is_empty() {
        if packed.is_empty() {
            return Vec::new();
        }
        let width = |a: usize| u64::BITS - (high[a] - low[a]).leading_zeros();
        let widths = [width(1), width(2)];
        if width(0) + widths[0] + widths[1] <= u32::BITS {
            for (v, _) in &mut packed {
                let f = [2 * BITS, BITS, 0].map(|shift| (*v >> shift) & MASK);
                *v = pack([f[0] - low[0], f[1] - low[1], f[2] - low[2]], widths);
            }
            radsort::sort_by_key(&mut packed, |(key, _)| *key as u32);
        } else {
            radsort::sort_by_key(&mut packed, |(key, _)| *key);
        }
        return packed.into_iter().map(|(_, p)| p).collect();
    }
    far.extend(packed.into_iter().map(|(v, p)| (unpack(v), p)));
    far.sort_unstable_by_key(|(k, _)| *k);
    far.into_iter().map(|(_, p)| p).collect()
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

    #[test]
    fn voxels_come_out_in_key_order_near_and_far_from_the_origin() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        // Keys of 27 bits once repacked, of 60, and too far from the origin to pack.
        for spread in [50.0f32, 1e5, 1e6] {
            let mut map = VoxelMap::new(0.2);
            let points: Vec<Point> = (0..5000)
                .map(|_| {
                    // Each axis of its own span, and crossing zero.
                    let mut c = |s: f32| rng.random_range(-s..s / 2.0);
                    [c(spread), c(spread / 4.0), c(spread / 16.0), 1.0]
                })
                .collect();
            map.add(&points);
            let out = map.points();
            assert_eq!(out.len(), map.len());
            let keys: Vec<Key> = out
                .iter()
                .map(|p| {
                    let cell = |v: f32| (v as f64 / 0.2).floor() as i32;
                    (cell(p[0]), cell(p[1]), cell(p[2]))
                })
                .collect();
            assert!(keys.windows(2).all(|w| w[0] < w[1]), "spread {spread}");
        }
    }

    #[test]
    fn eviction_forgets_only_stale_far_voxels_and_returns_them() {
        let mut map = VoxelMap::new(1.0);
        map.add(&[
            [0.5, 0.5, 0.0, 1.0],
            [50.5, 0.5, 0.0, 2.0],
            [-60.5, 0.5, 3.0, 3.0],
        ]);
        map.add(&[[50.5, 0.5, 0.0, 2.0]]);
        let far = map.evict_behind(0.0, 0.0, 40.0, 1);
        assert_eq!(
            far,
            [[-60.5, 0.5, 3.0, 3.0]],
            "the voxel seen in the last scan stays"
        );
        assert_eq!(map.points(), [[0.5, 0.5, 0.0, 1.0], [50.5, 0.5, 0.0, 2.0]]);
    }

    #[test]
    fn a_neighbourhood_moving_on_keeps_its_table_size() {
        // A strip of 120 × 100 voxels moving on by 10 a scan: about 12k voxels are kept
        // throughout, filling the table's 14k places about as full as the 300-scan bench
        // log's voxels fill theirs, and 1k come in and 1k leave each scan. Without the
        // rebuild, the markers of the voxels removed make the table double within 15 scans.
        let mut map = VoxelMap::new(1.0);
        let mut most = 0;
        for scan in 0..400 {
            let points: Vec<Point> = (scan * 10..scan * 10 + 120)
                .flat_map(|i| (0..100).map(move |j| [i as f32 + 0.5, j as f32 + 0.5, 0.5, 1.0]))
                .collect();
            map.add(&points);
            let front = (scan * 10 + 120) as f64;
            // Just more than the strip's length: a voxel is forgotten a scan after it left.
            map.evict_behind(front, 50.0, 121.0, 1);
            most = most.max(map.len());
            assert!(
                map.voxels.capacity() <= 2 * most,
                "scan {scan}: room for {} voxels, at most {most} held",
                map.voxels.capacity()
            );
        }
    }
}
