//! `scanmap evaluate TRUTH ESTIMATE`: how far an estimated trajectory is from the truth, as
//! the KITTI devkit measures it (relative errors over segments), and the absolute error after
//! a rigid alignment.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::evaluate;
use crate::math::Isometry;
use crate::trajectory;
use anyhow::{Context, Result, bail};
use clap::Args;

#[derive(Debug, Args)]
pub(super) struct EvaluateArgs {
    /// The true trajectory: TUM (stamp x y z qx qy qz qw) or KITTI (3x4 [R|t] a line).
    truth: PathBuf,
    /// The estimate, in either layout. Poses are paired by stamp when both files have them
    /// (within 10 ms), else line by line.
    estimate: PathBuf,
    /// Segment lengths in metres, comma-separated (default: 100…800 for drives longer than
    /// 800 m, else eight steps up to 80% of the path).
    #[arg(long, value_delimiter = ',')]
    lengths: Option<Vec<f64>>,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// What `evaluate` found.
#[derive(Debug, serde::Serialize)]
struct Evaluation {
    poses: usize,
    path_m: f64,
    lengths_m: Vec<f64>,
    segments: usize,
    /// Mean relative translation error, percent.
    translation_pct: Option<f64>,
    /// Mean relative rotation error, degrees per 100 m.
    rotation_deg_per_100m: Option<f64>,
    /// RMSE of positions after a rigid alignment, m.
    ate_m: f64,
}

pub(super) fn run_evaluate(args: EvaluateArgs) -> Result<ExitCode> {
    let truth = trajectory::read(&args.truth)?;
    let estimate = trajectory::read(&args.estimate)?;
    let pairs = evaluate::pair_up(
        truth.stamps.as_deref(),
        estimate.stamps.as_deref(),
        truth.poses.len(),
        estimate.poses.len(),
        0.01,
    )
    .map_err(anyhow::Error::msg)
    .with_context(|| {
        format!(
            "cannot pair {} with {}",
            args.truth.display(),
            args.estimate.display()
        )
    })?;
    if pairs.len() < 2 {
        bail!(
            "{} and {} share {} poses; at least 2 are needed",
            args.truth.display(),
            args.estimate.display(),
            pairs.len()
        );
    }
    let t: Vec<Isometry> = pairs.iter().map(|(i, _)| truth.poses[*i]).collect();
    let e: Vec<Isometry> = pairs.iter().map(|(_, j)| estimate.poses[*j]).collect();
    let path = *evaluate::path_lengths(&t)
        .last()
        .expect("two poses or more");
    let lengths = match args.lengths {
        Some(l) if l.iter().any(|v| !(v.is_finite() && *v > 0.0)) => {
            bail!("--lengths takes positive numbers of metres")
        }
        Some(l) => l,
        None => evaluate::lengths_for(path).to_vec(),
    };
    let segments = evaluate::segment_errors(&t, &e, &lengths).len();
    let relative = evaluate::relative_error(&t, &e, &lengths);
    let result = Evaluation {
        poses: pairs.len(),
        path_m: path,
        lengths_m: lengths,
        segments,
        translation_pct: relative.map(|r| r.0 * 100.0),
        rotation_deg_per_100m: relative.map(|r| r.1.to_degrees() * 100.0),
        ate_m: evaluate::absolute_error(&t, &e),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{} poses, {:.1} m of path, {} segments of {}",
        result.poses,
        result.path_m,
        result.segments,
        result
            .lengths_m
            .iter()
            .map(|l| format!("{l:.0}"))
            .collect::<Vec<_>>()
            .join(", ")
            + " m"
    );
    match (result.translation_pct, result.rotation_deg_per_100m) {
        (Some(t), Some(r)) => println!("relative error: {t:.3}% translation, {r:.4} deg/100 m"),
        _ => println!("relative error: none (the path is shorter than every length)"),
    }
    println!(
        "absolute error after alignment (RMSE): {:.3} m",
        result.ate_m
    );
    Ok(ExitCode::SUCCESS)
}
