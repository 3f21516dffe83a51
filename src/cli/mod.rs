//! Command-line arguments and what each subcommand prints.

mod batch;

pub use batch::output_name;
mod demo;
mod evaluate;
mod view;
mod warnings;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use crate::convert::{ConvertParams, ConvertSummary, Dataset, convert};
use crate::kitti::{Sequence, SequenceOptions};
use crate::kitti_raw::{self, RawDrive};
use crate::mcap_io::{Compression, WriterParams};
use crate::odometry::OdometryParams;
use crate::process::{
    Event, MapperParams, Method, PoseMode, ProcessParams, ProcessSummary, process_observed,
};
use crate::scan_folder::{self, ScanFolder, ScanFolderOptions};
use crate::synth::{LidarParams, SynthParams, write_sequence};
use crate::trajectory::TrajectoryFormat;

/// LiDAR logs into MCAP, and maps out of them.
#[derive(Debug, Parser)]
#[command(version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Convert a KITTI odometry sequence, or a folder of PCD or PLY scans, into a ROS 2 MCAP log.
    Convert(ConvertArgs),
    /// Summarise an MCAP log: profile, time range, channels, compression.
    Info(InfoArgs),
    /// Map a ROS 2 log: registered clouds, occupancy grids, windows, a map, a trajectory.
    Process(ProcessArgs),
    /// Generate a synthetic KITTI sequence with ground truth.
    Synth(SynthArgs),
    /// Show a converted or processed log in Rerun: scans, poses, the path, grids, the voxel map.
    View(view::ViewArgs),
    /// Run the whole job on built-in synthetic data and say where the results are.
    Demo(demo::DemoArgs),
    /// Compare an estimated trajectory with the truth: relative (KITTI devkit) and absolute
    /// errors.
    Evaluate(evaluate::EvaluateArgs),
}

#[derive(Debug, Args)]
struct OutputFlags {
    /// No progress bar and no summary (warnings and errors still print).
    #[arg(long, short)]
    quiet: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct LogFlags {
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t = Compression::Zstd)]
    compression: Compression,
    /// Compression level. Default for zstd: 3 in `convert` (the archive of the raw scans), 1 in
    /// `process` (its new topics are derived: the fastest level). zstd levels 2 and 3 are tuned
    /// for point clouds (the files are plain zstd). 0 is the codec's own default.
    #[arg(long)]
    compression_level: Option<u32>,
    /// Target uncompressed chunk size in bytes (1 MiB to 64 MiB).
    #[arg(long, default_value_t = WriterParams::default().chunk_size,
          value_parser = clap::value_parser!(u64).range(1 << 20..=64 << 20))]
    chunk_size: u64,
}

/// Longest sliding window, in scans.
const MAX_WINDOW: usize = 1000;

/// zstd level `convert` writes at by default.
const CONVERT_ZSTD_LEVEL: u32 = 3;
/// zstd level `process` writes its new topics at by default.
const PROCESS_ZSTD_LEVEL: u32 = 1;

impl LogFlags {
    /// The writer's parameters, at `zstd_level` unless a level was given.
    fn writer_params(&self, zstd_level: u32) -> WriterParams {
        let default_level = match self.compression {
            Compression::Zstd => zstd_level,
            Compression::Lz4 | Compression::None => 0,
        };
        WriterParams {
            compression: self.compression,
            compression_level: self.compression_level.unwrap_or(default_level),
            chunk_size: self.chunk_size,
            ..WriterParams::default()
        }
    }
}

/// The layouts `convert` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum DatasetFormat {
    /// A KITTI odometry sequence: `velodyne/NNNNNN.bin`, `calib.txt`, `times.txt`.
    Kitti,
    /// A KITTI raw drive (`…_sync`): `velodyne_points/`, `oxts/`, and `calib_imu_to_velo.txt`
    /// beside it.
    KittiRaw,
    /// A folder of `.pcd` or `.ply` scans, in name order.
    Scans,
}

