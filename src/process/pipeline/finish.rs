//! How a run ends: the clouds still waiting mapped, the scans in flight finished, the last map,
//! voxels and pictures written and the log closed; or, in a first pass of two, only the poses
//! kept.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use super::super::feed::FirstPose;
use super::super::{Event, OdometrySummary, ProcessSummary};
use super::{Finished, PoseMode, Run};
use crate::error::{Error, Result};

impl Run<'_> {
    /// Keeps a cloud's pose (or why it has none; `None` if it was malformed) for a second pass.
    pub(super) fn remember(
        &mut self,
        index: usize,
        pose: Option<std::result::Result<FirstPose, String>>,
    ) {
        if let Some(feed) = &self.feed {
            feed.pose(index, pose.clone());
        }
        if let Some(first) = &mut self.first {
            if first.poses.len() <= index {
                first.poses.resize(index + 1, None);
            }
            first.poses[index] = pose;
        }
    }

    /// Maps every cloud still waiting, finishes every scan, publishes the last map, the rest
    /// of the voxel cloud and the final pictures, and finishes the log; in a first pass of
    /// two, only poses the clouds still waiting.
    pub fn finish(
        mut self,
        output: &Path,
        started: Instant,
        events: &mut dyn FnMut(Event),
    ) -> Result<Finished> {
        self.drain(true, events)?;
        let loops = self.poses.take_loops();
        let first = self.first.take().map(|mut first| {
            first.world = self.poses.world_name().to_string();
            first.odom_frame = self.poses.odom_frame().map(str::to_string);
            first.mode = self.poses.mode();
            first.odometry_counts = self.poses.odometry_counts();
            first
        });
        if !self.writing {
            return Ok(Finished {
                summary: None,
                first,
                loops,
                warnings: self.warnings,
            });
        }
        let summary = self.write_rest(output, started)?;
        Ok(Finished {
            summary: Some(summary),
            first,
            loops,
            warnings: Vec::new(),
        })
    }

    /// [`finish`](Self::finish) of a run that writes.
    fn write_rest(mut self, output: &Path, started: Instant) -> Result<ProcessSummary> {
        // The voxel thread gathers the rest of its cloud, asked for once every scan is on its
        // way, while this thread finishes the scans in flight.
        let dispatched = self.counts.scans + self.in_flight.len();
        if dispatched > 0 {
            self.voxels
                .request_points(dispatched)
                .map_err(|_| self.voxels_stopped())?;
        }
        while !self.in_flight.is_empty() {
            self.finish_scan()?;
        }
        let world = self.poses.world_name().to_string();
        if let Some(at) = self.last_scan.take() {
            let mut tree = None;
            if self.map_published_at != self.counts.scans {
                tree = self.publish_map(&at, &world)?;
            }
            let rest = self.voxels.points().map_err(|_| self.voxels_stopped())?;
            self.out.map_points(&at, &world, &rest)?;
            self.out.final_pictures(self.mapper.map())?;
            if let (Some(file), Some(map3d)) = (self.octomap_out.take(), &self.map3d) {
                tree.unwrap_or_else(|| map3d.stream()).commit_bt(file)?;
            }
            self.out.finish_map_file(&world)?;
            if !self.closure_lines.is_empty() {
                self.out.loop_closures(&at, &world, &self.closure_lines)?;
            }
        }
        let c = &self.counts;
        if c.scans == 0 {
            return Err(Error::Log {
                path: self.input.clone(),
                message: if c.clouds == 0 {
                    format!("no messages on {}", self.cloud_topic)
                } else {
                    let hint = if c.unposed == c.clouds && self.params.poses == PoseMode::Tf {
                        " (--poses odometry, or auto, the default, poses the scans without TF)"
                    } else {
                        ""
                    };
                    format!(
                        "every cloud on {} failed ({} malformed, {} without a pose); nothing \
                         written{hint}",
                        self.cloud_topic, c.malformed, c.unposed
                    )
                },
            });
        }
        let added = self.out.added;
        let (output_bytes, pictures, png_dir) = self.out.finish()?;
        if let Some((file, mut writer)) = self.trajectory_out {
            writer.flush().map_err(|e| Error::io(file.path(), e))?;
            drop(writer);
            file.commit()?;
        }
        let seconds = started.elapsed().as_secs_f64();
        Ok(ProcessSummary {
            input: self.input,
            output: output.into(),
            cloud_topic: self.cloud_topic,
            world_frame: world,
            poses: self.poses.mode(),
            odometry: self
                .poses
                .odometry_counts()
                .map(|(predicted, degenerate, secs)| OdometrySummary {
                    predicted,
                    degenerate,
                    seconds: secs,
                    scans_per_s: c.scans as f64 / secs.max(1e-9),
                }),
            loops: None,
            map3d: self.map3d.as_ref().map(|m| m.summary()),
            method: self.params.mapper.method,
            clouds: c.clouds,
            scans: c.scans,
            malformed: c.malformed,
            unposed: c.unposed,
            points: c.points,
            copied: self.passthrough.copied,
            added,
            output_bytes,
            png_dir,
            pictures,
            seconds,
            scans_per_s: c.scans as f64 / seconds.max(1e-9),
            warnings: self.warnings,
        })
    }
}
