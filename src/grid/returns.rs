//! Where each return of a scan falls, for ray casting: the lowest return on each cell of the
//! ground's grid, and each return's end — its cell on the window, its height step and what it
//! does there. A scan has about 125k returns and each is worked out alone, so on x86-64 with
//! AVX2 four go through at once, in the lanes of vector registers; elsewhere, one at a time.
//! Both make the same arithmetic on each return, so they give the same results.

use super::evidence::End;
use super::{GridWindow, cell_of};
use crate::pointcloud::Point;

/// What places a return's end: the sensor, how far rays go, the window, the height steps and
/// the heights above the ground that class an end.
#[derive(Debug, Clone, Copy)]
pub(super) struct EndRule {
    pub(super) sensor: (f64, f64, f64),
    /// Returns further than this (horizontally) are cut back to it, and end in nothing.
    pub(super) max_range: f64,
    pub(super) window: GridWindow,
    /// 1 / the height step.
    pub(super) inv_step: f64,
    /// Below this above the ground, an end is ground; up to `obstacle_max`, an obstacle.
    pub(super) obstacle_min: f32,
    pub(super) obstacle_max: f32,
}

/// Height steps are clamped to this many either side of 0.
const MAX_STEP: i64 = 1 << 20;

impl EndRule {
    /// The end of the return `p`, with `ground` the ground under each window cell: its
    /// cell's index, its height step and its kind; `None` outside the window.
    #[inline(always)]
    fn end_of(&self, p: &Point, ground: &[f32]) -> Option<(usize, i64, End)> {
        let (sx, sy, sz) = self.sensor;
        let (dx, dy) = (p[0] as f64 - sx, p[1] as f64 - sy);
        let r2 = dx * dx + dy * dy;
        let (x, y, z, truncated) = if r2 > self.max_range * self.max_range {
            let f = self.max_range / r2.sqrt();
            let z = sz + (p[2] as f64 - sz) * f;
            (sx + dx * f, sy + dy * f, z, true)
        } else {
            (p[0] as f64, p[1] as f64, p[2] as f64, false)
        };
        let (i, j) = self.window.local(cell_of(x, y, self.window.resolution))?;
        let index = j * self.window.width + i;
        let end = if truncated {
            End::Nothing
        } else {
            let above = p[2] - ground[index];
            if above < self.obstacle_min {
                End::Ground
            } else if above <= self.obstacle_max {
                End::Obstacle
            } else {
                End::Nothing
            }
        };
        let zq = ((z * self.inv_step).round() as i64).clamp(-MAX_STEP, MAX_STEP);
        Some((index, zq, end))
    }

    /// Calls `f(index, step, end)` with the end of each of `points` in the window, in order
    /// ([`Self::end_of`]); `ground` is the ground under each window cell.
    pub(super) fn for_each_end(
        &self,
        points: &[Point],
        ground: &[f32],
        mut f: impl FnMut(usize, i64, End),
    ) {
        assert_eq!(ground.len(), self.window.len(), "ground for every cell");
        let mut rest = points;
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && self.fits_lanes() {
            // SAFETY: the CPU has AVX2, checked just above.
            rest = unsafe { lanes::for_each_end(self, points, ground, &mut f) };
        }
        for p in rest {
            if let Some((index, zq, end)) = self.end_of(p, ground) {
                f(index, zq, end);
            }
        }
    }

    /// Whether every cell a return can end in, and the window's corner, are within 32-bit
    /// cell numbers, as the lanes count cells.
    fn fits_lanes(&self) -> bool {
        let res = self.window.resolution;
        let reach = (self.sensor.0.abs().max(self.sensor.1.abs()) + self.max_range) / res;
        let (w, h) = (self.window.width as i64, self.window.height as i64);
        let corner = self.window.origin.0.abs().max(self.window.origin.1.abs()) + w.max(h);
        reach < (1u64 << 30) as f64 && corner < 1 << 30 && w * h < 1 << 31
    }
}

