//! Occupancy grids: a world-aligned cell lattice, the two ways of filling it from a scan
//! (the course report's height count, and ray casting with log-odds), sliding windows of
//! scans, and the cumulative map in sparse tiles.

pub mod evidence;
pub mod height_count;
pub mod logodds;
pub mod map;
pub mod mapper;
pub mod raycast;
mod returns;
mod walk;
pub mod window;

use crate::math::Point3;
use crate::ros2::{Header, MapMetaData, OccupancyGrid, Pose, Time};

/// Cell value of unknown space in `nav_msgs/OccupancyGrid`.
pub const UNKNOWN: i8 = -1;
/// Cell value of certainly free space.
pub const FREE: i8 = 0;
/// Cell value of certainly occupied space.
pub const OCCUPIED: i8 = 100;

/// Where a grid's cells go, in row-major bands of rows: a large map is never held whole.
pub type Bands<'a> = dyn FnMut(&[i8]) -> std::io::Result<()> + 'a;

/// The `len` cells `fill` hands over in bands, gathered whole, for those who need them so.
pub fn gathered(len: usize, fill: impl FnOnce(&mut Bands<'_>) -> std::io::Result<()>) -> Vec<i8> {
    let mut cells = Vec::with_capacity(len);
    fill(&mut |band| {
        cells.extend_from_slice(band);
        Ok(())
    })
    .expect("gathering cells in memory cannot fail");
    cells
}

/// A cell of the world lattice: cell `(i, j)` covers `[i·r, (i+1)·r) × [j·r, (j+1)·r)`.
pub type Cell = (i64, i64);

/// `n` zeros, written now. `vec![0; n]` asks the allocator for zeroed memory, which comes
/// from the kernel untouched: a page of it that is read before it is written maps the shared
/// zero page, and the write after it faults again and flushes the other cores' TLBs, an
/// interrupt to each (the grids read and written cell by cell).
pub(crate) fn zeroed<T: Copy + Default>(n: usize) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    // Opaque to the optimiser, which would otherwise make the allocation and the zeroing
    // below one zeroed allocation again.
    std::hint::black_box(&mut v);
    v.resize(n, T::default());
    v
}

/// The cell of world point `(x, y)` at resolution `r`.
///
/// ```
/// assert_eq!(scanmap::grid::cell_of(0.39, -0.01, 0.2), (1, -1));
/// ```
pub fn cell_of(x: f64, y: f64, resolution: f64) -> Cell {
    (
        (x / resolution).floor() as i64,
        (y / resolution).floor() as i64,
    )
}

/// A rectangle of the lattice: `width × height` cells from `origin` (its lowest x, y corner).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridWindow {
    /// Cell size in metres.
    pub resolution: f64,
    /// The lattice cell at index 0.
    pub origin: Cell,
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
}

impl GridWindow {
    /// The square of side `extent` metres centred on the cell holding `centre`, snapped to the
    /// lattice (an even number of cells, the centre cell just right of and above the middle).
    pub fn centred_on(centre: &Point3<f64>, extent: f64, resolution: f64) -> GridWindow {
        let cells = ((extent / resolution).round() as usize).max(2) & !1;
        let (ci, cj) = cell_of(centre.x, centre.y, resolution);
        let half = (cells / 2) as i64;
        GridWindow {
            resolution,
            origin: (ci - half, cj - half),
            width: cells,
            height: cells,
        }
    }

