//! `scanmap process`: its arguments, the parameters they make, one log or a batch, and what
//! it prints.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;

use super::{LogFlags, MAX_WINDOW, OutputFlags, PROCESS_ZSTD_LEVEL, progress_bar, view, warnings};
use crate::loops::LoopParams;
use crate::map3d::Map3dParams;
use crate::odometry::OdometryParams;
use crate::process::{
    Event, MapperParams, Method, PoseMode, ProcessParams, ProcessSummary, process_observed,
};
use crate::trajectory::TrajectoryFormat;

/// The 3D map's voxel edge, metres: OctoMap's 16-bit keys span 65536 voxels an axis (±328 m
/// at the smallest), and above the largest the map says little.
const MIN_VOXEL_3D: f64 = 0.01;
const MAX_VOXEL_3D: f64 = 10.0;

#[derive(Debug, Args)]
pub(super) struct ProcessArgs {
    /// The logs to read, with sensor_msgs/PointCloud2 (and TF, or poses by scan matching): an
    /// MCAP file (ROS 2 or ROS 1), a ROS 1 bag (.bag), or a ROS 2 bag (its folder, its
    /// metadata.yaml or one .db3). One with -o, any number with --out-dir.
    #[arg(required = true, num_args = 1..)]
    pub(super) input: Vec<PathBuf>,
    /// The MCAP log to write: every input message plus the /scanmap/ topics.
    #[arg(
        long,
        short,
        required_unless_present = "out_dir",
        conflicts_with = "out_dir"
    )]
    pub(super) output: Option<PathBuf>,
    /// Process a batch: each input's output goes here, under the input's file name.
    #[arg(long)]
    pub(super) out_dir: Option<PathBuf>,
    /// Logs processed at once in a batch. They share one thread pool; memory grows with N.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=64))]
    pub(super) jobs: u64,
    /// The PointCloud2 topic (default: the log's only one).
    #[arg(long)]
    pub(super) cloud_topic: Option<String>,
    /// The fixed frame (default: world, or the root of the TF tree; for poses from scan
    /// matching, map, with odom below it, or odom with --no-loop-closure).
    #[arg(long)]
    pub(super) world_frame: Option<String>,
    /// Where poses come from: auto (TF when it connects the clouds' frame to a world frame,
    /// else scan matching), tf, odometry (scan matching alone), or tf-init (scan matching
    /// guided by TF's motion).
    #[arg(long, value_enum, default_value_t = PoseMode::Auto)]
    pub(super) poses: PoseMode,
    /// Scan matching: the local map's voxel size in metres (scans are thinned to half of it
    /// for the map and 1.5 times it for matching).
    #[arg(long, default_value_t = OdometryParams::default().voxel)]
    pub(super) odometry_voxel: f64,
    /// Scan matching: returns farther than this many metres are dropped.
    #[arg(long, default_value_t = OdometryParams::default().max_range)]
    pub(super) max_range: f64,
    /// Scan matching: returns closer than this many metres are dropped (the platform).
    #[arg(long, default_value_t = OdometryParams::default().min_range)]
    pub(super) min_range: f64,
    /// Scan matching: do not deskew clouds that carry per-point times (t, time or timestamp).
    #[arg(long)]
    pub(super) no_deskew: bool,
    /// Odometry alone: do not close loops when a drive comes back to a place (loop closure is
    /// on whenever scan matching poses the clouds).
    #[arg(long)]
    pub(super) no_loop_closure: bool,
    /// Write the pose graph (a vertex per mapped scan, odometry and loop closure edges) to
    /// this file as g2o text (with --out-dir, a folder: one file per log, named after it,
    /// .g2o).
    #[arg(long, value_name = "FILE.g2o")]
    pub(super) pose_graph_out: Option<PathBuf>,
    /// Grid cell size in metres.
    #[arg(long, default_value_t = 0.2)]
    pub(super) resolution: f64,
    /// Side of the per-scan and window grids in metres.
    #[arg(long, default_value_t = 80.0)]
    pub(super) extent: f64,
    /// Sliding window sizes in scans, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [5usize, 10, 15])]
    pub(super) windows: Vec<usize>,
    /// How grids are made.
    #[arg(long, value_enum, default_value_t = Method::Raycast)]
    pub(super) method: Method,
    /// Publish the voxel cloud's increments every K scans, and the map and trajectory at K, 2K,
    /// 4K, … scans and after the last (each holds everything so far).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    pub(super) map_every: u64,
    /// Also log to Rerun as it maps: save:OUT.rrd, spawn, connect or connect:URL.
    #[arg(long, value_name = "TARGET")]
    pub(super) rerun: Option<String>,
    /// Voxel size of the accumulated map cloud in metres.
    #[arg(long, default_value_t = 0.2)]
    pub(super) voxel: f64,
    /// Write a PNG per grid message, the final map (PNG, PGM + YAML) and a top-down cloud image
    /// into this folder (created; must not hold files).
    #[arg(long)]
    pub(super) png_dir: Option<PathBuf>,
    /// Build a 3D occupancy map (log-odds voxels ray-cast from the sensor, OctoMap's sensor
    /// model), published on /scanmap/octomap at the map's cadence and after the last scan.
    #[arg(long)]
    pub(super) map_3d: bool,
    /// The 3D map's voxel edge in metres (implies --map-3d).
    #[arg(long, value_name = "M")]
    pub(super) voxel_3d: Option<f64>,
    /// The 3D map's ray length in metres: returns farther away clear the voxels up to it and
    /// mark none occupied; 0 for no limit (implies --map-3d) [default: 40].
    #[arg(long, value_name = "M")]
    pub(super) range_3d: Option<f64>,
    /// Write the final 3D map to this file as an OctoMap binary tree (.bt), as octovis,
    /// octomap_server and pyoctomap read it (implies --map-3d; with --out-dir, a folder: one
    /// file per log, named after it, .bt).
    #[arg(long, value_name = "FILE.bt")]
    pub(super) octomap_out: Option<PathBuf>,
    /// Write the voxel map cloud (every point of /scanmap/map_points) to this file: .ply or
    /// .pcd, binary, x y z intensity (with --out-dir, a folder: one file per log, named after
    /// it, .ply).
    #[arg(long, value_name = "FILE.ply|FILE.pcd")]
    pub(super) map_out: Option<PathBuf>,
    /// Any malformed or unposed cloud is fatal.
    #[arg(long)]
    pub(super) strict: bool,
    /// Write the sensor's trajectory to this file, a line per mapped scan (with --out-dir, a
    /// folder: one file per log, named after it, .txt).
    #[arg(long, value_name = "FILE")]
    pub(super) trajectory_out: Option<PathBuf>,
    /// The trajectory file's layout: tum (stamp x y z qx qy qz qw, as evo and KISS-ICP read
    /// it) or kitti (the 12 numbers of a 3x4 [R|t]).
    #[arg(long, value_enum, default_value_t = TrajectoryFormat::Tum)]
    pub(super) trajectory_format: TrajectoryFormat,
    #[command(flatten)]
    pub(super) log: LogFlags,
    #[command(flatten)]
    pub(super) out: OutputFlags,
}