/// A grid of `width × height` cells of `1 / inv` metres from cell `origin` (in cells of the
/// lattice through 0): the ground's.
#[derive(Debug, Clone, Copy)]
pub(super) struct Coarse {
    pub(super) inv: f64,
    pub(super) origin: (i64, i64),
    pub(super) width: usize,
    pub(super) height: usize,
}

impl Coarse {
    /// The index of the cell under `(x, y)`, if on the grid.
    #[inline(always)]
    fn index(&self, x: f64, y: f64) -> Option<usize> {
        // A point far off (its cell number saturates) is off the grid, not a wrapped index.
        let (i, j) = (
            ((x * self.inv).floor() as i64).saturating_sub(self.origin.0),
            ((y * self.inv).floor() as i64).saturating_sub(self.origin.1),
        );
        (i >= 0 && j >= 0 && (i as usize) < self.width && (j as usize) < self.height)
            .then(|| j as usize * self.width + i as usize)
    }

    /// Lowers each of `lowest` (one per cell) to the lowest of `points` on its cell.
    pub(super) fn lower(&self, points: &[Point], lowest: &mut [f32]) {
        assert_eq!(
            lowest.len(),
            self.width * self.height,
            "a height for every cell"
        );
        let mut rest = points;
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && self.fits_lanes() {
            // SAFETY: the CPU has AVX2, checked just above.
            rest = unsafe { lanes::lower(self, points, lowest) };
        }
        for p in rest {
            if let Some(k) = self.index(p[0] as f64, p[1] as f64) {
                lower(&mut lowest[k], p[2]);
            }
        }
    }

    /// Whether the grid's cells are within 32-bit cell numbers, as the lanes count cells
    /// (a point beyond them is off the grid either way).
    fn fits_lanes(&self) -> bool {
        let corner =
            self.origin.0.abs().max(self.origin.1.abs()) + self.width.max(self.height) as i64;
        corner < 1 << 30 && ((self.width * self.height) as u64) < 1 << 31
    }
}

/// `*lowest = z` if `z` is lower.
#[inline(always)]
fn lower(lowest: &mut f32, z: f32) {
    // Selected, not branched on: whether a return is the lowest yet is data.
    *lowest = if z < *lowest { z } else { *lowest };
}

#[cfg(target_arch = "x86_64")]
mod lanes {
    //! Four returns at a time with [`EndRule::end_of`]'s arithmetic lane by lane: the same
    //! operations in the same order (no fused multiply-add), so the same results.

    use std::arch::x86_64::*;

    use super::{Coarse, End, EndRule, MAX_STEP, lower as lower_one};
    use crate::pointcloud::Point;
    use crate::pointcloud::lanes::columns;

