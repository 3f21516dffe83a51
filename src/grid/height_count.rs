//! The course report's method, kept as the reference: a cell is occupied where its column of
//! points spans more than one height bin. Binary output, 0 or 100; no unknown.

use rustc_hash::FxHashMap;

use super::{Cell, FREE, GridWindow, OCCUPIED, cell_of};
use crate::pointcloud::Point;

/// Height-count parameters. The report used 1 m cells and bins with thresholds of more than
/// one bin for a scan and more than two for combined scans.
#[derive(Debug, Clone)]
pub struct HeightCountParams {
    /// Height bin size in m; default the grid resolution (cubic voxels).
    pub height_bin: Option<f64>,
    /// A scan's cell is occupied with at least this many distinct bins. Default 2.
    pub min_bins_scan: u32,
    /// Combined scans' cell is occupied with at least this many distinct bins. Default 3.
    pub min_bins_combined: u32,
}

impl Default for HeightCountParams {
    fn default() -> Self {
        HeightCountParams {
            height_bin: None,
            min_bins_scan: 2,
            min_bins_combined: 3,
        }
    }
}

const OFFSET: i64 = 1 << 20;
const MASK: u64 = (1 << 21) - 1;

fn pack(i: i64, j: i64, k: i64) -> u64 {
    let c = |v: i64| (v.clamp(-OFFSET, OFFSET - 1) + OFFSET) as u64;
    c(i) << 42 | c(j) << 21 | c(k)
}

fn column(voxel: u64) -> Cell {
    (
        ((voxel >> 42) & MASK) as i64 - OFFSET,
        ((voxel >> 21) & MASK) as i64 - OFFSET,
    )
}

/// The distinct voxels (cell, height bin) of `points`, sorted. Heights are rounded to the
/// nearest bin, as the report's `np.round`.
pub fn voxels(points: &[Point], resolution: f64, height_bin: f64) -> Vec<u64> {
    let mut out: Vec<u64> = points
        .iter()
        .map(|p| {
            let (i, j) = cell_of(p[0] as f64, p[1] as f64, resolution);
            pack(i, j, (p[2] as f64 / height_bin).round() as i64)
        })
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// Distinct height bins per column over a changing set of scans.
#[derive(Debug, Clone, Default)]
pub struct ColumnCounts {
    voxels: FxHashMap<u64, u32>,
    columns: FxHashMap<Cell, u32>,
}

impl ColumnCounts {
    /// Adds one scan's voxels.
    pub fn add(&mut self, voxels: &[u64]) {
        for &v in voxels {
            let n = self.voxels.entry(v).or_insert(0);
            *n += 1;
            if *n == 1 {
                *self.columns.entry(column(v)).or_insert(0) += 1;
            }
        }
    }

    /// Removes one scan's voxels, added before.
    pub fn remove(&mut self, voxels: &[u64]) {
        for &v in voxels {
            if let Some(n) = self.voxels.get_mut(&v) {
                *n -= 1;
                if *n == 0 {
                    self.voxels.remove(&v);
                    let c = column(v);
                    if let Some(bins) = self.columns.get_mut(&c) {
                        *bins -= 1;
                        if *bins == 0 {
                            self.columns.remove(&c);
                        }
                    }
                }
            }
        }
    }

    /// The lowest and highest column holding points.
    pub fn bounds(&self) -> Option<(Cell, Cell)> {
        let mut it = self.columns.keys();
        let first = *it.next()?;
        Some(it.fold((first, first), |(lo, hi), c| {
            (
                (lo.0.min(c.0), lo.1.min(c.1)),
                (hi.0.max(c.0), hi.1.max(c.1)),
            )
        }))
    }

    /// `window`'s cells: occupied where a column has at least `min_bins` bins, else free.
    pub fn grid(&self, window: &GridWindow, min_bins: u32) -> Vec<i8> {
        let mut cells = vec![FREE; window.len()];
        for (&c, &bins) in &self.columns {
            if bins >= min_bins
                && let Some(k) = window.index(c)
            {
                cells[k] = OCCUPIED;
            }
        }
        cells
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_column_spanning_two_bins_is_occupied_and_flat_ground_is_not() {
        let mut points: Vec<Point> = (0..50)
            .map(|k| [k as f32 * 0.1, 0.05, 0.01 * (k % 3) as f32, 0.0])
            .collect();
        points.push([2.05, 1.05, 0.0, 0.0]);
        points.push([2.05, 1.05, 0.5, 0.0]);
        let mut counts = ColumnCounts::default();
        counts.add(&voxels(&points, 0.2, 0.2));
        let window = GridWindow::spanning((0, 0), (24, 9), 0.2);
        let grid = counts.grid(&window, 2);
        assert_eq!(grid[window.index((10, 5)).unwrap()], OCCUPIED);
        assert_eq!(grid.iter().filter(|&&c| c == OCCUPIED).count(), 1);
    }

    #[test]
    fn removing_a_scan_undoes_adding_it() {
        let a = voxels(&[[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]], 0.2, 0.2);
        let b = voxels(&[[0.0, 0.0, 2.0, 0.0]], 0.2, 0.2);
        let mut counts = ColumnCounts::default();
        counts.add(&a);
        counts.add(&b);
        assert_eq!(counts.columns[&(0, 0)], 3);
        counts.remove(&a);
        assert_eq!(counts.columns[&(0, 0)], 1);
        counts.remove(&b);
        assert!(counts.bounds().is_none());
    }
}
