//! One scan's evidence by ray casting: which cells it saw free (miss) and occupied (hit).
//!
//! Returns are classed by their height above the local ground: below `obstacle_min_height`
//! ground, up to `obstacle_max_height` obstacle, above that overhang (ignored as a hit). A 2D
//! ray from the sensor to each return clears a cell only where the ray's height there lies in
//! the low part of the obstacle band, `obstacle_min_height..clear_max_height` above that cell's
//! ground: a beam that ends on a wall 10 m up has flown over the car in between and says
//! nothing about it, and neither does a beam skimming a 1.5 m car roof at 1.8 m, which a band
//! reaching up to the sensor's height would let carve the car away. An obstacle end cell gets
//! a hit, a ground end cell a miss; a hit wins over a miss in the same scan, and each cell is updated at most
//! once per scan. Returns are first deduplicated by end cell and height step, so the cost grows
//! with cells, not points, and the rays into one end cell share one walk.

use rayon::prelude::*;

use super::evidence::{End, HIT, MISS, ScanEvidence};
use super::returns::{Coarse, EndRule};
use super::walk::{Segment, Walk, clear_all};
use super::{Cell, GridWindow, cell_of};
use crate::math::Point3;
use crate::pointcloud::Point;

/// Ray casting parameters.
#[derive(Debug, Clone)]
pub struct RaycastParams {
    /// Returns less than this above the local ground are ground, in m. Default 0.3.
    pub obstacle_min_height: f64,
    /// Returns more than this above the local ground are overhangs, in m. Default 2.0.
    pub obstacle_max_height: f64,
    /// A ray clears a cell only where it passes between `obstacle_min_height` and this above
    /// the cell's ground, in m: below the roofs of the cars it must not carve, and below the
    /// sensor. Default 1.0.
    pub clear_max_height: f64,
    /// Rays are traced at most this far (horizontally); farther returns only clear up to it,
    /// in m. Default: half the grid extent.
    pub max_range: Option<f64>,
    /// Cell size of the ground estimate, in m. Default 1.0.
    pub ground_cell: f64,
    /// The local ground is the lowest return within this many ground cells. Default 2.
    pub ground_radius: usize,
    /// Return heights are rounded to this step when deduplicating rays, in m. Default 0.25.
    pub height_step: f64,
}

impl Default for RaycastParams {
    fn default() -> Self {
        RaycastParams {
            obstacle_min_height: 0.3,
            obstacle_max_height: 2.0,
            clear_max_height: 1.0,
            max_range: None,
            ground_cell: 1.0,
            ground_radius: 2,
            height_step: 0.25,
        }
    }
}

/// The local ground height, on a coarse grid over the scan's window.
#[derive(Debug, Clone)]
pub struct Ground {
    resolution: f64,
    origin: Cell,
    width: usize,
    height: usize,
    z: Vec<f32>,
    fallback: f32,
}

impl Ground {
    /// Estimates the ground under `window` from `points`: per coarse cell the lowest return
    /// within `radius` cells; where there is none, the median of those near the sensor.
    pub fn estimate(
        points: &[Point],
        sensor: &Point3<f64>,
        window: &GridWindow,
        params: &RaycastParams,
    ) -> Ground {
        let resolution = params.ground_cell;
        let lo = cell_of(
            window.origin.0 as f64 * window.resolution,
            window.origin.1 as f64 * window.resolution,
            resolution,
        );
        let span = |n: usize| (n as f64 * window.resolution / resolution).ceil() as usize + 1;
        let (width, height) = (span(window.width), span(window.height));
        let mut lowest = vec![f32::INFINITY; width * height];
        let grid = Coarse {
            inv: 1.0 / resolution,
            origin: lo,
            width,
            height,
        };
        grid.lower(points, &mut lowest);
        // The lowest within `radius` cells: along rows, then along columns, which is the
        // lowest over the square.
        let r = params.ground_radius;
        let mut along_rows = vec![f32::INFINITY; width * height];
        for (row, out) in lowest
            .chunks_exact(width)
            .zip(along_rows.chunks_exact_mut(width))
        {
            for (i, out) in out.iter_mut().enumerate() {
                *out = row[i.saturating_sub(r)..(i + r + 1).min(width)]
                    .iter()
                    .fold(f32::INFINITY, |m, &z| m.min(z));
            }
        }
        let mut z = vec![f32::NAN; width * height];
        for j in 0..height {
            let rows = j.saturating_sub(r)..(j + r + 1).min(height);
            for i in 0..width {
                let m = rows
                    .clone()
                    .map(|b| along_rows[b * width + i])
                    .fold(f32::INFINITY, f32::min);
                if m.is_finite() {
                    z[j * width + i] = m;
                }
            }
        }
        let mut near: Vec<f32> = Vec::new();
        for (k, &m) in lowest.iter().enumerate() {
            let (i, j) = ((k % width) as i64 + lo.0, (k / width) as i64 + lo.1);
            let (x, y) = ((i as f64 + 0.5) * resolution, (j as f64 + 0.5) * resolution);
            if m.is_finite() && (x - sensor.x).hypot(y - sensor.y) < 20.0 {
                near.push(m);
            }
        }
        near.sort_by(f32::total_cmp);
        let fallback = near
            .get(near.len() / 2)
            .copied()
            .unwrap_or(sensor.z as f32 - 1.7);
        Ground {
            resolution,
            origin: lo,
            width,
            height,
            z,
            fallback,
        }
    }

