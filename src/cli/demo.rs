//! `scanmap demo`: a generated drive, converted, processed with pictures and a Rerun
//! recording, and where everything is.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::process::Method;
use anyhow::{Context, Result, bail};
use clap::Args;

use super::process::{ProcessArgs, print_process_summary, process_log};
use super::*;
use crate::odometry::OdometryParams;
use crate::process::PoseMode;
use crate::trajectory::TrajectoryFormat;

#[derive(Debug, Args)]
pub(super) struct DemoArgs {
    /// Folder for everything the demo makes.
    #[arg(long, default_value = "scanmap-demo")]
    out: PathBuf,
    #[command(flatten)]
    shape: SynthShape,
}

pub(super) fn run_demo(args: DemoArgs) -> Result<ExitCode> {
    if args.shape.scans == 0 {
        bail!("--scans must be at least 1");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let seq_dir = args.out.join("sequence");
    let synth = synthesize(&seq_dir, &args.shape, false)?;
    println!(
        "1. generated {} scans ({} points) in {}",
        synth.scans,
        synth.points,
        seq_dir.display()
    );

    let log = args.out.join("demo.mcap");
    let default_log = || LogFlags {
        compression: Compression::Zstd,
        compression_level: None,
        chunk_size: WriterParams::default().chunk_size,
    };
    let convert_args = ConvertArgs {
        sequence: seq_dir,
        output: log.clone(),
        format: None,
        poses: None,
        times: None,
        rate: None,
        start_time: None,
        log: default_log(),
        out: OutputFlags {
            quiet: false,
            json: false,
        },
    };
    let summary = convert_sequence(&convert_args)?;
    print!("2. ");
    print_convert_summary(&summary, &convert_args.out)?;

    let processed = args.out.join("demo-processed.mcap");
    let pictures = args.out.join("pictures");
    let octomap = args.out.join("demo-map.bt");
    let map_cloud = args.out.join("demo-map.ply");
    if pictures.exists() {
        std::fs::remove_dir_all(&pictures)
            .with_context(|| format!("cannot clear {}", pictures.display()))?;
    }
    let process_args = ProcessArgs {
        input: vec![log.clone()],
        output: Some(processed.clone()),
        out_dir: None,
        jobs: 1,
        cloud_topic: None,
        world_frame: None,
        poses: PoseMode::Auto,
        odometry_voxel: OdometryParams::default().voxel,
        max_range: OdometryParams::default().max_range,
        min_range: OdometryParams::default().min_range,
        no_deskew: false,
        no_loop_closure: false,
        pose_graph_out: None,
        resolution: 0.2,
        extent: 80.0,
        windows: vec![5, 10, 15],
        method: Method::Raycast,
        map_every: 10,
        voxel: 0.2,
        png_dir: Some(pictures.clone()),
        map_3d: true,
        voxel_3d: None,
        range_3d: None,
        octomap_out: Some(octomap.clone()),
        map_out: Some(map_cloud.clone()),
        strict: false,
        trajectory_out: None,
        trajectory_format: TrajectoryFormat::Tum,
        rerun: cfg!(feature = "rerun")
            .then(|| format!("save:{}", args.out.join("demo.rrd").display())),
        log: default_log(),
        out: OutputFlags {
            quiet: false,
            json: false,
        },
    };
    let summary = process_log(&process_args, &process_args.job()?, true, "")?;
    print!("3. ");
    print_process_summary(&summary, &process_args.out)?;

    println!();
    println!("The map:         {}", pictures.join("map.png").display());
    println!(
        "For nav2:        {} + map.pgm",
        pictures.join("map.yaml").display()
    );
    println!(
        "The cloud, top:  {}",
        pictures.join("map_points_top.png").display()
    );
    println!("Every grid:      {}/grid_*.png", pictures.display());
    println!(
        "The 3D map:      {} (octovis, octomap_server)",
        octomap.display()
    );
    println!(
        "The map cloud:   {} (CloudCompare, Open3D)",
        map_cloud.display()
    );
    println!(
        "Open the logs in Foxglove (File > Open local file), or with Rerun: rerun {}",
        processed.display()
    );
    println!("Inspect them:    scanmap info {}", processed.display());
    if cfg!(feature = "rerun") {
        println!(
            "Scrub through it: rerun {}   (pip install rerun-sdk==0.36.3)",
            args.out.join("demo.rrd").display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
