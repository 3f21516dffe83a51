//! One pass over the log, or two. Poses from TF, or from odometry without loop closure, are
//! final as they come: one pass writes everything. With loop closure asked for, the first pass
//! writes everything too until its first scan shows where the poses come from: from TF (in
//! `auto`) it goes on and is the only pass. From scan matching it only poses every cloud from
//! then on and keeps the poses; beside it, a writer reads the log on its own and writes every
//! output from those poses as they come, at a lower priority, so that it takes mostly what the
//! first pass leaves idle: a drive that never comes back is done when the writer is. Once a loop
//! closes, the writer is abandoned (its files are never put in place); after the first pass the
//! pose graph is solved, and a second pass reads the log again and writes everything from the
//! corrected poses. When a viewer watches, which must see the final poses only, or an output is
//! written directly (a device, a FIFO), the first pass only poses, into scratch files, and no
//! writer runs beside it.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use super::feed::{Feed, Frames};
use super::fixed_poses::{FirstPass, FixedPoses};
use super::pipeline::{Finished, Pass, Run};
use super::{Event, Observer, PoseMode, ProcessParams, ProcessSummary};
use crate::error::{Error, Result};
use crate::loops::{self, LoopSummary};
use crate::math::Isometry;
use crate::output::{AtomicFile, is_special};
use crate::source::Source;