    /// The ground height under each cell of `window`, row-major.
    pub fn on_window(&self, window: &GridWindow) -> Vec<f32> {
        self.lookup(window).cells()
    }

    /// The ground under the cells of `window`, as the coarse grid and where each of the
    /// window's columns and rows falls in it: small enough to stay in cache.
    fn lookup(&self, window: &GridWindow) -> GroundLookup {
        let ratio = self.resolution / window.resolution;
        // One column and one row more, of the fallback, for the cells outside.
        let stride = self.width + 1;
        let mut filled = vec![self.fallback; stride * (self.height + 1)];
        for (row, z) in self.z.chunks_exact(self.width).enumerate() {
            for (cell, &z) in filled[row * stride..].iter_mut().zip(z) {
                if !z.is_nan() {
                    *cell = z;
                }
            }
        }
        let coarse = |c: i64, o: i64, n: usize| {
            let k = ((c as f64 + 0.5) / ratio).floor() as i64 - o;
            if k >= 0 && (k as usize) < n {
                k as usize
            } else {
                n
            }
        };
        GroundLookup {
            filled,
            columns: (0..window.width as i64)
                .map(|i| coarse(window.origin.0 + i, self.origin.0, self.width) as u32)
                .collect(),
            rows: (0..window.height as i64)
                .map(|j| (coarse(window.origin.1 + j, self.origin.1, self.height) * stride) as u32)
                .collect(),
        }
    }
}

/// [`Ground`] on a window's cells, by column and row.
struct GroundLookup {
    filled: Vec<f32>,
    columns: Vec<u32>,
    /// Offset of each row's coarse row in `filled`.
    rows: Vec<u32>,
}

impl GroundLookup {
    /// The ground under every cell of the window, row-major.
    fn cells(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.columns.len() * self.rows.len());
        for j in 0..self.rows.len() {
            out.extend((0..self.columns.len()).map(|i| self.at(i, j)));
        }
        out
    }

    /// The ground under window cell `(i, j)`.
    #[inline]
    fn at(&self, i: usize, j: usize) -> f32 {
        self.filled[(self.rows[j] + self.columns[i]) as usize]
    }
}

/// Bounds of the ground seen by rays from the sensor, per direction: for each of [`SECTORS`]
/// wedges around the sensor, the lowest and highest ground of every window cell that reaches
/// into it. A ray lies in one wedge from the sensor to its end, so every cell it crosses is
/// bounded by its wedge's ground, usually much more tightly than by the window's.
struct SectorGround {
    lo: Vec<f32>,
    hi: Vec<f32>,
}

/// Wedges around the sensor: about 0.35° each, a quarter of a 0.2 m cell at 40 m.
const SECTORS: usize = 1024;

/// A pseudo-angle of `(x, y)` in `0..4`, rising with the angle from the +x axis: cheaper than
/// `atan2` and as good for ordering directions.
fn diamond(x: f64, y: f64) -> f64 {
    if y >= 0.0 {
        if x >= 0.0 {
            y / (x + y)
        } else {
            1.0 - x / (y - x)
        }
    } else if x < 0.0 {
        2.0 - y / (-x - y)
    } else {
        3.0 + x / (x - y)
    }
}