impl ProcessArgs {
    fn params(&self) -> Result<ProcessParams> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(anyhow::anyhow!(
                    "{name} must be a positive number of metres, not {v}"
                ))
            }
        };
        let resolution = positive("--resolution", self.resolution)?;
        let extent = positive("--extent", self.extent)?;
        if extent / resolution > 20_000.0 {
            bail!("--extent {extent} at --resolution {resolution} is more than 20000 cells a side");
        }
        if self.windows.contains(&0) {
            bail!("--windows takes sizes of at least 1 scan");
        }
        if let Some(n) = self.windows.iter().find(|&&n| n > MAX_WINDOW) {
            bail!(
                "--windows {n}: a window keeps the evidence of each of its scans, so sizes go up \
                 to {MAX_WINDOW} scans; for longer spans use the map (/scanmap/grid/map)"
            );
        }
        let max_range = positive("--max-range", self.max_range)?;
        if !(self.min_range.is_finite() && self.min_range >= 0.0 && self.min_range < max_range) {
            bail!(
                "--min-range must be at least 0 and less than --max-range {max_range}, not {}",
                self.min_range
            );
        }
        if let Some(v) = self.voxel_3d
            && !(v.is_finite() && (MIN_VOXEL_3D..=MAX_VOXEL_3D).contains(&v))
        {
            bail!("--voxel-3d must be between {MIN_VOXEL_3D} and {MAX_VOXEL_3D} metres, not {v}");
        }
        if let Some(r) = self.range_3d
            && !(r.is_finite() && r >= 0.0)
        {
            bail!("--range-3d must be a length in metres, or 0 for no limit, not {r}");
        }
        let defaults = Map3dParams::default();
        let map3d =
            (self.map_3d || self.voxel_3d.is_some() || self.range_3d.is_some()).then(|| {
                Map3dParams {
                    voxel: self.voxel_3d.unwrap_or(defaults.voxel),
                    max_range: match self.range_3d {
                        Some(0.0) => f64::INFINITY,
                        Some(r) => r,
                        None => defaults.max_range,
                    },
                    ..defaults
                }
            });
        // --octomap-out implies the map: ProcessParams::map3d_params.
        Ok(ProcessParams {
            cloud_topic: self.cloud_topic.clone(),
            world_frame: self.world_frame.clone(),
            poses: self.poses,
            odometry: OdometryParams {
                voxel: positive("--odometry-voxel", self.odometry_voxel)?,
                max_range,
                min_range: self.min_range,
                deskew: !self.no_deskew,
                ..OdometryParams::default()
            },
            mapper: MapperParams {
                method: self.method,
                resolution,
                extent,
                windows: self.windows.clone(),
                ..MapperParams::default()
            },
            loops: (!self.no_loop_closure).then(LoopParams::default),
            pose_graph_out: self.pose_graph_out.clone(),
            map_every: self.map_every as usize,
            voxel: positive("--voxel", self.voxel)?,
            strict: self.strict,
            writer: self.log.writer_params(PROCESS_ZSTD_LEVEL),
            png_dir: self.png_dir.clone(),
            map3d,
            octomap_out: self.octomap_out.clone(),
            map_out: self.map_out.clone(),
            trajectory_out: self.trajectory_out.clone(),
            trajectory_format: self.trajectory_format,
            ..ProcessParams::default()
        })
    }
}

