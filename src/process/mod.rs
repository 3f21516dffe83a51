//! `scanmap process`: one pass over a ROS 2 log in log-time order. Every input message is
//! copied unchanged; each cloud is posed, registered in the world frame and mapped, and the
//! results are written beside the input as new channels.
//!
//! ```text
//! input message ──copy (passthrough)──────────────────────────────────────────▶ output
//!   /tf, /tf_static ──▶ pose source (poses)
//!   cloud ──decode (input)──▶ wait for a pose ──▶ prepare on the pool ──▶ in order:
//!         map, windows, voxels, trajectory (pipeline) ──▶ /scanmap/* + PNGs (outputs)
//! ```
//!
//! Registering, encoding the registered cloud and the scan's own evidence need no other scan:
//! they run on the thread pool, up to four scans ahead (`prepare`). The map and the windows
//! then take the scans in order on this thread; the pool hands each scan's points to the voxel
//! cloud's own thread (`voxel_worker`), which takes them in order whatever order they arrive
//! in, so the output does not depend on timing.

mod feed;
mod fixed_poses;
mod odometry_poses;
mod outputs;
mod passes;
mod passthrough;
mod pictures;
mod pipeline;
mod pose_mode;
mod poses;
mod prepare;
mod tf_poses;
mod voxel_worker;

use std::path::{Path, PathBuf};
use std::time::Instant;

pub use crate::grid::mapper::{MapperParams, Method, Observation, ScanGrids};
pub use odometry_poses::{MAP_FRAME, ODOMETRY_FRAME};
pub use pose_mode::PoseMode;
pub use tf_poses::{MAX_TF_WAIT_NS, MAX_WAITING};

use crate::error::Result;
use crate::grid::GridWindow;
use crate::input;
use crate::loops::{LoopParams, LoopSummary};
use crate::map3d::{Map3dParams, Map3dSummary};
use crate::math::Isometry;
use crate::mcap_io::WriterParams;
use crate::names::GridKind;
use crate::odometry::OdometryParams;
use crate::pointcloud::Point;
use crate::source::Source;
use crate::tf::TfParams;
use crate::trajectory::TrajectoryFormat;

/// What `process` does beyond the defaults.
#[derive(Debug, Clone)]
pub struct ProcessParams {
    /// The cloud topic; default the log's only PointCloud2 topic.
    pub cloud_topic: Option<String>,
    /// The fixed frame; default `world`, or the root of the clouds' TF tree if there is none;
    /// with poses from scan matching alone, [`ODOMETRY_FRAME`].
    pub world_frame: Option<String>,
    /// Where poses come from. Default [`PoseMode::Auto`].
    pub poses: PoseMode,
    /// Scan matching, when it poses the clouds.
    pub odometry: OdometryParams,
    /// Loop closure of scan matching's poses; `None` for odometry alone. Default on.
    pub loops: Option<LoopParams>,
    /// Where to write the pose graph as g2o text, if anywhere.
    pub pose_graph_out: Option<PathBuf>,
    /// Grids.
    pub mapper: MapperParams,
    /// Publish the map and trajectory every this many scans (and after the last). Default 10.
    pub map_every: usize,
    /// Voxel size of the accumulated map cloud in m. Default 0.2.
    pub voxel: f64,
    /// Any malformed or unposed cloud is fatal. Default off: skipped with a warning.
    pub strict: bool,
    /// TF lookups.
    pub tf: TfParams,
    /// How long (log time) a cloud waits for TF to cover its stamp, in ns. Default 0.5 s. Where
    /// TF comes slower than that, a cloud waits twice the interval between the last two
    /// samples on its way to the world frame instead, or, before a second sample, up to
    /// [`MAX_TF_WAIT_NS`]; and no more than [`MAX_WAITING`] clouds wait at once.
    pub tf_wait_ns: u64,
    /// Output layout.
    pub writer: WriterParams,
    /// Where to write PNGs, if anywhere.
    pub png_dir: Option<PathBuf>,
    /// The 3D occupancy map, if one is built. Default none.
    pub map3d: Option<Map3dParams>,
    /// Where to write the final 3D map as an OctoMap `.bt` file, if anywhere (it needs
    /// `map3d`).
    pub octomap_out: Option<PathBuf>,
    /// Where to write the voxel map cloud as a PLY or PCD file (by its extension), if
    /// anywhere: every point `/scanmap/map_points` carries.
    pub map_out: Option<PathBuf>,
    /// Where to write the trajectory, a line per mapped scan, if anywhere.
    pub trajectory_out: Option<PathBuf>,
    /// The trajectory file's layout. Default TUM.
    pub trajectory_format: TrajectoryFormat,
}