#[derive(Debug, Args)]
struct ConvertArgs {
    /// The dataset folder: a KITTI sequence (`…/sequences/NN`, holding `velodyne/`), a KITTI
    /// raw drive (`…_sync`, holding `velodyne_points/` and `oxts/`), or a folder of `.pcd` /
    /// `.ply` scans.
    sequence: PathBuf,
    /// The MCAP log to write.
    #[arg(long, short)]
    output: PathBuf,
    /// The folder's layout (default: told from what it holds).
    #[arg(long, value_enum)]
    format: Option<DatasetFormat>,
    /// Poses file. KITTI: camera-0 poses (default SEQ/poses.txt, else <root>/poses/NN.txt).
    /// Scans: the sensor in the world, TUM (`stamp x y z qx qy qz qw`) or KITTI 3×4, one per
    /// scan.
    #[arg(long)]
    poses: Option<PathBuf>,
    /// Scans: one time per scan, in seconds, a line each (default: the TUM poses' stamps).
    #[arg(long)]
    times: Option<PathBuf>,
    /// Scans: scans per second without times (default 10).
    #[arg(long)]
    rate: Option<f64>,
    /// Time of frame 0, RFC 3339 (default: 1970-01-01T00:00:00Z, so output is deterministic).
    #[arg(long)]
    start_time: Option<String>,
    #[command(flatten)]
    log: LogFlags,
    #[command(flatten)]
    out: OutputFlags,
}

#[derive(Debug, Args)]
struct ProcessArgs {
    /// The ROS 2 MCAP logs to read (PointCloud2 + TF): one with -o, any number with --out-dir.
    #[arg(required = true, num_args = 1..)]
    input: Vec<PathBuf>,
    /// The MCAP log to write: every input message plus the /scanmap/ topics.
    #[arg(
        long,
        short,
        required_unless_present = "out_dir",
        conflicts_with = "out_dir"
    )]
    output: Option<PathBuf>,
    /// Process a batch: each input's output goes here, under the input's file name.
    #[arg(long)]
    out_dir: Option<PathBuf>,
    /// Logs processed at once in a batch. They share one thread pool; memory grows with N.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=64))]
    jobs: u64,
    /// The PointCloud2 topic (default: the log's only one).
    #[arg(long)]
    cloud_topic: Option<String>,
    /// The fixed frame (default: world, or the root of the TF tree; odom for poses from scan
    /// matching alone).
    #[arg(long)]
    world_frame: Option<String>,
    /// Where poses come from: auto (TF when it connects the clouds' frame to a world frame,
    /// else scan matching), tf, odometry (scan matching alone), or tf-init (scan matching
    /// guided by TF's motion).
    #[arg(long, value_enum, default_value_t = PoseMode::Auto)]
    poses: PoseMode,
    /// Scan matching: the local map's voxel size in metres (scans are thinned to half of it
    /// for the map and 1.5 times it for matching).
    #[arg(long, default_value_t = OdometryParams::default().voxel)]
    odometry_voxel: f64,
    /// Scan matching: returns farther than this many metres are dropped.
    #[arg(long, default_value_t = OdometryParams::default().max_range)]
    max_range: f64,
    /// Scan matching: returns closer than this many metres are dropped (the platform).
    #[arg(long, default_value_t = OdometryParams::default().min_range)]
    min_range: f64,
    /// Scan matching: do not deskew clouds that carry per-point times (t, time or timestamp).
    #[arg(long)]
    no_deskew: bool,
    /// Grid cell size in metres.
    #[arg(long, default_value_t = 0.2)]
    resolution: f64,
    /// Side of the per-scan and window grids in metres.
    #[arg(long, default_value_t = 80.0)]
    extent: f64,
    /// Sliding window sizes in scans, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [5usize, 10, 15])]
    windows: Vec<usize>,
    /// How grids are made.
    #[arg(long, value_enum, default_value_t = Method::Raycast)]
    method: Method,
    /// Publish the voxel cloud's increments every K scans, and the map and trajectory at K, 2K,
    /// 4K, … scans and after the last (each holds everything so far).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    map_every: u64,
    /// Also log to Rerun as it maps: save:OUT.rrd, spawn, connect or connect:URL.
    #[arg(long, value_name = "TARGET")]
    rerun: Option<String>,
    /// Voxel size of the accumulated map cloud in metres.
    #[arg(long, default_value_t = 0.2)]
    voxel: f64,
    /// Write a PNG per grid message, the final map (PNG, PGM + YAML) and a top-down cloud image
    /// into this folder (created; must not hold files).
    #[arg(long)]
    png_dir: Option<PathBuf>,
    /// Any malformed or unposed cloud is fatal.
    #[arg(long)]
    strict: bool,
    /// Write the sensor's trajectory to this file, a line per mapped scan (with --out-dir, a
    /// folder: one file per log, named after it, .txt).
    #[arg(long, value_name = "FILE")]
    trajectory_out: Option<PathBuf>,
    /// The trajectory file's layout: tum (stamp x y z qx qy qz qw, as evo and KISS-ICP read
    /// it) or kitti (the 12 numbers of a 3x4 [R|t]).
    #[arg(long, value_enum, default_value_t = TrajectoryFormat::Tum)]
    trajectory_format: TrajectoryFormat,
    #[command(flatten)]
    log: LogFlags,
    #[command(flatten)]
    out: OutputFlags,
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
            map_every: self.map_every as usize,
            voxel: positive("--voxel", self.voxel)?,
            strict: self.strict,
            writer: self.log.writer_params(PROCESS_ZSTD_LEVEL),
            png_dir: self.png_dir.clone(),
            trajectory_out: self.trajectory_out.clone(),
            trajectory_format: self.trajectory_format,
            ..ProcessParams::default()
        })
    }
}

