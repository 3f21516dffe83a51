//! Command-line arguments and what each subcommand prints.

mod batch;

pub use batch::output_name;
mod demo;
mod evaluate;
mod process;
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
use crate::scan_folder::{self, ScanFolder, ScanFolderOptions};
use crate::synth::{LidarParams, Route, SynthParams, write_sequence};
use process::ProcessArgs;

/// LiDAR logs into MCAP, and maps out of them.
#[derive(Debug, Parser)]
#[command(version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Convert a dataset into a ROS 2 MCAP log: a KITTI odometry sequence, a KITTI raw drive, or
    /// a folder of PCD or PLY scans.
    Convert(ConvertArgs),
    /// Summarise a log (MCAP, ROS 1 .bag, ROS 2 bag): profile, time range, channels,
    /// compression.
    Info(InfoArgs),
    /// Map a log (ROS 2 or ROS 1 MCAP, ROS 1 .bag, ROS 2 bag): registered clouds, occupancy
    /// grids, windows, a map, a trajectory, a 3D map; poses from TF or scan matching, with
    /// loop closure.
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
struct InfoArgs {
    /// The log: an MCAP file (ROS 2 or ROS 1), a ROS 1 bag (.bag), or a ROS 2 bag (its folder, its
    /// metadata.yaml or one .db3).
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
    /// The route: a curving street, laps of a city block (loop), or a straight street whose
    /// blocks repeat every 60 m (aliased).
    #[arg(long, value_enum, default_value_t = Route::Street)]
    route: Route,
    /// With `--route loop`: drive this many laps (the scan count follows from it, in place of
    /// `--scans`).
    #[arg(long, value_parser = positive_laps)]
    laps: Option<f64>,
}

/// A lap count: positive, finite and not absurd.
fn positive_laps(text: &str) -> std::result::Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 100.0 => Ok(v),
        _ => Err(format!("{text:?} is not a lap count between 0 and 100")),
    }
}

/// A finite number, for flags where NaN or infinity mean nothing.
fn finite(text: &str) -> std::result::Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("{text:?} is not a finite number")),
    }
}

impl SynthShape {
    fn params(&self) -> Result<SynthParams> {
        let defaults = SynthParams::default();
        let scans = match (self.laps, self.route.lap_length()) {
            (None, _) => self.scans,
            (Some(laps), Some(lap)) => {
                (laps * lap / (defaults.speed / defaults.rate_hz)).ceil() as usize + 1
            }
            (Some(_), None) => bail!("--laps is for --route loop"),
        };
        Ok(SynthParams {
            scans,
            route: self.route,
            seed: self.seed,
            lidar: LidarParams {
                beams: self.beams as usize,
                azimuth_steps: self.azimuth_steps as usize,
                ..LidarParams::default()
            },
            turn_rate_deg_s: self.turn_rate,
            motion_distortion: self.motion_distortion,
            ..defaults
        })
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

/// `scanmap process`: one log, or a batch with `--out-dir`.
fn run_process(args: process::ProcessArgs) -> Result<ExitCode> {
    process::bound_allocator();
    if args.out_dir.is_some() {
        return batch::run(&args);
    }
    let summary = process::process_log(&args, &args.job()?, true, "")?;
    process::print_process_summary(&summary, &args.out)?;
    Ok(ExitCode::SUCCESS)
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
    // The output may go in the dataset's folder, but replace none of its files.
    let mut reads = crate::output::Reads::files_under(&args.sequence, 2);
    reads
        .files
        .extend(args.poses.iter().chain(&args.times).cloned());
    reads.refuse(&args.output)?;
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

/// Runs `convert`, `process` (of one log), `info` or `synth` as the command line `argv` (without
/// the program name) says, and returns the summary `--json` would print, instead of printing it.
/// Warnings go to stderr as on the command line. For callers in this process: the Python package
/// runs the very commands, parameters and defaults of the command line.
pub fn summary(argv: &[String]) -> Result<serde_json::Value> {
    let words = std::iter::once("scanmap".to_string()).chain(argv.iter().cloned());
    let cli = Cli::try_parse_from(words)?;
    Ok(match cli.command {
        Command::Convert(args) => serde_json::to_value(convert_sequence(&args)?)?,
        Command::Process(args) if args.out_dir.is_none() => {
            process::bound_allocator();
            serde_json::to_value(process::process_log(&args, &args.job()?, false, "")?)?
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
    let params = shape.params()?;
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
