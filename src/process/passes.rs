//! One pass over the log, or two. Poses from TF, or from odometry without loop closure, are
//! final as they come: one pass writes everything. With loop closure, the first pass poses
//! every cloud and keeps the poses; it writes the outputs too, as long as no loop has closed,
//! so that a drive that never comes back costs one pass. Once a loop closes (or when a viewer
//! watches, which must see the final poses only), the first pass only poses, the pose graph is
//! solved after it, and a second pass reads the log again and writes everything from the
//! corrected poses.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use super::fixed_poses::FixedPoses;
use super::pipeline::{Finished, Pass, Run};
use super::{Event, Observer, PoseMode, ProcessParams, ProcessSummary};
use crate::error::{Error, Result};
use crate::loops::{self, LoopSummary};
use crate::math::Isometry;
use crate::output::AtomicFile;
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
        let finished = read(reader, run, output, started, events)?;
        return Ok(finished.summary.expect("a single pass writes"));
    }
    let writing = observer.is_none();
    let (watching_first, watching_second) = if writing {
        (observer, None)
    } else {
        (None, observer)
    };
    let pass = Pass::First { writing };
    let run = Run::start(
        reader,
        output,
        params,
        topic.clone(),
        watching_first,
        events,
        pass,
    )?;
    let finished = read(reader, run, output, started, events)?;
    let Finished {
        summary,
        first,
        loops,
        warnings,
    } = finished;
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
    let mut summary = match summary {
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
                watching_second,
                &mut second_events,
                pass,
            )?;
            let mut summary = read(reader, run, output, started, &mut second_events)?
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

/// Reads the whole log through `run`, and finishes it.
fn read(
    reader: &Source,
    mut run: Run<'_>,
    output: &Path,
    started: Instant,
    events: &mut dyn FnMut(Event),
) -> Result<Finished> {
    let total = message_count(reader.summary(), run.cloud_topic());
    // One thread reads and decompresses the next chunk while this one writes: decompressing
    // point clouds is a large part of this thread's work otherwise. Each reader holds a chunk
    // more in memory, and the pool keeps both cores busy meanwhile.
    reader.for_each_read_ahead_of(None, 1, |event| {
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