/// One log of a `process` run: what to read and where its outputs go.
pub(super) struct Job {
    pub(super) input: PathBuf,
    pub(super) output: PathBuf,
    pub(super) png_dir: Option<PathBuf>,
    pub(super) trajectory_out: Option<PathBuf>,
    pub(super) pose_graph_out: Option<PathBuf>,
    pub(super) octomap_out: Option<PathBuf>,
    pub(super) map_out: Option<PathBuf>,
}

impl ProcessArgs {
    /// The single log to process (without --out-dir).
    pub(super) fn job(&self) -> Result<Job> {
        let (Some(output), [input]) = (&self.output, self.input.as_slice()) else {
            bail!("several inputs need --out-dir DIR (and -o names a single output)");
        };
        Ok(Job {
            input: input.clone(),
            output: output.clone(),
            png_dir: self.png_dir.clone(),
            trajectory_out: self.trajectory_out.clone(),
            pose_graph_out: self.pose_graph_out.clone(),
            octomap_out: self.octomap_out.clone(),
            map_out: self.map_out.clone(),
        })
    }
}

/// Processes one log, with a progress bar if `bar`; warnings go to stderr after `label`.
pub(super) fn process_log(
    args: &ProcessArgs,
    job: &Job,
    bar: bool,
    label: &str,
) -> Result<ProcessSummary> {
    let mut params = args.params()?;
    params.png_dir = job.png_dir.clone();
    params.trajectory_out = job.trajectory_out.clone();
    params.pose_graph_out = job.pose_graph_out.clone();
    params.octomap_out = job.octomap_out.clone();
    params.map_out = job.map_out.clone();
    #[cfg(feature = "rerun")]
    let mut logger = args.rerun.as_deref().map(view::scene_logger).transpose()?;
    #[cfg(feature = "rerun")]
    let observer = logger
        .as_mut()
        .map(|l| l as &mut dyn crate::process::Observer);
    #[cfg(not(feature = "rerun"))]
    let observer = match args.rerun {
        Some(_) => return Err(view::no_rerun()),
        None => None,
    };
    let bar = progress_bar(0, !bar || args.out.quiet || args.out.json, "process");
    let mut warnings = warnings::Warnings::default();
    let processed = process_observed(
        &job.input,
        &job.output,
        &params,
        &mut |event| match event {
            Event::Progress { done, total } => {
                if bar.length() != Some(total as u64) {
                    bar.set_length(total as u64);
                }
                bar.set_position(done as u64);
            }
            Event::Warning(w) => bar.suspend(|| {
                for line in warnings.lines(label, w) {
                    eprintln!("{line}");
                }
            }),
            Event::Note(n) if !args.out.quiet => bar.suspend(|| eprintln!("{label}{n}")),
            Event::Note(_) => {}
        },
        observer,
    );
    if let Some(line) = warnings.finish(label, processed.is_ok()) {
        bar.suspend(|| eprintln!("{line}"));
    }
    let summary = processed.with_context(|| {
        format!(
            "cannot process {} into {}",
            job.input.display(),
            job.output.display()
        )
    })?;
    bar.finish_and_clear();
    #[cfg(feature = "rerun")]
    if let Some(logger) = logger
        && let Some(rrd) = logger
            .finish()
            .context("cannot finish the Rerun recording")?
        && !args.out.quiet
        && !args.out.json
    {
        println!(
            "wrote {} (open it with: rerun {})",
            rrd.display(),
            rrd.display()
        );
    }
    Ok(summary)
}