/// The wedge a direction points into.
fn sector_of(x: f64, y: f64) -> usize {
    if x == 0.0 && y == 0.0 {
        return 0;
    }
    ((diamond(x, y) * (SECTORS as f64 / 4.0)) as usize).min(SECTORS - 1)
}

impl SectorGround {
    /// From `ground` as `window`'s cells see it, for rays from `(su, sv)` (window cell units).
    fn new(ground: &Ground, window: &GridWindow, su: f64, sv: f64) -> SectorGround {
        let mut lo = vec![ground.fallback; SECTORS];
        let mut hi = vec![ground.fallback; SECTORS];
        // A window cell takes the ground of the coarse cell its centre is in, so each coarse
        // cell's footprint is grown by a window cell on every side to cover the cells that
        // take its ground.
        let ratio = ground.resolution / window.resolution;
        let (w, h) = (window.width as f64, window.height as f64);
        for cj in 0..ground.height {
            for ci in 0..ground.width {
                let z = ground.z[cj * ground.width + ci];
                if z.is_nan() {
                    continue; // the fallback, already everywhere
                }
                let u0 = (ground.origin.0 + ci as i64) as f64 * ratio - window.origin.0 as f64;
                let v0 = (ground.origin.1 + cj as i64) as f64 * ratio - window.origin.1 as f64;
                let (x0, x1) = (u0 - 1.0 - su, u0 + ratio + 1.0 - su);
                let (y0, y1) = (v0 - 1.0 - sv, v0 + ratio + 1.0 - sv);
                if x1 < -su || x0 > w - su || y1 < -sv || y0 > h - sv {
                    continue; // no window cell takes this ground
                }
                let mut update = |range: std::ops::Range<usize>| {
                    for k in range {
                        lo[k] = lo[k].min(z);
                        hi[k] = hi[k].max(z);
                    }
                };
                if x0 <= 0.0 && x1 >= 0.0 && y0 <= 0.0 && y1 >= 0.0 {
                    update(0..SECTORS); // around the sensor: every direction
                    continue;
                }
                let corners =
                    [(x0, y0), (x1, y0), (x0, y1), (x1, y1)].map(|(x, y)| sector_of(x, y));
                let (a, b) = (
                    *corners.iter().min().unwrap(),
                    *corners.iter().max().unwrap(),
                );
                if b - a <= SECTORS / 2 {
                    update(a..b + 1);
                } else {
                    // Across the wedges' seam (the +x axis): from the highest corner round to
                    // the lowest.
                    let (c, d) = (
                        *corners.iter().filter(|&&k| k < SECTORS / 2).max().unwrap(),
                        *corners.iter().filter(|&&k| k >= SECTORS / 2).min().unwrap(),
                    );
                    update(0..c + 1);
                    update(d..SECTORS);
                }
            }
        }
        SectorGround { lo, hi }
    }
}

/// The part `t0..t1` of `0..1` where a ray from height `z0` to `z1` lies between `lo` and
/// `hi`, if any.
fn band_stretch(z0: f32, z1: f32, lo: f32, hi: f32) -> Option<(f32, f32)> {
    if lo > hi {
        return None;
    }
    let dz = z1 - z0;
    if dz.abs() < 1e-6 {
        return (z0 >= lo && z0 <= hi).then_some((0.0, 1.0));
    }
    let (a, b) = ((lo - z0) / dz, (hi - z0) / dz);
    let (t0, t1) = (a.min(b).max(0.0), a.max(b).min(1.0));
    (t0 < t1).then_some((t0, t1))
}

/// The part of `0..1` where one of the rays from height `z0` to heights `z_lo..=z_hi` lies in
/// `band`: from where the first enters it to the end if one ends in it, else to where the last
/// leaves it. Entry and exit move monotonically with the end height, so the two extreme rays
/// bound the others.
fn walk_stretch(z0: f32, z_lo: f32, z_hi: f32, band: (f32, f32)) -> Option<(f32, f32)> {
    let (lo, hi) = band;
    let (a, b) = (
        band_stretch(z0, z_lo, lo, hi),
        band_stretch(z0, z_hi, lo, hi),
    );
    let t0 = [a, b].iter().flatten().map(|s| s.0).reduce(f32::min)?;
    let t1 = if z_lo <= hi && z_hi >= lo {
        1.0
    } else {
        [a, b].iter().flatten().map(|s| s.1).fold(0.0, f32::max)
    };
    Some((t0, t1))
}