impl ProcessParams {
    /// How far from the sensor (horizontally) returns enter the voxel cloud, and beyond which
    /// its voxels are left behind: half the grid extent, the reach of the scan grids.
    pub fn voxel_range(&self) -> f64 {
        0.5 * self.mapper.extent
    }

    /// The 3D map's parameters, if one is built: `map3d`, or its defaults when only
    /// `octomap_out` asks for it.
    pub fn map3d_params(&self) -> Option<Map3dParams> {
        self.map3d
            .or_else(|| self.octomap_out.as_ref().map(|_| Map3dParams::default()))
    }
}

impl ProcessParams {
    /// Every place a run with these parameters writes: `output`, then the other files and
    /// the picture folder asked for.
    pub fn outputs<'p>(&'p self, output: &'p Path) -> impl Iterator<Item = &'p Path> {
        let others = [
            &self.trajectory_out,
            &self.octomap_out,
            &self.map_out,
            &self.pose_graph_out,
            &self.png_dir,
        ];
        std::iter::once(output).chain(others.into_iter().flatten().map(PathBuf::as_path))
    }

    /// These parameters for a pass that only poses: the same poses, no file outputs.
    fn posing_only(&self) -> ProcessParams {
        ProcessParams {
            pose_graph_out: None,
            png_dir: None,
            octomap_out: None,
            map_out: None,
            trajectory_out: None,
            ..self.clone()
        }
    }
}

impl Default for ProcessParams {
    fn default() -> Self {
        ProcessParams {
            cloud_topic: None,
            world_frame: None,
            poses: PoseMode::Auto,
            odometry: OdometryParams::default(),
            loops: Some(LoopParams::default()),
            pose_graph_out: None,
            mapper: MapperParams::default(),
            map_every: 10,
            voxel: 0.2,
            strict: false,
            tf: TfParams::default(),
            tf_wait_ns: 500_000_000,
            writer: WriterParams::default(),
            png_dir: None,
            map3d: None,
            octomap_out: None,
            map_out: None,
            trajectory_out: None,
            trajectory_format: TrajectoryFormat::Tum,
        }
    }
}

/// What scan matching did in a run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct OdometrySummary {
    /// Scans whose fit was bad, posed by the prediction instead (each with a warning).
    pub predicted: usize,
    /// Scans with a direction the scene did not constrain (each with a warning).
    pub degenerate: usize,
    /// Seconds spent in scan matching.
    pub seconds: f64,
    /// Scans matched per second of it.
    pub scans_per_s: f64,
}

