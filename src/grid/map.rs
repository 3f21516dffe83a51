//! The cumulative map: log-odds in sparse square tiles that appear as the explored area grows,
//! so memory is O(area), not O(scans) — and small per area: log-odds are fixed-point `i16`
//! (1/1024 steps), and tiles no scan has touched for a while (left behind on a drive) are kept
//! zstd-compressed until a scan comes back to them.

use rustc_hash::FxHashMap;

use super::evidence::{HIT, MISS, ScanEvidence};
use super::{Cell, GridWindow, UNKNOWN};
use crate::grid::logodds::LogOdds;

/// Cells along a tile's side.
pub const TILE: i64 = 64;
const CELLS: usize = (TILE * TILE) as usize;
/// Fixed-point scale of the stored log-odds.
const SCALE: f32 = 1024.0;
/// The stored value of a cell never updated.
const NEVER: i16 = i16::MIN;
/// A tile untouched for this many updates is compressed.
const COOL_AFTER: u32 = 30;
/// How often (in updates) tiles are checked for cooling.
const COOL_EVERY: u32 = 10;

#[derive(Debug, Clone)]
enum Cells {
    /// In use: one value per cell, row-major.
    Hot(Box<[i16]>),
    /// Left behind: the values, little-endian, zstd-compressed.
    Cold(Box<[u8]>),
}

#[derive(Debug, Clone)]
struct Tile {
    cells: Cells,
    /// The update that last touched it.
    touched: u32,
}

fn compress(values: &[i16]) -> Box<[u8]> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    zstd::bulk::compress(&bytes, 1)
        .expect("compressing memory cannot fail")
        .into_boxed_slice()
}

fn decompress(bytes: &[u8]) -> Box<[i16]> {
    let raw = zstd::bulk::decompress(bytes, 2 * CELLS).expect("the map compressed this tile");
    raw.chunks_exact(2)
        .map(|b| i16::from_le_bytes([b[0], b[1]]))
        .collect()
}

impl Tile {
    /// The values, decompressed if need be.
    fn values(&self) -> std::borrow::Cow<'_, [i16]> {
        match &self.cells {
            Cells::Hot(v) => std::borrow::Cow::Borrowed(v),
            Cells::Cold(bytes) => std::borrow::Cow::Owned(decompress(bytes).into_vec()),
        }
    }

    /// The values, for updating: warmed up if cold.
    fn hot(&mut self) -> &mut [i16] {
        if let Cells::Cold(bytes) = &self.cells {
            self.cells = Cells::Hot(decompress(bytes));
        }
        match &mut self.cells {
            Cells::Hot(v) => v,
            Cells::Cold(_) => unreachable!("warmed up above"),
        }
    }
}

/// Fixed-point log-odds per cell, in tiles.
#[derive(Debug, Clone)]
pub struct TiledMap {
    resolution: f64,
    tiles: FxHashMap<Cell, Tile>,
    bounds: Option<(Cell, Cell)>,
    updates: u32,
    /// The sensor model in fixed point: hit and miss increments, clamps.
    hit: i32,
    miss: i32,
    min: i32,
    max: i32,
}

impl TiledMap {
    /// An empty map.
    pub fn new(resolution: f64, logodds: LogOdds) -> Self {
        let q = |l: f32| (l * SCALE).round() as i32;
        TiledMap {
            resolution,
            tiles: FxHashMap::default(),
            bounds: None,
            updates: 0,
            hit: q(logodds.hit),
            miss: q(logodds.miss),
            min: q(logodds.min),
            max: q(logodds.max),
        }
    }