/// Marks [`MISS`] in each cell the rays cross between parameters `t0` and `t1` (excluding their
/// end cell) where, at the middle of the cell's crossing, the height of one of them above that
/// cell's ground is within `band`: one [`Walk`], as [`scan_evidence`] makes them.
#[cfg(test)]
fn clear_along(
    ray: &Segment,
    t0: f64,
    t1: f64,
    band: &(f32, f32),
    ground: &[f32],
    window: &GridWindow,
    marks: &mut [u8],
) {
    if let Some(walk) = Walk::start(ray, t0, t1, window) {
        walk.finish(band, ground, marks);
    }
}

/// The end cells of one scan's rays: per cell of the window, one word of the kinds of end its
/// rays have (a bit per [`End`], the low [`KIND_BITS`]) and the height steps they end at (a
/// bit each for the [`STEPS`] steps around the sensor's height; the rare others in `far`).
/// One word, so that a return costs one access to the table.
#[derive(Debug, Default)]
struct EndCells {
    /// Height step of the first step bit.
    base: i64,
    cells: Vec<u64>,
    /// Whether every word is 0: [`EndCells::for_each_cell`] leaves them so.
    clean: bool,
    /// (cell, height step) of the ends outside the words' steps.
    far: Vec<(u32, i64)>,
}

/// Low bits of an [`EndCells`] word that hold the kinds of end.
const KIND_BITS: u32 = 3;

/// Height steps an [`EndCells`] word holds: ±7.5 m around the sensor at 0.25 m.
const STEPS: i64 = 64 - KIND_BITS as i64;

thread_local! {
    /// Kept per thread: the table spans the window, and a scan touches a small part of it.
    static END_CELLS: std::cell::RefCell<EndCells> = std::cell::RefCell::default();
}

impl EndCells {
    /// Readies the table for a window of `len` cells and height steps centred on step
    /// `centre`.
    fn reset(&mut self, len: usize, centre: i64) {
        if self.cells.len() != len {
            self.cells = super::zeroed(len);
        } else if !self.clean {
            self.cells.fill(0);
        }
        self.clean = true;
        self.far.clear();
        self.base = centre - STEPS / 2;
    }

    #[inline]
    fn add(&mut self, index: usize, zq: i64, end: End) {
        self.clean = false;
        let cell = &mut self.cells[index];
        let bit = zq - self.base;
        let height = if (0..STEPS).contains(&bit) {
            1 << (bit as u32 + KIND_BITS)
        } else {
            self.far.push((index as u32, zq));
            0
        };
        *cell |= 1 << end as u8 | height;
    }

    /// Calls `f(cell, heights, kinds)` for each cell with a ray in index order, with its
    /// distinct end height steps in ascending order, and leaves the table clean. Going through
    /// the whole table costs less than listing the cells as they are first touched: a branch
    /// on each return, and a sort.
    fn for_each_cell(&mut self, mut f: impl FnMut(usize, &mut dyn Iterator<Item = i64>, u8)) {
        self.far.sort_unstable();
        self.far.dedup();
        let mut far = self.far.as_slice();
        let base = self.base;
        for (index, word) in self.cells.iter_mut().enumerate() {
            if *word == 0 {
                continue;
            }
            let cell = std::mem::take(word);
            let index = index as u32;
            let split = far.partition_point(|&(i, _)| i <= index);
            let (own, rest) = far.split_at(split);
            far = rest;
            let mask = cell >> KIND_BITS;
            let low = own.iter().map(|&(_, zq)| zq).take_while(|&zq| zq < base);
            let mut left = mask;
            let bits = std::iter::from_fn(move || {
                (left != 0).then(|| {
                    let b = left.trailing_zeros() as i64;
                    left &= left - 1;
                    base + b
                })
            });
            let high = own.iter().map(|&(_, zq)| zq).skip_while(|&zq| zq < base);
            f(
                index as usize,
                &mut low.chain(bits).chain(high),
                (cell & ((1 << KIND_BITS) - 1)) as u8,
            );
        }
        self.clean = true;
    }
}