#[derive(Debug, Args)]
struct InfoArgs {
    /// The MCAP log.
    file: PathBuf,
    /// Print as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct SynthShape {
    /// Number of scans.
    #[arg(long, default_value_t = 30)]
    scans: usize,
    /// Random seed of the scene and the noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// LiDAR beams (64 like the HDL-64E).
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u64).range(1..=512))]
    beams: u64,
    /// Rays per beam per turn.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..=20000))]
    azimuth_steps: u64,
    /// Turn the LiDAR about its vertical axis while driving, in degrees per second (300 at
    /// 10 Hz is 30° between scans).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = finite)]
    turn_rate: f64,
    /// Move the LiDAR during each sweep, and write each point's time (point_times/), so that
    /// deskewing can be tested.
    #[arg(long)]
    motion_distortion: bool,
}

/// A finite number, for flags where NaN or infinity mean nothing.
fn finite(text: &str) -> std::result::Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("{text:?} is not a finite number")),
    }
}

impl SynthShape {
    fn params(&self) -> SynthParams {
        SynthParams {
            scans: self.scans,
            seed: self.seed,
            lidar: LidarParams {
                beams: self.beams as usize,
                azimuth_steps: self.azimuth_steps as usize,
                ..LidarParams::default()
            },
            turn_rate_deg_s: self.turn_rate,
            motion_distortion: self.motion_distortion,
            ..SynthParams::default()
        }
    }
}

#[derive(Debug, Args)]
struct SynthArgs {
    /// Folder to write the sequence to (created if needed).
    out_dir: PathBuf,
    #[command(flatten)]
    shape: SynthShape,
    #[command(flatten)]
    out: OutputFlags,
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Convert(args) => run_convert(args),
        Command::Process(args) => run_process(args),
        Command::Info(args) => run_info(args),
        Command::Synth(args) => run_synth(args),
        Command::View(args) => view::run_view(args),
        Command::Demo(args) => demo::run_demo(args),
        Command::Evaluate(args) => evaluate::run_evaluate(args),
    }
}

fn progress_bar(len: usize, quiet: bool, what: &str) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{wide_bar}] {pos}/{len} scans, eta {eta}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

fn warn_all(warnings: &[String]) {
    for w in warnings {
        eprintln!("warning: {w}");
    }
}