    /// The window spanning cells `lo..=hi`.
    pub fn spanning(lo: Cell, hi: Cell, resolution: f64) -> GridWindow {
        GridWindow {
            resolution,
            origin: lo,
            width: (hi.0 - lo.0 + 1) as usize,
            height: (hi.1 - lo.1 + 1) as usize,
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Whether the window has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row-major index of `cell`, if inside.
    pub fn index(&self, cell: Cell) -> Option<usize> {
        self.local(cell).map(|(i, j)| j * self.width + i)
    }

    /// Column and row of `cell` in the window, if inside.
    pub fn local(&self, cell: Cell) -> Option<(usize, usize)> {
        let (i, j) = (cell.0 - self.origin.0, cell.1 - self.origin.1);
        (i >= 0 && j >= 0 && (i as usize) < self.width && (j as usize) < self.height)
            .then_some((i as usize, j as usize))
    }

    /// The lattice cell at row-major `index`.
    pub fn cell(&self, index: usize) -> Cell {
        (
            self.origin.0 + (index % self.width) as i64,
            self.origin.1 + (index / self.width) as i64,
        )
    }

    /// The window of a world-aligned `grid` (identity orientation, origin on the lattice, data
    /// of width × height cells), or `None`.
    pub fn of_message(grid: &OccupancyGrid) -> Option<GridWindow> {
        let info = &grid.info;
        // f32 in the message: 0.2 arrives as 0.2000000030; the lattice is metric.
        let resolution = (info.resolution as f64 * 1e6).round() / 1e6;
        let (width, height) = (info.width as usize, info.height as usize);
        let q = &info.origin.orientation;
        let aligned = (q.w.abs() - 1.0).abs() < 1e-6 && q.x.abs() + q.y.abs() + q.z.abs() < 1e-6;
        let sized = resolution.is_finite() && resolution > 0.0;
        if !sized || !aligned || grid.data.len() != width.checked_mul(height)? {
            return None;
        }
        let corner = |o: f64| (o / resolution).round() as i64;
        Some(GridWindow {
            resolution,
            origin: (
                corner(info.origin.position.x),
                corner(info.origin.position.y),
            ),
            width,
            height,
        })
    }

    /// The window as an `OccupancyGrid` header: origin at its lowest corner, identity
    /// orientation, in `frame_id`.
    pub fn to_message(&self, cells: Vec<i8>, frame_id: &str, stamp: Time) -> OccupancyGrid {
        let mut origin = Pose::default();
        origin.position.x = self.origin.0 as f64 * self.resolution;
        origin.position.y = self.origin.1 as f64 * self.resolution;
        OccupancyGrid {
            header: Header {
                stamp,
                frame_id: frame_id.into(),
            },
            info: MapMetaData {
                map_load_time: stamp,
                resolution: self.resolution as f32,
                width: self.width as u32,
                height: self.height as u32,
                origin,
            },
            data: cells,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeroed_gives_as_many_zeros_as_asked_for() {
        assert_eq!(zeroed::<u16>(300_000), vec![0u16; 300_000]);
        assert_eq!(zeroed::<u64>(3).capacity(), 3);
        assert!(zeroed::<u8>(0).is_empty());
    }

    #[test]
    fn a_centred_window_puts_the_sensor_cell_in_the_middle() {
        let w = GridWindow::centred_on(&Point3::new(10.05, -3.3, 1.7), 80.0, 0.2);
        assert_eq!((w.width, w.height), (400, 400));
        let sensor = cell_of(10.05, -3.3, 0.2);
        assert_eq!(w.index(sensor), Some(200 * 400 + 200));
        assert_eq!(w.cell(w.index(sensor).unwrap()), sensor);
        assert_eq!(w.index((w.origin.0 - 1, w.origin.1)), None);
    }

    #[test]
    fn a_grid_message_gives_back_its_window_and_a_turned_one_none() {
        let w = GridWindow::spanning((-7, 12), (30, 20), 0.2);
        let mut grid = w.to_message(vec![0; w.len()], "world", Time::default());
        assert_eq!(GridWindow::of_message(&grid), Some(w));
        grid.info.origin.orientation.z = 0.5;
        assert_eq!(GridWindow::of_message(&grid), None);
        let mut short = w.to_message(vec![0; w.len() - 1], "world", Time::default());
        assert_eq!(GridWindow::of_message(&short), None);
        short.data.clear();
        short.info.resolution = 0.0;
        assert_eq!(GridWindow::of_message(&short), None);
    }
}
