//! The grid walk of ray casting (Amanatides & Woo): the cells a ray crosses, each judged at
//! the middle of its crossing. One walk's steps wait on each other (which axis steps next
//! depends on the step before, and is a coin toss on a diagonal ray), so on x86-64 with AVX2
//! four walks go in step in the lanes of vector registers; elsewhere, one at a time. Both
//! make the same arithmetic on each walk, so they mark the same cells.

use super::GridWindow;
use super::evidence::MISS;

/// Rays from the sensor `(su, sv)` at height `z0` to the end cell centre `(eu, ev)` at heights
/// `z0 + dz_lo ..= z0 + dz_hi`, in window cell units.
#[derive(Debug, Clone, Copy)]
pub(super) struct Segment {
    pub(super) su: f64,
    pub(super) sv: f64,
    pub(super) eu: f64,
    pub(super) ev: f64,
    pub(super) z0: f32,
    pub(super) dz_lo: f32,
    pub(super) dz_hi: f32,
}

impl Segment {
    /// From the sensor at `(su, sv, z0)` to end heights `z_lo..=z_hi` over `(eu, ev)`.
    pub(super) fn new(
        sensor: (f64, f64, f32),
        (eu, ev): (f64, f64),
        z_lo: f32,
        z_hi: f32,
    ) -> Segment {
        let (su, sv, z0) = sensor;
        Segment {
            su,
            sv,
            eu,
            ev,
            z0,
            dz_lo: z_lo - z0,
            dz_hi: z_hi - z0,
        }
    }
}

/// A walk in progress: where it is, and the parameters at which it next crosses a column and a
/// row boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Walk {
    t_enter: f64,
    t_i: f64,
    t_j: f64,
    dt_i: f64,
    dt_j: f64,
    t1: f64,
    /// The current cell's index.
    k: i64,
    step_i: i64,
    step_j: i64,
    /// Column and row boundaries left to cross before the end cell.
    ni: i64,
    nj: i64,
    z0: f32,
    dz_lo: f32,
    dz_hi: f32,
}

