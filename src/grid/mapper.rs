//! The mapping stage: one registered scan in, the grids of that scan, its windows and the map
//! out, by either method.

use std::collections::VecDeque;

use super::GridWindow;
use super::evidence::ScanEvidence;
use super::height_count::{self, ColumnCounts, HeightCountParams};
use super::logodds::{LogOdds, LogOddsParams};
use super::map::TiledMap;
use super::raycast::{self, RaycastParams};
use super::window::EvidenceWindows;
use crate::math::Point3;
use crate::pointcloud::Point;

/// How grids are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Ray casting with log-odds updates: free, occupied and unknown space.
    #[default]
    Raycast,
    /// The course report's method: occupied where a column spans several height bins.
    HeightCount,
}

/// The grids one scan produced.
#[derive(Debug, Clone)]
pub struct ScanGrids {
    /// The scan's window (centred on the sensor) and its cells.
    pub scan: (GridWindow, Vec<i8>),
    /// `(N, cells)` on the same window for each window size reached.
    pub windows: Vec<(usize, Vec<i8>)>,
}

/// What one scan says on its own, before it meets the scans before it: the part of mapping
/// that scans can do in parallel.
#[derive(Debug, Clone)]
pub struct Observation {
    window: GridWindow,
    evidence: Evidence,
}

#[derive(Debug, Clone)]
enum Evidence {
    Raycast(ScanEvidence),
    HeightCount(Vec<u64>),
}

/// One scan of world-frame `points` seen from `sensor`, observed on its own window.
pub fn observe(params: &MapperParams, points: &[Point], sensor: &Point3<f64>) -> Observation {
    let window = GridWindow::centred_on(sensor, params.extent, params.resolution);
    let evidence = match params.method {
        Method::Raycast => Evidence::Raycast(raycast::scan_evidence(
            points,
            sensor,
            &window,
            &params.raycast,
        )),
        Method::HeightCount => {
            let bin = params.height_count.height_bin.unwrap_or(params.resolution);
            Evidence::HeightCount(height_count::voxels(points, params.resolution, bin))
        }
    };
    Observation { window, evidence }
}

/// Grid parameters of the mapping stage.
#[derive(Debug, Clone)]
pub struct MapperParams {
    /// Method. Default ray casting.
    pub method: Method,
    /// Cell size in m. Default 0.2.
    pub resolution: f64,
    /// Side of the per-scan and window grids in m. Default 80.
    pub extent: f64,
    /// Window sizes in scans. Default 5, 10, 15.
    pub windows: Vec<usize>,
    /// Ray casting.
    pub raycast: RaycastParams,
    /// Height count.
    pub height_count: HeightCountParams,
    /// Log-odds sensor model.
    pub logodds: LogOddsParams,
}

impl Default for MapperParams {
    fn default() -> Self {
        MapperParams {
            method: Method::Raycast,
            resolution: 0.2,
            extent: 80.0,
            windows: vec![5, 10, 15],
            raycast: RaycastParams::default(),
            height_count: HeightCountParams::default(),
            logodds: LogOddsParams::default(),
        }
    }
}

enum State {
    Raycast {
        windows: EvidenceWindows,
        map: TiledMap,
    },
    HeightCount {
        history: VecDeque<Vec<u64>>,
        windows: Vec<(usize, ColumnCounts)>,
        map: ColumnCounts,
    },
}

/// The mapping state across scans.
pub struct Mapper {
    params: MapperParams,
    logodds: LogOdds,
    state: State,
}

impl Mapper {
    /// A mapper with nothing seen.
    pub fn new(params: MapperParams) -> Self {
        let logodds = LogOdds::from(params.logodds);
        let state = match params.method {
            Method::Raycast => State::Raycast {
                windows: EvidenceWindows::new(&params.windows),
                map: TiledMap::new(params.resolution, logodds),
            },
            Method::HeightCount => {
                let mut sizes = params.windows.clone();
                sizes.sort_unstable();
                sizes.dedup();
                State::HeightCount {
                    history: VecDeque::new(),
                    windows: sizes
                        .into_iter()
                        .filter(|&n| n > 0)
                        .map(|n| (n, ColumnCounts::default()))
                        .collect(),
                    map: ColumnCounts::default(),
                }
            }
        };
        Mapper {
            params,
            logodds,
            state,
        }
    }

    /// Adds one scan's [`observe`]d evidence; returns its grids.
    pub fn add(&mut self, observation: Observation) -> ScanGrids {
        let p = &self.params;
        let window = observation.window;
        match (&mut self.state, observation.evidence) {
            (State::Raycast { windows, map }, Evidence::Raycast(evidence)) => {
                let scan = evidence.to_cells(&self.logodds);
                map.update(&evidence);
                windows.push(evidence);
                ScanGrids {
                    scan: (window, scan),
                    windows: windows.grids(&window, &self.logodds),
                }
            }
            (
                State::HeightCount {
                    history,
                    windows,
                    map,
                },
                Evidence::HeightCount(voxels),
            ) => {
                let mut alone = ColumnCounts::default();
                alone.add(&voxels);
                let scan = alone.grid(&window, p.height_count.min_bins_scan);
                map.add(&voxels);
                history.push_front(voxels);
                let seen = history.len();
                let mut grids = Vec::new();
                for (n, counts) in windows.iter_mut() {
                    counts.add(&history[0]);
                    if seen > *n {
                        counts.remove(&history[*n]);
                    }
                    if seen >= *n {
                        grids.push((*n, counts.grid(&window, p.height_count.min_bins_combined)));
                    }
                }
                let longest = windows.last().map_or(0, |w| w.0);
                history.truncate(longest.max(1));
                ScanGrids {
                    scan: (window, scan),
                    windows: grids,
                }
            }
            _ => unreachable!("observations come from the mapper's own parameters"),
        }
    }

    /// The cumulative map's window, or `None` before the first scan.
    pub fn map_window(&self) -> Option<GridWindow> {
        match &self.state {
            State::Raycast { map, .. } => map.window(),
            State::HeightCount { map, .. } => {
                let (lo, hi) = map.bounds()?;
                Some(GridWindow::spanning(lo, hi, self.params.resolution))
            }
        }
    }

    /// The cumulative map's cells on `window` (its [`map_window`](Self::map_window)), in
    /// row-major order, handed to `out` in bands of rows.
    pub fn map_cells(
        &self,
        window: &GridWindow,
        out: &mut super::Bands<'_>,
    ) -> std::io::Result<()> {
        match &self.state {
            State::Raycast { map, .. } => map.cells(window, out),
            State::HeightCount { map, .. } => {
                out(&map.grid(window, self.params.height_count.min_bins_combined))
            }
        }
    }

    /// The cumulative map over everything seen, or `None` before the first scan.
    pub fn map(&self) -> Option<(GridWindow, Vec<i8>)> {
        let window = self.map_window()?;
        let cells = super::gathered(window.len(), |out| self.map_cells(&window, out));
        Some((window, cells))
    }
}