    /// Adds one scan's evidence: each marked cell updated once. One tile at a time, so each
    /// tile is looked up (and warmed up, if cold) once.
    pub fn update(&mut self, evidence: &ScanEvidence) {
        self.updates += 1;
        let now = self.updates;
        let w = &evidence.window;
        let (hit, miss, min, max) = (self.hit, self.miss, self.min, self.max);
        let (i0, j0) = w.origin;
        let (i1, j1) = (i0 + w.width as i64 - 1, j0 + w.height as i64 - 1);
        let marked = |m: u8| m == HIT || m == MISS;
        for tj in j0.div_euclid(TILE)..=j1.div_euclid(TILE) {
            let (cj0, cj1) = ((tj * TILE).max(j0), (tj * TILE + TILE - 1).min(j1));
            for ti in i0.div_euclid(TILE)..=i1.div_euclid(TILE) {
                let (ci0, ci1) = ((ti * TILE).max(i0), (ti * TILE + TILE - 1).min(i1));
                // The tile's part of row `j` of the evidence.
                let run = (ci1 - ci0 + 1) as usize;
                let row = |j: i64| {
                    let from = (j - j0) as usize * w.width + (ci0 - i0) as usize;
                    &evidence.marks[from..from + run]
                };
                if !(cj0..=cj1).any(|j| row(j).iter().any(|&m| marked(m))) {
                    continue;
                }
                let tile = self.tiles.entry((ti, tj)).or_insert_with(|| Tile {
                    cells: Cells::Hot(vec![NEVER; CELLS].into_boxed_slice()),
                    touched: now,
                });
                tile.touched = now;
                let values = tile.hot();
                let (mut lo, mut hi) = ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN));
                for j in cj0..=cj1 {
                    let marks = row(j);
                    let Some(first) = marks.iter().position(|&m| marked(m)) else {
                        continue;
                    };
                    let last = marks.iter().rposition(|&m| marked(m)).unwrap_or(first);
                    let to = ((j - tj * TILE) * TILE + (ci0 - ti * TILE)) as usize;
                    // Without a branch on each cell's mark, which is data.
                    for (v, &m) in values[to..to + run].iter_mut().zip(marks) {
                        let step = if m == HIT { hit } else { miss };
                        let prior = if *v == NEVER { 0 } else { *v as i32 };
                        let next = (prior + step).clamp(min, max) as i16;
                        *v = if marked(m) { next } else { *v };
                    }
                    let (first, last) = (ci0 + first as i64, ci0 + last as i64);
                    lo = (lo.0.min(first), lo.1.min(j));
                    hi = (hi.0.max(last), hi.1.max(j));
                }
                self.bounds = Some(match self.bounds {
                    None => (lo, hi),
                    Some((a, b)) => (
                        (a.0.min(lo.0), a.1.min(lo.1)),
                        (b.0.max(hi.0), b.1.max(hi.1)),
                    ),
                });
            }
        }
        if now.is_multiple_of(COOL_EVERY) {
            self.cool(now);
        }
    }

    /// Compresses the tiles no update has touched in the last [`COOL_AFTER`].
    fn cool(&mut self, now: u32) {
        for tile in self.tiles.values_mut() {
            if let Cells::Hot(values) = &tile.cells
                && tile.touched + COOL_AFTER <= now
            {
                tile.cells = Cells::Cold(compress(values));
            }
        }
    }

    /// Tiles held compressed, and all tiles.
    pub fn tile_counts(&self) -> (usize, usize) {
        let cold = self
            .tiles
            .values()
            .filter(|t| matches!(t.cells, Cells::Cold(_)))
            .count();
        (cold, self.tiles.len())
    }

    /// The known cells' bounding window, or `None` before any update.
    pub fn window(&self) -> Option<GridWindow> {
        let (lo, hi) = self.bounds?;
        Some(GridWindow::spanning(lo, hi, self.resolution))
    }

    /// The cells of `window` in row-major order, handed to `out` a band of rows (a tile's
    /// height) at a time: a map far larger than a chunk is never held whole.
    pub fn cells(&self, window: &GridWindow, out: &mut super::Bands<'_>) -> std::io::Result<()> {
        // A cell's value depends on its stored value only, clamped to `min..=max`.
        let table: Vec<i8> = (self.min..=self.max)
            .map(|v| LogOdds::to_cell(v as f32 / SCALE))
            .collect();
        let (i0, j0) = window.origin;
        let (i1, j1) = (i0 + window.width as i64 - 1, j0 + window.height as i64 - 1);
        let mut band = Vec::with_capacity(window.width * TILE as usize);
        for tj in j0.div_euclid(TILE)..=j1.div_euclid(TILE) {
            let (bj0, bj1) = ((tj * TILE).max(j0), (tj * TILE + TILE - 1).min(j1));
            band.clear();
            band.resize((bj1 - bj0 + 1) as usize * window.width, UNKNOWN);
            for ti in i0.div_euclid(TILE)..=i1.div_euclid(TILE) {
                let Some(tile) = self.tiles.get(&(ti, tj)) else {
                    continue;
                };
                let values = tile.values();
                let (bi0, bi1) = ((ti * TILE).max(i0), (ti * TILE + TILE - 1).min(i1));
                for j in bj0..=bj1 {
                    let from = ((j - tj * TILE) * TILE + (bi0 - ti * TILE)) as usize;
                    let to = (j - bj0) as usize * window.width + (bi0 - i0) as usize;
                    let run = (bi1 - bi0 + 1) as usize;
                    for (cell, &v) in band[to..to + run].iter_mut().zip(&values[from..from + run]) {
                        if v != NEVER {
                            *cell = table[(v as i32 - self.min) as usize];
                        }
                    }
                }
            }
            out(&band)?;
        }
        Ok(())
    }

    /// The known cells' bounding window and its cells, or `None` before any update.
    #[cfg(test)]
    fn grid(&self) -> Option<(GridWindow, Vec<i8>)> {
        let window = self.window()?;
        let cells = super::gathered(window.len(), |out| self.cells(&window, out));
        Some((window, cells))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::logodds::LogOddsParams;

    #[test]
    fn evidence_across_tiles_accumulates_and_the_map_spans_what_is_known() {
        let lo = LogOdds::from(LogOddsParams::default());
        let mut map = TiledMap::new(0.2, lo);
        let window = GridWindow::spanning((-2, -2), (1, 1), 0.2);
        let mut marks = vec![0u8; 16];
        marks[window.index((-1, -1)).unwrap()] = HIT;
        marks[window.index((0, 0)).unwrap()] = MISS;
        let evidence = ScanEvidence { window, marks };
        map.update(&evidence);
        map.update(&evidence);
        let (grid, cells) = map.grid().unwrap();
        assert_eq!((grid.origin, grid.width, grid.height), ((-1, -1), 2, 2));
        assert_eq!(
            cells[grid.index((-1, -1)).unwrap()],
            LogOdds::to_cell(lo.accumulate(0.0, 2, 0))
        );
        assert_eq!(
            cells[grid.index((0, 0)).unwrap()],
            LogOdds::to_cell(lo.accumulate(0.0, 0, 2))
        );
        assert_eq!(cells[grid.index((0, -1)).unwrap()], UNKNOWN);
        assert_eq!(
            map.tiles.len(),
            2,
            "cells (-1, -1) and (0, 0) lie in two tiles"
        );
    }

    #[test]
    fn tiles_left_behind_are_compressed_and_come_back_unchanged() {
        let lo = LogOdds::from(LogOddsParams::default());
        let mut map = TiledMap::new(0.2, lo);
        let behind = GridWindow::spanning((0, 0), (127, 127), 0.2);
        let marks: Vec<u8> = (0..behind.len()).map(|k| [0, MISS, HIT][k % 3]).collect();
        map.update(&ScanEvidence {
            window: behind,
            marks: marks.clone(),
        });
        let before = map.grid().unwrap();
        // Drive on: updates far away, until the first tiles cool.
        let ahead = GridWindow::spanning((1000, 0), (1010, 10), 0.2);
        for _ in 0..COOL_AFTER + COOL_EVERY {
            map.update(&ScanEvidence {
                window: ahead,
                marks: vec![MISS; ahead.len()],
            });
        }
        let (cold, all) = map.tile_counts();
        assert_eq!((cold, all), (4, 5), "the four tiles behind are cold");
        let after = map.grid().unwrap();
        for k in 0..behind.len() {
            let cell = behind.cell(k);
            assert_eq!(
                before.1[before.0.index(cell).unwrap()],
                after.1[after.0.index(cell).unwrap()]
            );
        }
        // A scan coming back warms a tile up and updates it.
        map.update(&ScanEvidence {
            window: behind,
            marks,
        });
        assert_eq!(map.tile_counts(), (0, 5));
        let (grid, cells) = map.grid().unwrap();
        assert_eq!(
            cells[grid.index((1, 0)).unwrap()],
            LogOdds::to_cell(lo.accumulate(0.0, 0, 2)),
            "two misses"
        );
    }
}
