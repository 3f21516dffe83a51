//! The cumulative map: log-odds in sparse square tiles that appear as the explored area grows,
//! so memory is O(area), not O(scans).

use rustc_hash::FxHashMap;

use super::raycast::{HIT, MISS, ScanEvidence};
use super::{Cell, GridWindow, UNKNOWN};
use crate::grid::logodds::LogOdds;

/// Cells along a tile's side.
pub const TILE: i64 = 64;

/// Log-odds per cell; NaN is unknown.
#[derive(Debug, Clone)]
pub struct TiledMap {
    resolution: f64,
    logodds: LogOdds,
    tiles: FxHashMap<Cell, Box<[f32]>>,
    bounds: Option<(Cell, Cell)>,
}

impl TiledMap {
    /// An empty map.
    pub fn new(resolution: f64, logodds: LogOdds) -> Self {
        TiledMap {
            resolution,
            logodds,
            tiles: FxHashMap::default(),
            bounds: None,
        }
    }

    /// Adds one scan's evidence: each marked cell updated once.
    pub fn update(&mut self, evidence: &ScanEvidence) {
        let w = &evidence.window;
        for (k, &m) in evidence.marks.iter().enumerate() {
            if m == 0 {
                continue;
            }
            let cell = w.cell(k);
            let tile = (cell.0.div_euclid(TILE), cell.1.div_euclid(TILE));
            let cells = self
                .tiles
                .entry(tile)
                .or_insert_with(|| vec![f32::NAN; (TILE * TILE) as usize].into_boxed_slice());
            let l = &mut cells[(cell.1.rem_euclid(TILE) * TILE + cell.0.rem_euclid(TILE)) as usize];
            let prior = if l.is_nan() { 0.0 } else { *l };
            *l = self
                .logodds
                .accumulate(prior, (m == HIT) as u32, (m == MISS) as u32);
            self.bounds = Some(match self.bounds {
                None => (cell, cell),
                Some((lo, hi)) => (
                    (lo.0.min(cell.0), lo.1.min(cell.1)),
                    (hi.0.max(cell.0), hi.1.max(cell.1)),
                ),
            });
        }
    }

    /// The known cells' bounding window and its cells, or `None` before any update.
    pub fn grid(&self) -> Option<(GridWindow, Vec<i8>)> {
        let (lo, hi) = self.bounds?;
        let window = GridWindow::spanning(lo, hi, self.resolution);
        let mut cells = vec![UNKNOWN; window.len()];
        for (&(ti, tj), tile) in &self.tiles {
            for (offset, &l) in tile.iter().enumerate() {
                if l.is_nan() {
                    continue;
                }
                let cell = (
                    ti * TILE + offset as i64 % TILE,
                    tj * TILE + offset as i64 / TILE,
                );
                if let Some(k) = window.index(cell) {
                    cells[k] = LogOdds::to_cell(l);
                }
            }
        }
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
}