pub(super) fn print_process_summary(summary: &ProcessSummary, out: &OutputFlags) -> Result<()> {
    if out.json {
        println!("{}", serde_json::to_string_pretty(summary)?);
    } else if !out.quiet {
        println!(
            "wrote {}: {} of {} clouds mapped ({} malformed, {} without a pose), {} points; \
             {} messages copied, {} added, {:.1} MB in {:.2} s ({:.1} scans/s)",
            summary.output.display(),
            summary.scans,
            summary.clouds,
            summary.malformed,
            summary.unposed,
            summary.points,
            summary.copied,
            summary.added,
            summary.output_bytes as f64 / 1e6,
            summary.seconds,
            summary.scans_per_s
        );
        if let Some(dir) = &summary.png_dir {
            println!("pictures: {} files in {}", summary.pictures, dir.display());
        }
    }
    Ok(())
}

/// glibc's malloc raises its mmap threshold as large blocks are freed, and then keeps such
/// blocks on its heaps: the peak memory of `process` would creep up with the length of a log.
/// A fixed 1 MiB threshold (which turns the adjustment off) keeps big buffers in mappings of
/// their own, returned when freed; the per-scan buffers are reused instead of freed. Up to
/// 8 MiB of free heap is kept rather than returned and faulted in again page by page.
/// (`convert` holds no state across scans and keeps the defaults.)
pub(super) fn bound_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets a tuning parameter; no allocation is in flight on another
    // thread here, before processing starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 8 << 20);
    }
}