fn parse_start_time(text: &str) -> Result<u64> {
    let when = chrono::DateTime::parse_from_rfc3339(text).with_context(|| {
        format!("--start-time {text:?} is not an RFC 3339 time such as 2011-09-30T12:00:00Z")
    })?;
    let nanos = when
        .timestamp_nanos_opt()
        .filter(|n| *n >= 0)
        .with_context(|| format!("--start-time {text:?} must lie between 1970 and 2262"))?;
    Ok(nanos as u64)
}

fn convert_sequence(args: &ConvertArgs) -> Result<ConvertSummary> {
    let format = args.format.unwrap_or_else(|| {
        if kitti_raw::is_raw_drive(&args.sequence) {
            DatasetFormat::KittiRaw
        } else if !args.sequence.join("velodyne").is_dir()
            && scan_folder::holds_scans(&args.sequence)
        {
            DatasetFormat::Scans
        } else {
            DatasetFormat::Kitti
        }
    });
    let data: Box<dyn Dataset> = match format {
        DatasetFormat::Kitti => {
            if args.times.is_some() || args.rate.is_some() {
                bail!(
                    "--times and --rate are for folders of scans; a KITTI sequence has times.txt"
                );
            }
            let options = SequenceOptions {
                poses: args.poses.clone(),
            };
            Box::new(
                Sequence::open(&args.sequence, &options).with_context(|| {
                    format!("cannot read the sequence {}", args.sequence.display())
                })?,
            )
        }
        DatasetFormat::KittiRaw => {
            if args.times.is_some()
                || args.rate.is_some()
                || args.poses.is_some()
                || args.start_time.is_some()
            {
                bail!(
                    "--times, --rate, --poses and --start-time are not for a KITTI raw drive: \
                     its times and poses are its own (timestamps.txt, oxts/)"
                );
            }
            Box::new(RawDrive::open(&args.sequence).with_context(|| {
                format!("cannot read the raw drive {}", args.sequence.display())
            })?)
        }
        DatasetFormat::Scans => {
            let options = ScanFolderOptions {
                poses: args.poses.clone(),
                times: args.times.clone(),
                rate: args.rate,
            };
            Box::new(
                ScanFolder::open(&args.sequence, &options).with_context(|| {
                    format!("cannot read the scans of {}", args.sequence.display())
                })?,
            )
        }
    };
    let seq = data.as_ref();
    warn_all(seq.warnings());
    let params = ConvertParams {
        writer: args.log.writer_params(CONVERT_ZSTD_LEVEL),
        start_time_ns: match &args.start_time {
            Some(text) => parse_start_time(text)?,
            None => 0,
        },
    };
    let bar = progress_bar(seq.len(), args.out.quiet || args.out.json, "convert");
    let summary = convert(seq, &args.output, &params, &mut |done| {
        bar.set_position(done as u64)
    })
    .with_context(|| {
        format!(
            "cannot convert {} to {}",
            args.sequence.display(),
            args.output.display()
        )
    })?;
    bar.finish_and_clear();
    Ok(summary)
}

fn print_convert_summary(summary: &ConvertSummary, out: &OutputFlags) -> Result<()> {
    if out.json {
        println!("{}", serde_json::to_string_pretty(summary)?);
    } else if !out.quiet {
        println!(
            "wrote {}: {} scans, {} points, {:.1} MB in -> {:.1} MB out in {:.2} s ({:.0} MB/s)",
            summary.output.display(),
            summary.scans,
            summary.points,
            summary.input_bytes as f64 / 1e6,
            summary.output_bytes as f64 / 1e6,
            summary.seconds,
            summary.mb_per_s
        );
    }
    Ok(())
}

fn run_convert(args: ConvertArgs) -> Result<ExitCode> {
    let summary = convert_sequence(&args)?;
    print_convert_summary(&summary, &args.out)?;
    Ok(ExitCode::SUCCESS)
}

/// One log of a `process` run: what to read and where its outputs go.
struct Job {
    input: PathBuf,
    output: PathBuf,
    png_dir: Option<PathBuf>,
    trajectory_out: Option<PathBuf>,
}

