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

use super::{Cell, GridWindow, UNKNOWN, cell_of};
use crate::grid::logodds::LogOdds;
use crate::math::Point3;
use crate::pointcloud::Point;

/// Mark of a cell a ray passed through in the obstacle band, or a ground return.
pub const MISS: u8 = 1;
/// Mark of a cell holding an obstacle return.
pub const HIT: u8 = 2;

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

/// What one scan saw, on its window: [`MISS`], [`HIT`] or 0 (nothing) per cell.
#[derive(Debug, Clone)]
pub struct ScanEvidence {
    /// The cells covered.
    pub window: GridWindow,
    /// One mark per cell, row-major.
    pub marks: Vec<u8>,
}

impl ScanEvidence {
    /// The scan alone as grid values: a hit's probability, a miss's, or unknown.
    pub fn to_cells(&self, logodds: &LogOdds) -> Vec<i8> {
        let hit = LogOdds::to_cell(logodds.accumulate(0.0, 1, 0));
        let miss = LogOdds::to_cell(logodds.accumulate(0.0, 0, 1));
        self.marks
            .iter()
            .map(|&m| match m {
                HIT => hit,
                MISS => miss,
                _ => UNKNOWN,
            })
            .collect()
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
        let inv = 1.0 / resolution;
        let index = |x: f64, y: f64| {
            let (i, j) = (
                (x * inv).floor() as i64 - lo.0,
                (y * inv).floor() as i64 - lo.1,
            );
            (i >= 0 && j >= 0 && (i as usize) < width && (j as usize) < height)
                .then(|| j as usize * width + i as usize)
        };
        for p in points {
            if let Some(k) = index(p[0] as f64, p[1] as f64) {
                lowest[k] = lowest[k].min(p[2]);
            }
        }
        let r = params.ground_radius as i64;
        let mut z = vec![f32::NAN; width * height];
        for j in 0..height as i64 {
            for i in 0..width as i64 {
                let mut m = f32::INFINITY;
                for dj in -r..=r {
                    for di in -r..=r {
                        let (a, b) = (i + di, j + dj);
                        if a >= 0 && b >= 0 && (a as usize) < width && (b as usize) < height {
                            m = m.min(lowest[b as usize * width + a as usize]);
                        }
                    }
                }
                if m.is_finite() {
                    z[j as usize * width + i as usize] = m;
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
        let ratio = self.resolution / window.resolution;
        let coarse = |c: i64, o: i64| ((c as f64 + 0.5) / ratio).floor() as i64 - o;
        let columns: Vec<i64> = (0..window.width as i64)
            .map(|i| coarse(window.origin.0 + i, self.origin.0))
            .collect();
        let mut out = Vec::with_capacity(window.len());
        for j in 0..window.height as i64 {
            let cj = coarse(window.origin.1 + j, self.origin.1);
            for &ci in &columns {
                let inside =
                    ci >= 0 && cj >= 0 && (ci as usize) < self.width && (cj as usize) < self.height;
                let z = if inside {
                    self.z[cj as usize * self.width + ci as usize]
                } else {
                    f32::NAN
                };
                out.push(if z.is_nan() { self.fallback } else { z });
            }
        }
        out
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

/// Rays from the sensor `(su, sv)` at height `z0` to the end cell centre `(eu, ev)` at heights
/// `z0 + dz_lo ..= z0 + dz_hi`, in window cell units.
#[derive(Debug, Clone, Copy)]
struct Segment {
    su: f64,
    sv: f64,
    eu: f64,
    ev: f64,
    z0: f32,
    dz_lo: f32,
    dz_hi: f32,
}

/// Marks [`MISS`] in each cell the rays cross between parameters `t0` and `t1` (excluding their
/// end cell) where the height of one of them above that cell's ground is within `band`.
///
/// A grid walk (Amanatides & Woo) written without data-dependent branches in its loop: which
/// axis steps next is a coin toss for a diagonal ray, so the step is selected, not branched on.
/// The walk makes exactly the steps from the start cell to the end cell, so it stays inside the
/// rectangle the two span.
fn clear_along(
    ray: &Segment,
    t0: f64,
    t1: f64,
    band: &(f32, f32),
    ground: &[f32],
    window: &GridWindow,
    marks: &mut [u8],
) {
    let (du, dv) = (ray.eu - ray.su, ray.ev - ray.sv);
    let (i, j) = (
        (ray.su + t0 * du).floor() as i64,
        (ray.sv + t0 * dv).floor() as i64,
    );
    let (ie, je) = (ray.eu.floor() as i64, ray.ev.floor() as i64);
    let (w, h) = (window.width as i64, window.height as i64);
    let inside = |i: i64, j: i64| i >= 0 && j >= 0 && i < w && j < h;
    if !inside(i, j) || !inside(ie, je) {
        return;
    }
    let axis = |c: i64, end: i64, o: f64, d: f64, stride: i64| {
        let steps = (end - c).abs();
        if steps == 0 || d == 0.0 {
            return (0, f64::INFINITY, f64::INFINITY, 0);
        }
        let up = end > c;
        let boundary = ((c + up as i64) as f64 - o) / d;
        (
            steps,
            boundary,
            1.0 / d.abs(),
            if up { stride } else { -stride },
        )
    };
    let (mut ni, mut t_i, dt_i, step_i) = axis(i, ie, ray.su, du, 1);
    let (mut nj, mut t_j, dt_j, step_j) = axis(j, je, ray.sv, dv, w);
    let mut k = j * w + i;
    let mut t_enter = t0;
    for _ in 0..ni + nj {
        if t_enter >= t1 {
            return;
        }
        let exit = t_i.min(t_j);
        let t_mid = 0.5 * (t_enter + exit.min(1.0));
        let z = ray.z0 - ground[k as usize];
        let (low, high) = (z + t_mid as f32 * ray.dz_lo, z + t_mid as f32 * ray.dz_hi);
        marks[k as usize] |= (high >= band.0 && low <= band.1) as u8 * MISS;
        let along_i = t_i < t_j;
        t_enter = exit;
        k += if along_i { step_i } else { step_j };
        ni -= along_i as i64;
        nj -= !along_i as i64;
        t_i = if !along_i {
            t_i
        } else if ni == 0 {
            f64::INFINITY
        } else {
            t_i + dt_i
        };
        t_j = if along_i {
            t_j
        } else if nj == 0 {
            f64::INFINITY
        } else {
            t_j + dt_j
        };
    }
}

/// What a deduplicated ray does at its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum End {
    /// Past the range limit, or an overhang: only clears on the way.
    Nothing = 0,
    Ground = 1,
    Obstacle = 2,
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

    let ground_cells = ground.on_window(window);
    let (g_lo, g_hi) = ground_cells
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &g| {
            (lo.min(g), hi.max(g))
        });

    // Deduplicate: one ray per (end cell, height step, end kind). Neighbours in a scan often
    // share their key, so repeats are dropped before the sort.
    let mut rays: Vec<u64> = Vec::with_capacity(points.len() / 2);
    let (max_r2, inv_step) = (max_range * max_range, 1.0 / params.height_step);
    let keys = points.iter().filter_map(|p| {
        let (dx, dy) = (p[0] as f64 - sensor.x, p[1] as f64 - sensor.y);
        let r2 = dx * dx + dy * dy;
        let (x, y, z, truncated) = if r2 > max_r2 {
            let f = max_range / r2.sqrt();
            let z = sensor.z + (p[2] as f64 - sensor.z) * f;
            (sensor.x + dx * f, sensor.y + dy * f, z, true)
        } else {
            (p[0] as f64, p[1] as f64, p[2] as f64, false)
        };
        let index = window.index(cell_of(x, y, res))?;
        let end = if truncated {
            End::Nothing
        } else {
            let above = p[2] - ground_cells[index];
            if above < h_min {
                End::Ground
            } else if above <= h_max {
                End::Obstacle
            } else {
                End::Nothing
            }
        };
        let zq = ((z * inv_step).round() as i64).clamp(-(1 << 20), 1 << 20) + (1 << 20);
        Some((index as u64) << 24 | (zq as u64) << 2 | end as u64)
    });
    for key in keys {
        if rays.last() != Some(&key) {
            rays.push(key);
        }
    }
    radsort::sort(&mut rays);
    rays.dedup();

    let (su, sv) = (
        sensor.x / res - window.origin.0 as f64,
        sensor.y / res - window.origin.1 as f64,
    );
    let sz = sensor.z as f32;
    let band = (h_min, clear_max);
    // Rays into the same end cell walk the same cells; one walk serves each run of their end
    // heights with no gap wider than the band (so that, at any point of the walk, the run's
    // heights there leave no gap the band could fall into unseen).
    let step = params.height_step as f32;
    let z_of = |ray: u64| (((ray >> 2) & ((1 << 22) - 1)) as i64 - (1 << 20)) as f32 * step;
    let mut walks: Vec<(usize, f32, f32)> = Vec::with_capacity(rays.len());
    for &ray in &rays {
        let (index, z) = ((ray >> 24) as usize, z_of(ray));
        match walks.last_mut() {
            Some((i, _, hi)) if *i == index && z - *hi <= band.1 - band.0 => *hi = z,
            _ => walks.push((index, z, z)),
        }
    }
    let chunk = walks
        .len()
        .div_ceil(rayon::current_num_threads().max(1))
        .max(1);
    let marks = walks
        .par_chunks(chunk)
        .map(|walks| {
            let mut marks = vec![0u8; window.len()];
            for &(index, z_lo, z_hi) in walks {
                let end_cell = window.cell(index);
                let (eu, ev) = (
                    (end_cell.0 - window.origin.0) as f64 + 0.5,
                    (end_cell.1 - window.origin.1) as f64 + 0.5,
                );
                // Only the stretch where a ray can be in the clearing band anywhere in the
                // window is walked; each cell then checks its own ground.
                let band_anywhere = (g_lo + h_min, g_hi + clear_max);
                let Some((t0, t1)) = walk_stretch(sz, z_lo, z_hi, band_anywhere) else {
                    continue;
                };
                let ray = Segment {
                    su,
                    sv,
                    eu,
                    ev,
                    z0: sz,
                    dz_lo: z_lo - sz,
                    dz_hi: z_hi - sz,
                };
                clear_along(
                    &ray,
                    t0 as f64,
                    t1 as f64,
                    &band,
                    &ground_cells,
                    window,
                    &mut marks,
                );
            }
            marks
        })
        .reduce(
            || vec![0u8; window.len()],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x |= y;
                }
                a
            },
        );
    let mut marks = if marks.is_empty() {
        vec![0u8; window.len()]
    } else {
        marks
    };

    // End cells: ground returns are misses, obstacle returns hits, and hits win.
    for &ray in &rays {
        let index = (ray >> 24) as usize;
        match ray & 3 {
            1 if marks[index] != HIT => marks[index] = MISS,
            2 => marks[index] = HIT,
            _ => {}
        }
    }
    ScanEvidence {
        window: *window,
        marks,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat_ground_scan(sensor: &Point3<f64>, radii: &[f64], extra: &[Point]) -> Vec<Point> {
        let mut points = Vec::new();
        for k in 0..720 {
            let a = k as f64 * std::f64::consts::TAU / 720.0;
            for &r in radii {
                points.push([
                    (sensor.x + r * a.cos()) as f32,
                    (sensor.y + r * a.sin()) as f32,
                    0.0,
                    0.3,
                ]);
            }
        }
        points.extend_from_slice(extra);
        points
    }

    #[test]
    fn a_ray_clears_each_cell_it_crosses_in_the_band_once_and_not_its_end() {
        let window = GridWindow::spanning((0, 0), (9, 9), 1.0);
        let ground = vec![0.0f32; window.len()];
        let mut marks = vec![0u8; window.len()];
        // From (0.5, 0.5) at 0.5 m to (3.5, 1.5) at 0.5 m: crosses (0,0) (1,0) (2,1) or (1,1)...
        let ray = Segment {
            su: 0.5,
            sv: 0.5,
            eu: 3.5,
            ev: 1.5,
            z0: 0.5,
            dz_lo: 0.0,
            dz_hi: 0.0,
        };
        clear_along(&ray, 0.0, 1.0, &(0.3, 1.0), &ground, &window, &mut marks);
        let cleared: Vec<_> = (0..window.len())
            .filter(|&k| marks[k] == MISS)
            .map(|k| window.cell(k))
            .collect();
        assert_eq!(cleared.len(), 4, "{cleared:?}");
        assert!(cleared.contains(&(0, 0)) && !cleared.contains(&(3, 1)));
        // The same ray 2 m up clears nothing.
        let mut marks = vec![0u8; window.len()];
        clear_along(
            &Segment { z0: 2.0, ..ray },
            0.0,
            1.0,
            &(0.3, 1.0),
            &ground,
            &window,
            &mut marks,
        );
        assert!(!marks.contains(&MISS));
    }

    #[test]
    fn one_walk_for_a_run_of_end_heights_clears_what_the_rays_clear_one_by_one() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let window = GridWindow::spanning((0, 0), (99, 99), 0.2);
        // Uneven ground, up to ±0.6 m.
        let ground: Vec<f32> = (0..window.len())
            .map(|_| rng.random_range(-0.6..0.6))
            .collect();
        let band = (0.3f32, 1.0f32);
        let anywhere = (-0.6 + band.0, 0.6 + band.1);
        let (su, sv, sz) = (50.3, 49.6, 1.73f32);
        let mut compared = 0;
        for _ in 0..400 {
            let (eu, ev) = (
                rng.random_range(0..100) as f64 + 0.5,
                rng.random_range(0..100) as f64 + 0.5,
            );
            // A run of end heights, no gap wider than the band.
            let mut heights = vec![rng.random_range(-1.0f32..3.0)];
            for _ in 0..rng.random_range(0..6) {
                let last = *heights.last().unwrap();
                heights.push(last + rng.random_range(0.0..band.1 - band.0));
            }
            let ray = |lo: f32, hi: f32| Segment {
                su,
                sv,
                eu,
                ev,
                z0: sz,
                dz_lo: lo - sz,
                dz_hi: hi - sz,
            };
            let mut one_by_one = vec![0u8; window.len()];
            for &z in &heights {
                if let Some((t0, t1)) = band_stretch(sz, z, anywhere.0, anywhere.1) {
                    let (t0, t1) = (t0 as f64, t1 as f64);
                    clear_along(&ray(z, z), t0, t1, &band, &ground, &window, &mut one_by_one);
                }
            }
            let mut together = vec![0u8; window.len()];
            let (lo, hi) = (heights[0], *heights.last().unwrap());
            if let Some((t0, t1)) = walk_stretch(sz, lo, hi, anywhere) {
                let (t0, t1) = (t0 as f64, t1 as f64);
                clear_along(&ray(lo, hi), t0, t1, &band, &ground, &window, &mut together);
            }
            let differ = (0..window.len())
                .filter(|&k| one_by_one[k] != together[k])
                .count();
            assert_eq!(differ, 0, "heights {heights:?} to ({eu}, {ev})");
            compared += one_by_one.iter().filter(|&&m| m == MISS).count();
        }
        assert!(compared > 1000, "the rays cleared cells: {compared}");
    }

    #[test]
    fn ground_returns_clear_the_space_around_the_sensor() {
        let sensor = Point3::new(0.0, 0.0, 1.73);
        let window = GridWindow::centred_on(&sensor, 50.0, 0.2);
        let evidence = scan_evidence(
            &flat_ground_scan(&sensor, &[3.0, 6.0, 10.0, 15.0, 20.0], &[]),
            &sensor,
            &window,
            &RaycastParams::default(),
        );
        let at = |x: f64, y: f64| evidence.marks[window.index(cell_of(x, y, 0.2)).unwrap()];
        assert_eq!(at(5.0, 0.1), MISS);
        assert_eq!(at(-8.0, 0.05), MISS);
        assert_eq!(at(24.0, 0.0), 0, "nothing seen past the last ring");
        assert!(!evidence.marks.contains(&HIT));
    }

    #[test]
    fn a_pole_is_a_hit_and_a_beam_flying_over_a_car_does_not_clear_it() {
        let sensor = Point3::new(0.0, 0.0, 1.73);
        let window = GridWindow::centred_on(&sensor, 60.0, 0.2);
        // Ground seen out to 6 m; a pole at (8, 0) with returns 0.5..2 m up; a wall at (20, 8.4)
        // hit 6 m up by a ray that passes (12, 5) 4.4 m up, where a car could stand unseen.
        let mut extra: Vec<Point> = (0..6)
            .map(|k| [8.0, 0.05, 0.5 + 0.3 * k as f32, 0.5])
            .collect();
        extra.push([20.1, 8.4, 6.0, 0.5]);
        let evidence = scan_evidence(
            &flat_ground_scan(&sensor, &[3.0, 6.0], &extra),
            &sensor,
            &window,
            &RaycastParams::default(),
        );
        let at = |x: f64, y: f64| evidence.marks[window.index(cell_of(x, y, 0.2)).unwrap()];
        assert_eq!(at(8.0, 0.05), HIT);
        assert_eq!(
            at(12.0, 5.0),
            0,
            "a ray high above a cell does not clear it"
        );
        assert_eq!(
            at(4.5, 0.1),
            MISS,
            "ground seen beyond is cleared on the way"
        );
        assert_eq!(at(20.1, 8.4), 0, "an overhang is not a hit");
    }
}