    /// [`Coarse::lower`] for the points in whole fours; returns the rest.
    #[target_feature(enable = "avx2")]
    pub(super) fn lower<'p>(grid: &Coarse, points: &'p [Point], lowest: &mut [f32]) -> &'p [Point] {
        let inv = _mm256_set1_pd(grid.inv);
        let origin = (
            _mm_set1_epi32(grid.origin.0 as i32),
            _mm_set1_epi32(grid.origin.1 as i32),
        );
        let (width, height) = (
            _mm_set1_epi32(grid.width as i32),
            _mm_set1_epi32(grid.height as i32),
        );
        let minus_one = _mm_set1_epi32(-1);
        let (fours, rest) = points.as_chunks::<4>();
        for four in fours {
            let [xs, ys, _, _] = columns(four);
            // Out of 32-bit range, a cell number converts to i32::MIN, which is off the grid.
            let cell = |v: __m128, o: __m128i| {
                _mm_sub_epi32(
                    _mm256_cvttpd_epi32(_mm256_floor_pd(_mm256_mul_pd(_mm256_cvtps_pd(v), inv))),
                    o,
                )
            };
            let (i, j) = (cell(xs, origin.0), cell(ys, origin.1));
            let inside = _mm_and_si128(
                _mm_and_si128(_mm_cmpgt_epi32(i, minus_one), _mm_cmpgt_epi32(width, i)),
                _mm_and_si128(_mm_cmpgt_epi32(j, minus_one), _mm_cmpgt_epi32(height, j)),
            );
            let inside_bits = _mm_movemask_ps(_mm_castsi128_ps(inside));
            let mut at = [0i32; 4];
            // SAFETY: 16 bytes, written unaligned.
            unsafe {
                _mm_storeu_si128(
                    at.as_mut_ptr().cast(),
                    _mm_add_epi32(_mm_mullo_epi32(j, width), i),
                )
            };
            for l in 0..4 {
                if inside_bits >> l & 1 == 1 {
                    lower_one(&mut lowest[at[l] as usize], four[l][2]);
                }
            }
        }
        rest
    }

    /// `floor(v / d)` as the division gives it, from a multiplication by `inv` = 1 / `d`
    /// where that is as good: product and quotient differ by at most 3 × 2^-53 of the
    /// quotient, under 2^-21 for the cell numbers here (below 2^30), so where the product is
    /// further than 2^-16 from a whole number both floor to the same one. Elsewhere (about
    /// one four in 4,000), the division.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn floor_div(v: __m256d, d: __m256d, inv: __m256d) -> __m256d {
        let q = _mm256_mul_pd(v, inv);
        let whole = _mm256_floor_pd(q);
        let fraction = _mm256_sub_pd(q, whole);
        let margin = _mm256_set1_pd(1.0 / 65536.0);
        let near = _mm256_or_pd(
            _mm256_cmp_pd::<_CMP_LT_OQ>(fraction, margin),
            _mm256_cmp_pd::<_CMP_GT_OQ>(fraction, _mm256_sub_pd(_mm256_set1_pd(1.0), margin)),
        );
        if _mm256_movemask_pd(near) == 0 {
            whole
        } else {
            _mm256_floor_pd(_mm256_div_pd(v, d))
        }
    }

    /// [`EndRule::for_each_end`] for the returns in whole fours; returns the rest.
    #[target_feature(enable = "avx2")]
    pub(super) fn for_each_end<'p>(
        rule: &EndRule,
        points: &'p [Point],
        ground: &[f32],
        f: &mut impl FnMut(usize, i64, End),
    ) -> &'p [Point] {
        let (sx, sy, sz) = rule.sensor;
        let (vsx, vsy, vsz) = (_mm256_set1_pd(sx), _mm256_set1_pd(sy), _mm256_set1_pd(sz));
        let max_range = _mm256_set1_pd(rule.max_range);
        let max_r2 = _mm256_set1_pd(rule.max_range * rule.max_range);
        let res = _mm256_set1_pd(rule.window.resolution);
        let inv_res = _mm256_set1_pd(1.0 / rule.window.resolution);
        let inv_step = _mm256_set1_pd(rule.inv_step);
        let origin = (
            _mm_set1_epi32(rule.window.origin.0 as i32),
            _mm_set1_epi32(rule.window.origin.1 as i32),
        );
        let (width, height) = (
            _mm_set1_epi32(rule.window.width as i32),
            _mm_set1_epi32(rule.window.height as i32),
        );
        let (obstacle_min, obstacle_max) = (
            _mm_set1_ps(rule.obstacle_min),
            _mm_set1_ps(rule.obstacle_max),
        );
        let (half, one) = (_mm256_set1_pd(0.5), _mm256_set1_pd(1.0));
        let (lowest, highest) = (
            _mm256_set1_pd(-MAX_STEP as f64),
            _mm256_set1_pd(MAX_STEP as f64),
        );
        let sign = _mm256_set1_pd(-0.0);
        let (fours, rest) = points.as_chunks::<4>();
        for four in fours {
            let [xs, ys, zs, _] = columns(four);
            let (x, y, z) = (
                _mm256_cvtps_pd(xs),
                _mm256_cvtps_pd(ys),
                _mm256_cvtps_pd(zs),
            );
            let (dx, dy) = (_mm256_sub_pd(x, vsx), _mm256_sub_pd(y, vsy));
            let r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
            let truncated = _mm256_cmp_pd::<_CMP_GT_OQ>(r2, max_r2);
            let cut_bits = _mm256_movemask_pd(truncated);
            // Most returns are in range: the square root and division only where one is not.
            let (x, y, z) = if cut_bits == 0 {
                (x, y, z)
            } else {
                let cut = _mm256_div_pd(max_range, _mm256_sqrt_pd(r2));
                let z_cut = _mm256_add_pd(vsz, _mm256_mul_pd(_mm256_sub_pd(z, vsz), cut));
                (
                    _mm256_blendv_pd(x, _mm256_add_pd(vsx, _mm256_mul_pd(dx, cut)), truncated),
                    _mm256_blendv_pd(y, _mm256_add_pd(vsy, _mm256_mul_pd(dy, cut)), truncated),
                    _mm256_blendv_pd(z, z_cut, truncated),
                )
            };
            let i = _mm_sub_epi32(_mm256_cvttpd_epi32(floor_div(x, res, inv_res)), origin.0);
            let j = _mm_sub_epi32(_mm256_cvttpd_epi32(floor_div(y, res, inv_res)), origin.1);
            let minus_one = _mm_set1_epi32(-1);
            let inside = _mm_and_si128(
                _mm_and_si128(_mm_cmpgt_epi32(i, minus_one), _mm_cmpgt_epi32(width, i)),
                _mm_and_si128(_mm_cmpgt_epi32(j, minus_one), _mm_cmpgt_epi32(height, j)),
            );
            let inside_bits = _mm_movemask_ps(_mm_castsi128_ps(inside));
            if inside_bits == 0 {
                continue;
            }
            let index = _mm_add_epi32(_mm_mullo_epi32(j, width), i);
            // SAFETY: only the lanes inside the window are read, and their index is below
            // width × height, the length of `ground` (asserted by the caller).
            let under = unsafe {
                _mm_mask_i32gather_ps::<4>(
                    _mm_setzero_ps(),
                    ground.as_ptr(),
                    index,
                    _mm_castsi128_ps(inside),
                )
            };
            let above = _mm_sub_ps(zs, under);
            let low = _mm_movemask_ps(_mm_cmplt_ps(above, obstacle_min));
            let mid = _mm_movemask_ps(_mm_cmple_ps(above, obstacle_max));
            // Rounded half away from zero, as `f64::round`: the integer part, and one more
            // away from zero where the fraction is a half or more.
            let r = _mm256_mul_pd(z, inv_step);
            let whole = _mm256_round_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(r);
            let fraction = _mm256_andnot_pd(sign, _mm256_sub_pd(r, whole));
            let away = _mm256_cmp_pd::<_CMP_GE_OQ>(fraction, half);
            let step = _mm256_and_pd(away, _mm256_or_pd(one, _mm256_and_pd(sign, r)));
            let rounded = _mm256_add_pd(whole, step);
            let zq = _mm256_cvttpd_epi32(_mm256_min_pd(_mm256_max_pd(rounded, lowest), highest));
            let (mut at, mut steps) = ([0i32; 4], [0i32; 4]);
            // SAFETY: each array is 16 bytes, written unaligned.
            unsafe {
                _mm_storeu_si128(at.as_mut_ptr().cast(), index);
                _mm_storeu_si128(steps.as_mut_ptr().cast(), zq);
            }
            for l in 0..4 {
                if inside_bits >> l & 1 == 1 {
                    let end = if cut_bits >> l & 1 == 1 {
                        End::Nothing
                    } else if low >> l & 1 == 1 {
                        End::Ground
                    } else if mid >> l & 1 == 1 {
                        End::Obstacle
                    } else {
                        End::Nothing
                    };
                    f(at[l] as usize, steps[l] as i64, end);
                }
            }
        }
        rest
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Returns near and far, on cell and height-step boundaries and between them, in and out
    /// of the window: the same ends four at a time (where the CPU can) as one by one.
    #[test]
    fn ends_four_at_a_time_are_the_ends_one_by_one() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let window = GridWindow::spanning((-200, -150), (199, 249), 0.2);
        let rule = EndRule {
            sensor: (0.3, 10.1, 1.73),
            max_range: 40.0,
            window,
            inv_step: 4.0,
            obstacle_min: 0.3,
            obstacle_max: 2.0,
        };
        let ground: Vec<f32> = (0..window.len())
            .map(|_| rng.random_range(-0.3f32..0.3))
            .collect();
        let mut points: Vec<Point> = (0..4003)
            .map(|k| {
                let spread = if k % 3 == 0 { 80.0 } else { 30.0 };
                let mut c = |s: f32| rng.random_range(-s..s);
                [c(spread), 10.0 + c(spread), c(4.0), 0.5]
            })
            .collect();
        // Exactly on cell boundaries and half height steps (the rounding's ties), either sign.
        for k in 0..400 {
            let (a, b) = ((k as f32 - 200.0) * 0.2, (k % 7) as f32 * 0.125 - 0.5);
            points.push([a, 10.0 + a * 0.5, b, 1.0]);
            points.push([-a, 10.0 - a, -b, 1.0]);
        }
        let one_by_one: Vec<_> = points
            .iter()
            .filter_map(|p| rule.end_of(p, &ground))
            .collect();
        let mut together = Vec::new();
        rule.for_each_end(&points, &ground, |index, zq, end| {
            together.push((index, zq, end))
        });
        assert_eq!(together, one_by_one);
        let kinds = |e: End| one_by_one.iter().filter(|t| t.2 == e).count();
        assert!(
            kinds(End::Ground) > 100 && kinds(End::Obstacle) > 100 && kinds(End::Nothing) > 100,
            "every kind of end: {} {} {}",
            kinds(End::Ground),
            kinds(End::Obstacle),
            kinds(End::Nothing)
        );
        assert!(one_by_one.len() < points.len(), "some outside the window");
    }

    /// A point so far off that its cell number saturates is off the grid (it once overflowed
    /// the subtraction of the grid's origin).
    #[test]
    fn a_point_beyond_every_cell_number_is_off_the_grid() {
        let grid = Coarse {
            inv: 5.0,
            origin: (-41, -31),
            width: 83,
            height: 63,
        };
        for (x, y) in [(1e30, 0.0), (0.0, 1e30), (-1e30, 0.0), (f64::MAX, f64::MIN)] {
            assert_eq!(grid.index(x, y), None, "{x} {y}");
        }
        let mut lowest = vec![f32::INFINITY; 83 * 63];
        grid.lower(
            &[[3.0e38, 1.0, 0.0, 0.0], [1.0, 1.0, -1.0, 0.0]],
            &mut lowest,
        );
        assert_eq!(lowest.iter().filter(|h| h.is_finite()).count(), 1);
    }

    /// The lowest return per ground cell, four at a time and one by one, with points off the
    /// grid, far beyond 32-bit cell numbers, and on cell boundaries.
    #[test]
    fn lowest_four_at_a_time_is_the_lowest_one_by_one() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let grid = Coarse {
            inv: 1.0,
            origin: (-41, -31),
            width: 83,
            height: 63,
        };
        let mut points: Vec<Point> = (0..5001)
            .map(|_| {
                let mut c = |s: f32| rng.random_range(-s..s);
                [c(50.0), c(40.0), c(3.0), 0.0]
            })
            .collect();
        points.extend((0..300).map(|k| {
            [
                k as f32 - 150.0,
                (k % 80) as f32 - 40.0,
                -1.0 - k as f32 * 0.01,
                0.0,
            ]
        }));
        points.extend([
            [3e12, 0.5, -50.0, 0.0],
            [-3e12, 0.5, -50.0, 0.0],
            [0.5, 5e9, -50.0, 0.0],
            [0.5, 0.5, -0.0, 0.0],
        ]);
        let mut one_by_one = vec![f32::INFINITY; grid.width * grid.height];
        for p in &points {
            if let Some(k) = grid.index(p[0] as f64, p[1] as f64) {
                lower(&mut one_by_one[k], p[2]);
            }
        }
        let mut together = vec![f32::INFINITY; grid.width * grid.height];
        grid.lower(&points, &mut together);
        let bits = |v: &[f32]| v.iter().map(|z| z.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&together), bits(&one_by_one));
        assert!(
            one_by_one.iter().all(|&z| z > -50.0),
            "the far points are off the grid"
        );
        assert!(one_by_one.iter().filter(|z| z.is_finite()).count() > 2000);
    }
}