impl Walk {
    /// The walk of `ray` from parameter `t0` to `t1` (excluding its end cell), unless its
    /// start or end cell is outside `window`. It makes exactly the steps from the start cell
    /// to the end cell, so it stays inside the rectangle the two span.
    pub(super) fn start(ray: &Segment, t0: f64, t1: f64, window: &GridWindow) -> Option<Walk> {
        let (du, dv) = (ray.eu - ray.su, ray.ev - ray.sv);
        let (i, j) = (
            (ray.su + t0 * du).floor() as i64,
            (ray.sv + t0 * dv).floor() as i64,
        );
        let (ie, je) = (ray.eu.floor() as i64, ray.ev.floor() as i64);
        let (w, h) = (window.width as i64, window.height as i64);
        let inside = |i: i64, j: i64| i >= 0 && j >= 0 && i < w && j < h;
        if !inside(i, j) || !inside(ie, je) {
            return None;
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
        let (ni, t_i, dt_i, step_i) = axis(i, ie, ray.su, du, 1);
        let (nj, t_j, dt_j, step_j) = axis(j, je, ray.sv, dv, w);
        // Where the ray enters the first cell, which may be before `t0`: each cell is judged at
        // the middle of its whole crossing, wherever the walk starts.
        let behind = |c: i64, o: f64, d: f64| {
            if d > 0.0 {
                (c as f64 - o) / d
            } else if d < 0.0 {
                ((c + 1) as f64 - o) / d
            } else {
                f64::NEG_INFINITY
            }
        };
        Some(Walk {
            t_enter: behind(i, ray.su, du).max(behind(j, ray.sv, dv)).max(0.0),
            t_i,
            t_j,
            dt_i,
            dt_j,
            t1,
            k: j * w + i,
            step_i,
            step_j,
            ni,
            nj,
            z0: ray.z0,
            dz_lo: ray.dz_lo,
            dz_hi: ray.dz_hi,
        })
    }

    /// Whether a cell is left before the end cell and `t1`.
    #[inline(always)]
    fn going(&self) -> bool {
        self.ni + self.nj > 0 && self.t_enter < self.t1
    }

    /// Marks [`MISS`] in the current cell if, at the middle of its crossing, the height of one
    /// of the rays above its ground is within `band`, and moves on to the next cell.
    #[inline(always)]
    fn step(&mut self, band: &(f32, f32), ground: &[f32], marks: &mut [u8]) {
        let exit = self.t_i.min(self.t_j);
        let t_mid = 0.5 * (self.t_enter + exit.min(1.0));
        let k = self.k as usize;
        let z = self.z0 - ground[k];
        let (low, high) = (z + t_mid as f32 * self.dz_lo, z + t_mid as f32 * self.dz_hi);
        marks[k] |= (high >= band.0 && low <= band.1) as u8 * MISS;
        // Which axis steps is a coin toss for a diagonal ray; the compiler branches on it
        // here, and the lanes select.
        let along_i = self.t_i < self.t_j;
        self.t_enter = exit;
        self.k += if along_i { self.step_i } else { self.step_j };
        self.ni -= along_i as i64;
        self.nj -= !along_i as i64;
        self.t_i = if !along_i {
            self.t_i
        } else if self.ni == 0 {
            f64::INFINITY
        } else {
            self.t_i + self.dt_i
        };
        self.t_j = if along_i {
            self.t_j
        } else if self.nj == 0 {
            f64::INFINITY
        } else {
            self.t_j + self.dt_j
        };
    }

    /// Walks to the end.
    pub(super) fn finish(mut self, band: &(f32, f32), ground: &[f32], marks: &mut [u8]) {
        while self.going() {
            self.step(band, ground, marks);
        }
    }
}

/// Marks [`MISS`] in each cell that `walks` cross where a ray is in `band` above the cell's
/// `ground`.
pub(super) fn clear_all(
    walks: impl Iterator<Item = Walk>,
    band: &(f32, f32),
    ground: &[f32],
    marks: &mut [u8],
) {
    let mut walks = walks.filter(Walk::going);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { lanes::clear_all(&mut walks, band, ground, marks) };
        return;
    }
    for walk in walks {
        walk.finish(band, ground, marks);
    }
}

#[cfg(target_arch = "x86_64")]
mod lanes {
    //! Four walks at a time, one in each lane of AVX2 registers, with [`Walk::step`]'s
    //! arithmetic lane by lane: the same operations in the same order (no fused
    //! multiply-add), so the same results.

    use std::arch::x86_64::*;

    use super::{MISS, Walk};

    const LANES: usize = 4;

    /// The lanes' walks, field by field, where the registers are saved to start new walks.
    #[repr(C, align(32))]
    #[derive(Default)]
    struct Saved {
        t_enter: [f64; LANES],
        t_i: [f64; LANES],
        t_j: [f64; LANES],
        dt_i: [f64; LANES],
        dt_j: [f64; LANES],
        t1: [f64; LANES],
        k: [i64; LANES],
        step_i: [i64; LANES],
        step_j: [i64; LANES],
        ni: [i64; LANES],
        nj: [i64; LANES],
        z0: [f32; LANES],
        dz_lo: [f32; LANES],
        dz_hi: [f32; LANES],
    }

    impl Saved {
        fn set(&mut self, l: usize, w: &Walk) {
            self.t_enter[l] = w.t_enter;
            self.t_i[l] = w.t_i;
            self.t_j[l] = w.t_j;
            self.dt_i[l] = w.dt_i;
            self.dt_j[l] = w.dt_j;
            self.t1[l] = w.t1;
            self.k[l] = w.k;
            self.step_i[l] = w.step_i;
            self.step_j[l] = w.step_j;
            self.ni[l] = w.ni;
            self.nj[l] = w.nj;
            self.z0[l] = w.z0;
            self.dz_lo[l] = w.dz_lo;
            self.dz_hi[l] = w.dz_hi;
        }

