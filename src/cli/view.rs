//! The Rerun side of the command line: `scanmap view`, and `process --rerun`. Without the
//! `rerun` feature each says how to get it.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use super::OutputFlags;

/// How to build scanmap with Rerun, for the commands that need it.
#[cfg(not(feature = "rerun"))]
const NO_RERUN: &str = "this scanmap was built without Rerun; build it with the `rerun` feature \
                        (on by default): cargo build --release --features rerun";

#[derive(Debug, Args)]
pub(super) struct ViewArgs {
    /// The log, converted or processed: an MCAP file (ROS 2 or ROS 1), a ROS 1 bag (.bag), or a ROS
    /// 2 bag (its folder, its metadata.yaml or one .db3).
    file: PathBuf,
    /// Write the recording to this .rrd file (open it with `rerun FILE.rrd`).
    #[arg(long, conflicts_with_all = ["spawn", "connect"])]
    save: Option<PathBuf>,
    /// Start the viewer (`rerun` on PATH, from `pip install rerun-sdk==0.36.3`). The default.
    #[arg(long)]
    spawn: bool,
    /// Stream to a running viewer (default URL rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, num_args = 0..=1, default_missing_value = "", conflicts_with = "spawn")]
    connect: Option<String>,
    /// Show at most N points of each scan (evenly spaced). Only the display is decimated.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    max_points: Option<u64>,
    /// Do not show the 3D map's voxels (/scanmap/octomap, from process --map-3d).
    #[arg(long)]
    no_voxels: bool,
    /// The PointCloud2 topic (default: the log's only one).
    #[arg(long)]
    cloud_topic: Option<String>,
    /// The fixed frame (default: world, or the root of the TF tree).
    #[arg(long)]
    world_frame: Option<String>,
    #[command(flatten)]
    out: OutputFlags,
}

#[cfg(feature = "rerun")]
pub(super) use with_rerun::*;

#[cfg(feature = "rerun")]
mod with_rerun {
    use crate::viz::{LoggerParams, SceneLogger, Sink, ViewParams, view};
    use anyhow::Context;

    use super::*;

    /// A `--rerun` target: `save:OUT.rrd`, `spawn`, `connect` or `connect:URL`.
    pub(in crate::cli) fn parse_sink(target: &str) -> Result<Sink> {
        target
            .parse::<Sink>()
            .map_err(|e| anyhow::anyhow!("--rerun: {e}"))
    }

    /// A recording for `process --rerun`.
    pub(in crate::cli) fn scene_logger(target: &str) -> Result<SceneLogger> {
        let sink = parse_sink(target)?;
        SceneLogger::new(&sink, LoggerParams::default())
            .with_context(|| format!("cannot start the Rerun recording ({target})"))
    }

    pub(in crate::cli) fn run_view(args: ViewArgs) -> Result<ExitCode> {
        let sink = match (&args.save, &args.connect) {
            (Some(path), _) => Sink::Save(path.clone()),
            (None, Some(url)) if url.is_empty() => Sink::Connect(None),
            (None, Some(url)) => Sink::Connect(Some(url.clone())),
            (None, None) => Sink::Spawn,
        };
        let params = ViewParams {
            cloud_topic: args.cloud_topic.clone(),
            world_frame: args.world_frame.clone(),
            logger: LoggerParams {
                max_points: args.max_points.map(|n| n as usize),
                voxels: !args.no_voxels,
            },
        };
        let mut warnings = crate::cli::warnings::Warnings::default();
        let shown = view(&args.file, &sink, &params, &mut |w| {
            for line in warnings.lines("", w) {
                eprintln!("{line}");
            }
        });
        if let Some(line) = warnings.finish("", shown.is_ok()) {
            eprintln!("{line}");
        }
        let summary = shown.with_context(|| format!("cannot show {}", args.file.display()))?;
        if args.out.json {
            println!("{}", serde_json::to_string_pretty(&summary)?);
        } else if !args.out.quiet {
            let place = summary.output.as_ref().map_or_else(
                || "to the viewer".to_string(),
                |p| format!("to {}", p.display()),
            );
            println!(
                "logged {} scans ({} points{}) of {} {place} in {:.2} s{}",
                summary.scans,
                summary.points,
                if summary.processed {
                    format!(", {} grids", summary.grids)
                } else {
                    String::new()
                },
                summary.input.display(),
                summary.seconds,
                if summary.processed {
                    ""
                } else {
                    "; no grids in a converted log: run `scanmap process` (or `process --rerun`)"
                },
            );
            if let Some(path) = &summary.output {
                println!("open it with: rerun {}", path.display());
            }
        }
        Ok(ExitCode::SUCCESS)
    }
}

#[cfg(not(feature = "rerun"))]
pub(super) fn run_view(_args: ViewArgs) -> Result<ExitCode> {
    anyhow::bail!("scanmap view: {NO_RERUN}")
}

/// `process --rerun` without Rerun: the reason.
#[cfg(not(feature = "rerun"))]
pub(super) fn no_rerun() -> anyhow::Error {
    anyhow::anyhow!("--rerun: {NO_RERUN}")
}
