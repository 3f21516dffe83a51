//! What a scan's ray casting leaves for the grids: a mark per cell, and what each ray does at
//! its end. Shared by the ray casting and its parts (the returns' ends, the walks) and by what
//! takes the evidence in (the windows, the map).

use super::logodds::LogOdds;
use super::{GridWindow, UNKNOWN};

/// Mark of a cell a ray passed through in the obstacle band, or a ground return.
pub const MISS: u8 = 1;
/// Mark of a cell holding an obstacle return.
pub const HIT: u8 = 2;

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

/// What a deduplicated ray does at its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum End {
    /// Past the range limit, or an overhang: only clears on the way.
    Nothing = 0,
    Ground = 1,
    Obstacle = 2,
}
