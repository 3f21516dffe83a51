//! `scanmap process A.mcap B.mcap … --out-dir DIR [--jobs N]`: a batch of logs, N at a time.
//! One bad log does not stop the others; each gets a line saying how it went, and the exit
//! status says whether any failed.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result, bail};

use super::process::{Job, ProcessArgs, process_log};

/// How one log of the batch went.
#[derive(Debug, serde::Serialize)]
struct Outcome {
    input: PathBuf,
    output: PathBuf,
    ok: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    summary: Option<crate::process::ProcessSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// The name of `input`'s output: its own for an MCAP file, else `<name>.mcap` (a `.bag` or a
/// `.db3` without its extension, a ROS 2 bag by its folder's name).
pub fn output_name(input: &std::path::Path) -> Option<std::ffi::OsString> {
    let name = input.file_name()?;
    if input.is_dir() {
        let mut out = name.to_owned();
        out.push(".mcap");
        return Some(out);
    }
    if name == "metadata.yaml" {
        let folder = input.canonicalize().ok()?;
        return output_name(folder.parent()?);
    }
    Some(
        std::path::Path::new(name)
            .with_extension("mcap")
            .into_os_string(),
    )
}

/// The jobs of a batch: each input's output in `out_dir` under [`output_name`] (and its
/// pictures in `PNG_DIR/<stem>/`). Refused before anything runs: two inputs with one name, or
/// an output that would replace its input.
fn jobs(args: &ProcessArgs, out_dir: &std::path::Path) -> Result<Vec<Job>> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create --out-dir {}", out_dir.display()))?;
    let mut names = BTreeMap::new();
    let mut jobs = Vec::new();
    for input in &args.input {
        let Some(name) = output_name(input) else {
            bail!("{}: not a file name", input.display());
        };
        let name = name.as_os_str();
        if let Some(other) = names.insert(name.to_owned(), input.clone()) {
            bail!(
                "{} and {} would both be written to {}",
                other.display(),
                input.display(),
                out_dir.join(name).display()
            );
        }
        let output = out_dir.join(name);
        let stem = std::path::Path::new(name).file_stem().unwrap_or(name);
        jobs.push(Job {
            input: input.clone(),
            output,
            png_dir: args.png_dir.as_ref().map(|d| d.join(stem)),
            trajectory_out: (args.trajectory_out.as_ref())
                .map(|d| d.join(format!("{}.txt", stem.to_string_lossy()))),
            pose_graph_out: (args.pose_graph_out.as_ref())
                .map(|d| d.join(format!("{}.g2o", stem.to_string_lossy()))),
            octomap_out: (args.octomap_out.as_ref())
                .map(|d| d.join(format!("{}.bt", stem.to_string_lossy()))),
            map_out: (args.map_out.as_ref())
                .map(|d| d.join(format!("{}.ply", stem.to_string_lossy()))),
        });
    }
    for (dir, flag) in [
        (&args.png_dir, "--png-dir"),
        (&args.trajectory_out, "--trajectory-out"),
        (&args.pose_graph_out, "--pose-graph-out"),
        (&args.octomap_out, "--octomap-out"),
        (&args.map_out, "--map-out"),
    ] {
        if let Some(dir) = dir {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {flag} {}", dir.display()))?;
        }
    }
    for job in &jobs {
        let outputs = [
            &job.png_dir,
            &job.trajectory_out,
            &job.pose_graph_out,
            &job.octomap_out,
        ];
        let others = outputs.into_iter().chain([&job.map_out]).flatten();
        crate::source::reads(&job.input).refuse_all(
            std::iter::once(&job.output)
                .chain(others)
                .map(PathBuf::as_path),
        )?;
    }
    Ok(jobs)
}

/// Runs the batch.
pub(super) fn run(args: &ProcessArgs) -> Result<ExitCode> {
    let out_dir = args.out_dir.as_deref().expect("a batch has --out-dir");
    if args.rerun.is_some() {
        bail!("--rerun shows one log; a batch has several (process them one by one to watch)");
    }
    let jobs = jobs(args, out_dir)?;
    let next = AtomicUsize::new(0);
    let outcomes: Mutex<Vec<(usize, Outcome)>> = Mutex::new(Vec::new());
    let workers = (args.jobs as usize).clamp(1, jobs.len().max(1));
    let (quiet, json) = (args.out.quiet, args.out.json);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(k) else { break };
                    let label = format!("{}: ", job.input.display());
                    let result = process_log(args, job, false, &label);
                    let outcome = Outcome {
                        input: job.input.clone(),
                        output: job.output.clone(),
                        ok: result.is_ok(),
                        error: result.as_ref().err().map(|e| format!("{e:#}")),
                        summary: result.ok(),
                    };
                    match (&outcome.summary, &outcome.error) {
                        (Some(s), _) if !quiet && !json => println!(
                            "ok      {} -> {}: {} of {} clouds mapped, {:.1} MB in {:.2} s",
                            s.input.display(),
                            s.output.display(),
                            s.scans,
                            s.clouds,
                            s.output_bytes as f64 / 1e6,
                            s.seconds
                        ),
                        (_, Some(e)) if !json => {
                            eprintln!("FAILED  {}: {e}", outcome.input.display())
                        }
                        _ => {}
                    }
                    outcomes
                        .lock()
                        .expect("no worker panics")
                        .push((k, outcome));
                }
            });
        }
    });
    let mut outcomes = outcomes.into_inner().expect("no worker panics");
    outcomes.sort_by_key(|(k, _)| *k);
    let failed = outcomes.iter().filter(|(_, o)| !o.ok).count();
    if json {
        let list: Vec<&Outcome> = outcomes.iter().map(|(_, o)| o).collect();
        println!("{}", serde_json::to_string_pretty(&list)?);
    } else if !quiet || failed > 0 {
        println!(
            "{} of {} logs processed into {}{}",
            outcomes.len() - failed,
            outcomes.len(),
            out_dir.display(),
            if failed > 0 {
                format!("; {failed} failed")
            } else {
                String::new()
            }
        );
    }
    Ok(if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