/// The evidence of one scan of world-frame `points` taken from `sensor`, on `window`.
pub fn scan_evidence(
    points: &[Point],
    sensor: &Point3<f64>,
    window: &GridWindow,
    params: &RaycastParams,
) -> ScanEvidence {
    let ground = Ground::estimate(points, sensor, window, params);
    let res = window.resolution;
    let max_range = params
        .max_range
        .unwrap_or(0.5 * window.width.min(window.height) as f64 * res);
    let (h_min, h_max) = (
        params.obstacle_min_height as f32,
        params.obstacle_max_height as f32,
    );
    let clear_max = params.clear_max_height.min(params.obstacle_max_height) as f32;

    let ground_at = ground.lookup(window);
    let ground_cells = ground_at.cells();
    // Deduplicate: per end cell, the set of end height steps and the kinds of end, in a table
    // over the window that each scan leaves clean for the next.
    let inv_step = 1.0 / params.height_step;
    let step = params.height_step as f32;
    let (walks, end_marks) = END_CELLS.with_borrow_mut(|ends| {
        ends.reset(window.len(), (sensor.z * inv_step).round() as i64);
        let rule = EndRule {
            sensor: (sensor.x, sensor.y, sensor.z),
            max_range,
            window: *window,
            inv_step,
            obstacle_min: h_min,
            obstacle_max: h_max,
        };
        rule.for_each_end(points, &ground_cells, |index, zq, end| {
            ends.add(index, zq, end)
        });
        // Rays into the same end cell walk the same cells; one walk serves each run of their
        // end heights with no gap wider than the band (so that, at any point of the walk, the
        // run's heights there leave no gap the band could fall into unseen).
        // About 10k walks for a KITTI-size scan.
        let mut walks: Vec<(usize, f32, f32)> = Vec::with_capacity(1 << 14);
        // Taken out of the table now: while this thread waits for the walks below, it may
        // run another scan's evidence, which reuses the table.
        let mut end_marks: Vec<(u32, u8)> = Vec::new();
        ends.for_each_cell(|index, heights, kinds| {
            if kinds & (1 << End::Obstacle as u8) != 0 {
                end_marks.push((index as u32, HIT));
            } else if kinds & (1 << End::Ground as u8) != 0 {
                end_marks.push((index as u32, MISS));
            }
            let mut run: Option<(f32, f32)> = None;
            for zq in heights {
                let z = zq as f32 * step;
                run = match run {
                    Some((lo, hi)) if z - hi <= clear_max - h_min => Some((lo, z)),
                    Some((lo, hi)) => {
                        walks.push((index, lo, hi));
                        Some((z, z))
                    }
                    None => Some((z, z)),
                };
            }
            if let Some((lo, hi)) = run {
                walks.push((index, lo, hi));
            }
        });
        (walks, end_marks)
    });

    let (su, sv) = (
        sensor.x / res - window.origin.0 as f64,
        sensor.y / res - window.origin.1 as f64,
    );
    let sz = sensor.z as f32;
    let band = (h_min, clear_max);
    let sectors = SectorGround::new(&ground, window, su, sv);
    let chunk = walks
        .len()
        .div_ceil(rayon::current_num_threads().max(1))
        .max(1);
    let marks = walks
        .par_chunks(chunk)
        .map(|walks| {
            let mut marks = super::zeroed(window.len());
            let starts = walks.iter().filter_map(|&(index, z_lo, z_hi)| {
                let end_cell = window.cell(index);
                let (eu, ev) = (
                    (end_cell.0 - window.origin.0) as f64 + 0.5,
                    (end_cell.1 - window.origin.1) as f64 + 0.5,
                );
                // Only the stretch where a ray can be in the clearing band over the ground of
                // its wedge is walked; each cell then checks its own ground.
                let sector = sector_of(eu - su, ev - sv);
                let band_here = (sectors.lo[sector] + h_min, sectors.hi[sector] + clear_max);
                let (t0, t1) = walk_stretch(sz, z_lo, z_hi, band_here)?;
                let ray = Segment::new((su, sv, sz), (eu, ev), z_lo, z_hi);
                Walk::start(&ray, t0 as f64, t1 as f64, window)
            });
            clear_all(starts, &band, &ground_cells, &mut marks);
            marks
        })
        .reduce(
            || super::zeroed(window.len()),
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x |= y;
                }
                a
            },
        );
    let mut marks = if marks.is_empty() {
        super::zeroed(window.len())
    } else {
        marks
    };

    // End cells: ground returns are misses, obstacle returns hits, and hits win.
    for (index, mark) in end_marks {
        marks[index as usize] = mark;
    }
    ScanEvidence {
        window: *window,
        marks,
    }
}

#[cfg(test)]
mod tests;