impl ProcessArgs {
    /// The single log to process (without --out-dir).
    fn job(&self) -> Result<Job> {
        let (Some(output), [input]) = (&self.output, self.input.as_slice()) else {
            bail!("several inputs need --out-dir DIR (and -o names a single output)");
        };
        Ok(Job {
            input: input.clone(),
            output: output.clone(),
            png_dir: self.png_dir.clone(),
            trajectory_out: self.trajectory_out.clone(),
        })
    }
}

/// Processes one log, with a progress bar if `bar`; warnings go to stderr after `label`.
fn process_log(args: &ProcessArgs, job: &Job, bar: bool, label: &str) -> Result<ProcessSummary> {
    let mut params = args.params()?;
    params.png_dir = job.png_dir.clone();
    params.trajectory_out = job.trajectory_out.clone();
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

fn print_process_summary(summary: &ProcessSummary, out: &OutputFlags) -> Result<()> {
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

fn run_process(args: ProcessArgs) -> Result<ExitCode> {
    bound_allocator();
    if args.out_dir.is_some() {
        return batch::run(&args);
    }
    let summary = process_log(&args, &args.job()?, true, "")?;
    print_process_summary(&summary, &args.out)?;
    Ok(ExitCode::SUCCESS)
}

/// Runs `convert`, `process` (of one log), `info` or `synth` as the command line `argv` (without the
/// program name) says, and returns the summary `--json` would print, instead of printing it.
/// Warnings go to stderr as on the command line. For callers in this process: the Python
/// package runs the very commands, parameters and defaults of the command line.
pub fn summary(argv: &[String]) -> Result<serde_json::Value> {
    let words = std::iter::once("scanmap".to_string()).chain(argv.iter().cloned());
    let cli = Cli::try_parse_from(words)?;
    Ok(match cli.command {
        Command::Convert(args) => serde_json::to_value(convert_sequence(&args)?)?,
        Command::Process(args) if args.out_dir.is_none() => {
            bound_allocator();
            serde_json::to_value(process_log(&args, &args.job()?, false, "")?)?
        }
        Command::Info(args) => serde_json::to_value(crate::source::info(&args.file)?)?,
        Command::Synth(args) => {
            serde_json::to_value(synthesize(&args.out_dir, &args.shape, true)?)?
        }
        _ => bail!("only convert, process of one log, info and synth return a summary"),
    })
}

fn run_info(args: InfoArgs) -> Result<ExitCode> {
    let info = crate::source::info(&args.file)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&info)?);
    } else {
        print!("{info}");
    }
    Ok(ExitCode::SUCCESS)
}

fn synthesize(dir: &Path, shape: &SynthShape, quiet: bool) -> Result<crate::synth::SynthSummary> {
    if shape.scans == 0 {
        bail!("--scans must be at least 1");
    }
    let params = shape.params();
    let bar = progress_bar(params.scans, quiet, "synth");
    let summary = write_sequence(dir, &params, &mut |done| bar.set_position(done as u64))
        .with_context(|| format!("cannot write the synthetic sequence to {}", dir.display()))?;
    bar.finish_and_clear();
    Ok(summary)
}

fn run_synth(args: SynthArgs) -> Result<ExitCode> {
    let summary = synthesize(&args.out_dir, &args.shape, args.out.quiet || args.out.json)?;
    if args.out.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else if !args.out.quiet {
        println!(
            "wrote {}: {} scans, {} points, {} objects (ground truth in {}/truth)",
            summary.dir.display(),
            summary.scans,
            summary.points,
            summary.objects,
            summary.dir.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// glibc's malloc raises its mmap threshold as large blocks are freed, and then keeps such
/// blocks on its heaps: the peak memory of `process` would creep up with the length of a log.
/// A fixed 1 MiB threshold (which turns the adjustment off) keeps big buffers in mappings of
/// their own, returned when freed; the per-scan buffers are reused instead of freed. Up to
/// 8 MiB of free heap is kept rather than returned and faulted in again page by page.
/// (`convert` holds no state across scans and keeps the defaults.)
fn bound_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets a tuning parameter; no allocation is in flight on another
    // thread here, before processing starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 8 << 20);
    }
}