/// Processes `reader` into `output` in one pass or two.
pub(super) fn run<'a>(
    reader: &Source,
    output: &Path,
    params: &'a ProcessParams,
    topic: String,
    observer: Option<&'a mut dyn Observer>,
    events: &mut dyn FnMut(Event),
    started: Instant,
) -> Result<ProcessSummary> {
    let closing = params.loops.is_some() && params.poses != PoseMode::Tf;
    let graph_out = params
        .pose_graph_out
        .as_deref()
        .map(AtomicFile::create)
        .transpose()?;
    if !closing {
        if let Some(file) = &graph_out {
            return Err(Error::Output {
                path: file.destination().to_path_buf(),
                message: "a pose graph needs poses from scan matching with loop closure".into(),
            });
        }
        let run = Run::start(reader, output, params, topic, observer, events, Pass::Only)?;
        let finished = read(reader, run, output, started, events, &|| false)?;
        return Ok(finished.summary.expect("a single pass writes"));
    }
    // A viewer must see the final poses only: it watches the second pass, and nothing
    // writes beside the first. Nor where an output is written directly (a device, a FIFO):
    // what an abandoned writer wrote there could not be taken back.
    let feed =
        (observer.is_none() && !writes_directly(output, params)).then(|| Arc::new(Feed::default()));
    // A first pass that only poses writes nothing where the outputs go.
    let scratch;
    let (first_output, first_params) = match &feed {
        Some(_) => (output, params),
        None => {
            let folder = tempfile::tempdir().map_err(|e| Error::io(std::env::temp_dir(), e))?;
            let log = folder.path().join("first-pass.mcap");
            scratch = (folder, log, params.posing_only());
            (scratch.1.as_path(), &scratch.2)
        }
    };
    let pass = Pass::First { feed: feed.clone() };
    let (finished, beside) = std::thread::scope(|scope| {
        let beside = feed.as_ref().map(|feed| {
            let (feed, topic, input) = (feed.clone(), topic.clone(), reader.path());
            scope.spawn(move || {
                let written = write_beside(input, output, params, topic, &feed, started);
                if written.is_err() {
                    feed.fail();
                }
                written
            })
        });
        let failed = || feed.as_ref().is_some_and(|f| f.failed());
        let first = Run::start(
            reader,
            first_output,
            first_params,
            topic.clone(),
            None,
            events,
            pass,
        )
        .and_then(|run| read(reader, run, first_output, started, events, &failed));
        // The writer stops (the first pass wrote everything, or failed), or goes on to the end
        // with every pose told.
        if let Some(feed) = &feed {
            match &first {
                Ok(Finished {
                    summary: None,
                    first: Some(f),
                    ..
                }) => feed.done(frames_of(f), f.odometry_counts),
                _ => feed.abandon(),
            }
        }
        let beside = beside.map(|b| b.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
        (first, beside)
    });
    // The writer's own failure stopped the first pass: it is the one to tell.
    let beside = match beside {
        Some(Err(e)) if feed.as_ref().is_some_and(|f| f.failed()) => return Err(e),
        beside => beside,
    };
    let Finished {
        summary: inline,
        first,
        loops,
        warnings,
    } = finished?;
    let first = first.expect("a first pass keeps its poses");
    let (corrected, loop_summary, graph) = match loops {
        Some(closer) => {
            let (corrected, summary, graph, warning) = closer.finish();
            if let Some(warning) = warning {
                events(Event::Warning(&warning));
            }
            (corrected, Some(summary), Some(graph))
        }
        None => (None, None, None),
    };
    let beside = match beside {
        // Finished before the pass closed a loop: the outputs are final, unless the pose
        // graph corrected them after all.
        Some(Ok(Some(mut summary))) if corrected.is_none() => {
            summary.warnings = merged(warnings.clone(), summary.warnings);
            Some(summary)
        }
        _ => None,
    };
    let mut summary = match inline.or(beside) {
        Some(summary) => summary,
        None => {
            let map_from_odom = corrected.as_ref().map(|c| c.map_from_odom.as_slice());
            let fixed = FixedPoses::new(first, map_from_odom);
            let lines = loop_summary
                .as_ref()
                .map(|s| closure_lines(s, &fixed.mapped_poses()))
                .unwrap_or_default();
            let pass = Pass::Second(Box::new(fixed), lines);
            let mut second_events = unseen(&warnings, events);
            let run = Run::start(
                reader,
                output,
                params,
                topic,
                observer,
                &mut second_events,
                pass,
            )?;
            let mut summary = read(reader, run, output, started, &mut second_events, &|| false)?
                .summary
                .expect("a second pass writes");
            summary.warnings = merged(warnings, summary.warnings);
            summary
        }
    };
    summary.seconds = started.elapsed().as_secs_f64();
    summary.scans_per_s = summary.scans as f64 / summary.seconds.max(1e-9);
    if let Some(file) = graph_out {
        match &graph {
            Some(graph) => write_graph(file, graph)?,
            None => {
                let warning = "no pose graph written: the poses came from TF".to_string();
                events(Event::Warning(&warning));
                summary.warnings.push(warning);
            }
        }
    }
    summary.loops = loop_summary;
    Ok(summary)
}

/// Whether any output of the run is written directly, not renamed into place.
fn writes_directly(output: &Path, params: &ProcessParams) -> bool {
    let files = [&params.trajectory_out, &params.octomap_out, &params.map_out];
    is_special(output) || files.into_iter().flatten().any(|p| is_special(p))
}

/// The writer beside the first pass: every output, from odometry's poses as the first pass
/// finds them, at a lower priority so that it takes mostly the time the first pass leaves
/// idle. It starts once the first pass hands over (`None` if it never does: the first pass
/// wrote everything itself); the first pass abandons it when a loop closes.
fn write_beside(
    input: &Path,
    output: &Path,
    params: &ProcessParams,
    topic: String,
    feed: &Arc<Feed>,
    started: Instant,
) -> Result<Option<ProcessSummary>> {
    if feed.wait_frames().is_none() {
        return Ok(None);
    }
    lower_priority();
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    // Its own pool, of threads as low in priority as this one, for the scans and chunks it
    // prepares; this thread is one of them.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads + 1)
        .thread_name(|i| format!("beside-{i}"))
        .build()
        .map_err(|e| Error::Output {
            path: output.to_path_buf(),
            message: format!("no threads for the writer: {e}"),
        })?;
    let deskews = params.poses != PoseMode::Tf && params.odometry.deskew;
    let fixed = FixedPoses::fed(feed.clone(), params.poses, deskews);
    let pass = Pass::Second(Box::new(fixed), Vec::new());
    let mut quiet = |_: Event| {};
    pool.install(|| {
        // Its own reader: a ROS 2 bag's database is read by one thread.
        let reader = &Source::open(input, params.strict)?;
        let run = Run::start(reader, output, params, topic, None, &mut quiet, pass)?;
        let finished = read(reader, run, output, started, &mut quiet, &|| {
            feed.abandoned()
        })?;
        Ok(Some(finished.summary.expect("a writing pass writes")))
    })
}

/// Puts this thread, and the threads it starts, at nice [`WRITER_NICE`]: beside the first
/// pass, whose poses it waits for, it gives way to it; beside another program's background
/// work (nice 19) it takes most of a core. (`SCHED_IDLE`, below every nice level, starved it
/// beside any other program.)
fn lower_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority on this thread's own id changes only its nice value; raising it
    // needs no privilege.
    unsafe {
        libc::setpriority(
            libc::PRIO_PROCESS,
            libc::gettid() as libc::id_t,
            WRITER_NICE,
        );
    }
}