/// What a run did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProcessSummary {
    /// The log read.
    pub input: PathBuf,
    /// The log written.
    pub output: PathBuf,
    /// The cloud topic used.
    pub cloud_topic: String,
    /// The fixed frame used.
    pub world_frame: String,
    /// Where the poses came from: `tf` or `odometry` (`tf-init` for TF refined by it).
    pub poses: PoseMode,
    /// What scan matching did, when it posed the clouds.
    pub odometry: Option<OdometrySummary>,
    /// What loop closure did, when it ran.
    #[serde(flatten)]
    pub loops: Option<LoopSummary>,
    /// What the 3D map holds, when one was built.
    pub map3d: Option<Map3dSummary>,
    /// Grid method.
    pub method: Method,
    /// Clouds on the cloud topic.
    pub clouds: usize,
    /// Clouds registered and mapped.
    pub scans: usize,
    /// Clouds skipped as malformed.
    pub malformed: usize,
    /// Clouds skipped for want of a pose.
    pub unposed: usize,
    /// Points registered.
    pub points: u64,
    /// Input messages copied.
    pub copied: u64,
    /// Messages added.
    pub added: u64,
    /// Size of the output log.
    pub output_bytes: u64,
    /// Where the pictures are, and how many files.
    pub png_dir: Option<PathBuf>,
    /// Picture files written.
    pub pictures: usize,
    /// Wall time.
    pub seconds: f64,
    /// Scans mapped per second.
    pub scans_per_s: f64,
    /// Every warning, in order.
    pub warnings: Vec<String>,
}

/// Progress events.
#[derive(Debug, Clone)]
pub enum Event<'a> {
    /// Clouds handled so far.
    Progress {
        /// Clouds mapped or skipped.
        done: usize,
        /// Clouds in the log, from its statistics (0 if unknown).
        total: usize,
    },
    /// Something was skipped or replaced.
    Warning(&'a str),
    /// A decision the user should know of: where poses come from.
    Note(&'a str),
}

/// What a run shows as it goes, beside the log it writes: a viewer (`scanmap::viz`, with the
/// `rerun` feature). Called in scan order, with each scan's index among the clouds and stamp.
pub trait Observer {
    /// The world and sensor frames, and the frames fixed below the sensor as
    /// `(child, sensor_from_child)`; once, at the first scan.
    fn frames(&mut self, world: &str, sensor: &str, fixed: &[(String, Isometry)]) -> Result<()>;
    /// A scan posed and registered: `points` are in the world frame.
    fn scan(
        &mut self,
        index: usize,
        stamp_ns: u64,
        world_from_sensor: &Isometry,
        points: &[Point],
    ) -> Result<()>;
    /// A grid written.
    fn grid(
        &mut self,
        index: usize,
        stamp_ns: u64,
        kind: GridKind,
        window: &GridWindow,
        cells: &[i8],
    ) -> Result<()>;
    /// An increment of the voxel map cloud.
    fn map_points(&mut self, index: usize, stamp_ns: u64, points: &[Point]) -> Result<()>;
    /// The occupied voxels of the 3D map so far (their centres, world frame, and edge in m),
    /// at the map's cadence.
    fn voxels(
        &mut self,
        index: usize,
        stamp_ns: u64,
        centres: &[[f64; 3]],
        size: f64,
    ) -> Result<()> {
        let _ = (index, stamp_ns, centres, size);
        Ok(())
    }
    /// The accepted loop closures, a line each between the two places (world frame), once
    /// after the last scan.
    fn loop_closures(&mut self, stamp_ns: u64, lines: &[[[f64; 3]; 2]]) -> Result<()> {
        let _ = (stamp_ns, lines);
        Ok(())
    }
}

/// Processes the log at `input` into `output`.
pub fn process(
    input: &Path,
    output: &Path,
    params: &ProcessParams,
    events: &mut dyn FnMut(Event),
) -> Result<ProcessSummary> {
    process_observed(input, output, params, events, None)
}

/// [`process`], showing each scan to `observer` too.
pub fn process_observed<'a>(
    input: &Path,
    output: &Path,
    params: &'a ProcessParams,
    events: &mut dyn FnMut(Event),
    observer: Option<&'a mut dyn Observer>,
) -> Result<ProcessSummary> {
    let started = Instant::now();
    crate::source::reads(input).refuse_all(params.outputs(output))?;
    let reader = Source::open(input, params.strict)?;
    let topic = input::choose_cloud_topic(reader.summary(), params.cloud_topic.as_deref(), input)?;
    passes::run(&reader, output, params, topic, observer, events, started)
}
