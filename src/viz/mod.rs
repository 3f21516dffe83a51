//! Rerun logging (the `rerun` feature): points, poses, the path, grids and the voxel map on
//! `scan` and `time` timelines, with a blueprint. [`SceneLogger`] is the one logging path;
//! [`view`] feeds it from a log, `process --rerun` as it maps.

pub mod entities;
mod logger;
mod view;

pub use logger::{LoggerParams, SceneLogger, Sink};
pub use view::{ViewParams, ViewSummary, view};

use crate::error::Result;
use crate::grid::GridWindow;
use crate::math::Isometry;
use crate::names::GridKind;
use crate::pointcloud::Point;

impl crate::process::Observer for SceneLogger {
    fn frames(&mut self, world: &str, sensor: &str, fixed: &[(String, Isometry)]) -> Result<()> {
        SceneLogger::frames(self, world, sensor, fixed)
    }

    fn scan(
        &mut self,
        index: usize,
        stamp_ns: u64,
        world_from_sensor: &Isometry,
        points: &[Point],
    ) -> Result<()> {
        SceneLogger::scan(self, index, stamp_ns, world_from_sensor, points)
    }

    fn grid(
        &mut self,
        index: usize,
        stamp_ns: u64,
        kind: GridKind,
        window: &GridWindow,
        cells: &[i8],
    ) -> Result<()> {
        SceneLogger::grid(self, index, stamp_ns, kind, window, cells)
    }

    fn map_points(&mut self, index: usize, stamp_ns: u64, points: &[Point]) -> Result<()> {
        SceneLogger::map_points(self, index, stamp_ns, points)
    }

    fn voxels(
        &mut self,
        index: usize,
        stamp_ns: u64,
        centres: &[[f64; 3]],
        size: f64,
    ) -> Result<()> {
        SceneLogger::voxels(self, index, stamp_ns, centres, size)
    }

    fn loop_closures(&mut self, stamp_ns: u64, lines: &[[[f64; 3]; 2]]) -> Result<()> {
        let last = self.scans.saturating_sub(1);
        SceneLogger::loop_closures(self, last, stamp_ns, lines)
    }
}