        fn get(&self, l: usize) -> Walk {
            Walk {
                t_enter: self.t_enter[l],
                t_i: self.t_i[l],
                t_j: self.t_j[l],
                dt_i: self.dt_i[l],
                dt_j: self.dt_j[l],
                t1: self.t1[l],
                k: self.k[l],
                step_i: self.step_i[l],
                step_j: self.step_j[l],
                ni: self.ni[l],
                nj: self.nj[l],
                z0: self.z0[l],
                dz_lo: self.dz_lo[l],
                dz_hi: self.dz_hi[l],
            }
        }
    }

    /// [`super::clear_all`] for walks that are all going.
    #[target_feature(enable = "avx2")]
    pub(super) fn clear_all(
        walks: &mut impl Iterator<Item = Walk>,
        band: &(f32, f32),
        ground: &[f32],
        marks: &mut [u8],
    ) {
        // Every lane idle at first: a default walk has no cell left.
        let mut saved = Saved::default();
        let mut going = 0;
        let (half, one, inf) = (
            _mm256_set1_pd(0.5),
            _mm256_set1_pd(1.0),
            _mm256_set1_pd(f64::INFINITY),
        );
        let zero = _mm256_setzero_si256();
        let (low_band, high_band) = (_mm_set1_ps(band.0), _mm_set1_ps(band.1));
        loop {
            // The lanes whose walk has ended take the next walks.
            for l in 0..LANES {
                if going >> l & 1 == 0 {
                    match walks.next() {
                        Some(walk) => saved.set(l, &walk),
                        None => {
                            // No more walks: the lanes still going finish one by one (the
                            // others have nothing left to do).
                            for m in 0..LANES {
                                saved.get(m).finish(band, ground, marks);
                            }
                            return;
                        }
                    }
                }
            }
            // SAFETY (the loads and stores below): `Saved` is 32-byte aligned and each of its
            // fields is 32 (f64, i64) or 16 (f32) bytes at an offset that keeps that alignment.
            let (mut t_enter, mut t_i, mut t_j, dt_i, dt_j, t1) = unsafe {
                (
                    _mm256_load_pd(saved.t_enter.as_ptr()),
                    _mm256_load_pd(saved.t_i.as_ptr()),
                    _mm256_load_pd(saved.t_j.as_ptr()),
                    _mm256_load_pd(saved.dt_i.as_ptr()),
                    _mm256_load_pd(saved.dt_j.as_ptr()),
                    _mm256_load_pd(saved.t1.as_ptr()),
                )
            };
            let (mut k, step_i, step_j, mut ni, mut nj) = unsafe {
                (
                    _mm256_load_si256(saved.k.as_ptr().cast()),
                    _mm256_load_si256(saved.step_i.as_ptr().cast()),
                    _mm256_load_si256(saved.step_j.as_ptr().cast()),
                    _mm256_load_si256(saved.ni.as_ptr().cast()),
                    _mm256_load_si256(saved.nj.as_ptr().cast()),
                )
            };
            let (z0, dz_lo, dz_hi) = unsafe {
                (
                    _mm_load_ps(saved.z0.as_ptr()),
                    _mm_load_ps(saved.dz_lo.as_ptr()),
                    _mm_load_ps(saved.dz_hi.as_ptr()),
                )
            };
            going = loop {
                let exit = _mm256_min_pd(t_i, t_j);
                let t_mid = _mm256_mul_pd(half, _mm256_add_pd(t_enter, _mm256_min_pd(exit, one)));
                let t_mid = _mm256_cvtpd_ps(t_mid);
                let mut at = [0i64; LANES];
                // SAFETY: `at` is 32 bytes, written unaligned.
                unsafe { _mm256_storeu_si256(at.as_mut_ptr().cast(), k) };
                let [a, b, c, d] = at.map(|k| k as usize);
                let z = _mm_sub_ps(z0, _mm_setr_ps(ground[a], ground[b], ground[c], ground[d]));
                let low = _mm_add_ps(z, _mm_mul_ps(t_mid, dz_lo));
                let high = _mm_add_ps(z, _mm_mul_ps(t_mid, dz_hi));
                let inside = _mm_and_ps(_mm_cmpge_ps(high, low_band), _mm_cmple_ps(low, high_band));
                let bits = _mm_movemask_ps(inside) as u8;
                marks[a] |= (bits & 1) * MISS;
                marks[b] |= (bits >> 1 & 1) * MISS;
                marks[c] |= (bits >> 2 & 1) * MISS;
                marks[d] |= (bits >> 3 & 1) * MISS;
                let along_i = _mm256_cmp_pd::<_CMP_LT_OQ>(t_i, t_j);
                let along = _mm256_castpd_si256(along_i);
                t_enter = exit;
                k = _mm256_add_epi64(k, _mm256_blendv_epi8(step_j, step_i, along));
                // The mask is -1 in the lanes that step along i, 0 in the others.
                ni = _mm256_add_epi64(ni, along);
                nj = _mm256_sub_epi64(nj, _mm256_add_epi64(along, _mm256_set1_epi64x(1)));
                let i_done = _mm256_castsi256_pd(_mm256_cmpeq_epi64(ni, zero));
                let j_done = _mm256_castsi256_pd(_mm256_cmpeq_epi64(nj, zero));
                let next_i = _mm256_blendv_pd(_mm256_add_pd(t_i, dt_i), inf, i_done);
                let next_j = _mm256_blendv_pd(_mm256_add_pd(t_j, dt_j), inf, j_done);
                t_i = _mm256_blendv_pd(t_i, next_i, along_i);
                t_j = _mm256_blendv_pd(next_j, t_j, along_i);
                let left = _mm256_cmpgt_epi64(_mm256_add_epi64(ni, nj), zero);
                let before = _mm256_cmp_pd::<_CMP_LT_OQ>(t_enter, t1);
                let going = _mm256_movemask_pd(_mm256_and_pd(_mm256_castsi256_pd(left), before));
                if going != 0b1111 {
                    break going;
                }
            };
            unsafe {
                _mm256_store_pd(saved.t_enter.as_mut_ptr(), t_enter);
                _mm256_store_pd(saved.t_i.as_mut_ptr(), t_i);
                _mm256_store_pd(saved.t_j.as_mut_ptr(), t_j);
                _mm256_store_si256(saved.k.as_mut_ptr().cast(), k);
                _mm256_store_si256(saved.ni.as_mut_ptr().cast(), ni);
                _mm256_store_si256(saved.nj.as_mut_ptr().cast(), nj);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random walks over uneven ground, all at once (four at a time where the CPU can) and one
    /// by one with [`Walk::step`]: the same marks.
    #[test]
    fn walks_in_step_mark_what_walks_one_by_one_mark() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let window = GridWindow::spanning((0, 0), (99, 79), 0.2);
        let ground: Vec<f32> = (0..window.len())
            .map(|_| rng.random_range(-0.5f32..0.5))
            .collect();
        let band = (0.3, 1.0);
        for count in [0, 1, 3, 4, 5, 9, 200] {
            let walks: Vec<Walk> = (0..count)
                .filter_map(|_| {
                    let ray = Segment::new(
                        (50.3, 40.7, 1.7),
                        (
                            rng.random_range(0..100) as f64 + 0.5,
                            rng.random_range(0..80) as f64 + 0.5,
                        ),
                        rng.random_range(-1.0f32..0.0),
                        rng.random_range(0.0f32..1.5),
                    );
                    let t0 = rng.random_range(0.0..0.5);
                    Walk::start(&ray, t0, rng.random_range(t0..1.2), &window)
                })
                .collect();
            let mut one_by_one = vec![0u8; window.len()];
            for walk in &walks {
                walk.finish(&band, &ground, &mut one_by_one);
            }
            let mut together = vec![0u8; window.len()];
            clear_all(walks.iter().copied(), &band, &ground, &mut together);
            assert_eq!(together, one_by_one, "{count} walks");
            if count == 200 {
                let marked = one_by_one.iter().filter(|&&m| m == MISS).count();
                assert!(marked > 500, "{marked} cells marked");
            }
        }
    }
}