/// The nice value of the writer beside the first pass: a weight a third of the first pass's
/// (nice 0), twenty times a nice-19 program's.
const WRITER_NICE: i32 = 5;

/// The frames a first pass posed in.
fn frames_of(first: &FirstPass) -> Frames {
    Frames {
        world: first.world.clone(),
        odom_frame: first.odom_frame.clone(),
        mode: first.mode,
        fixed_below: first.fixed_below.clone(),
    }
}

/// Reads the whole log through `run`, and finishes it; stops with [`Error::Interrupted`]
/// once `stop` says so.
fn read(
    reader: &Source,
    mut run: Run<'_>,
    output: &Path,
    started: Instant,
    events: &mut dyn FnMut(Event),
    stop: &dyn Fn() -> bool,
) -> Result<Finished> {
    let total = message_count(reader.summary(), run.cloud_topic());
    // One thread reads and decompresses the next chunk while this one writes: decompressing
    // point clouds is a large part of this thread's work otherwise. Each reader holds a chunk
    // more in memory, and the pool keeps both cores busy meanwhile.
    reader.for_each_read_ahead_of(None, 1, |event| {
        if stop() {
            return Err(Error::Interrupted);
        }
        let done = run.visit(event, events)?;
        events(Event::Progress { done, total });
        Ok(())
    })?;
    run.finish(output, started, events)
}

/// `events`, without the warnings `seen` already gave (each as often as it was given).
fn unseen<'e>(seen: &[String], events: &'e mut dyn FnMut(Event)) -> impl FnMut(Event) + 'e {
    let mut left: HashMap<String, usize> = HashMap::new();
    for w in seen {
        *left.entry(w.clone()).or_default() += 1;
    }
    move |event| {
        if let Event::Warning(w) = &event {
            if let Some(n) = left.get_mut(*w).filter(|n| **n > 0) {
                *n -= 1;
                return;
            }
        }
        events(event)
    }
}

/// The first pass's warnings, then the second's that the first did not give.
fn merged(first: Vec<String>, second: Vec<String>) -> Vec<String> {
    let mut left: HashMap<&str, usize> = HashMap::new();
    for w in &first {
        *left.entry(w).or_default() += 1;
    }
    let new: Vec<String> = second
        .into_iter()
        .filter(|w| match left.get_mut(w.as_str()) {
            Some(n) if *n > 0 => {
                *n -= 1;
                false
            }
            _ => true,
        })
        .collect();
    first.into_iter().chain(new).collect()
}

/// The line of each accepted closure, between the corrected positions of its two scans.
fn closure_lines(summary: &LoopSummary, poses: &[Isometry]) -> Vec<[[f64; 3]; 2]> {
    summary
        .loop_closures
        .iter()
        .filter_map(|c| {
            let at = |s: usize| poses.get(s).map(|p| p.translation.vector.into());
            Some([at(c.scans[0])?, at(c.scans[1])?])
        })
        .collect()
}

/// Writes the pose graph to `file` and puts it in place.
fn write_graph(file: AtomicFile, graph: &loops::graph::PoseGraph) -> Result<()> {
    let mut writer = file.writer()?;
    loops::g2o::write(&mut writer, graph)
        .and_then(|()| writer.flush())
        .map_err(|e| Error::io(file.destination(), e))?;
    drop(writer);
    file.commit()
}

/// The messages on `topic`, from the log's statistics (0 if it has none).
fn message_count(summary: &mcap::Summary, topic: &str) -> usize {
    let Some(stats) = &summary.stats else {
        return 0;
    };
    summary
        .channels
        .values()
        .filter(|c| c.topic == topic)
        .map(|c| {
            stats
                .channel_message_counts
                .get(&c.id)
                .copied()
                .unwrap_or(0)
        })
        .sum::<u64>() as usize
}
