//! The run: clouds in, waiting for their pose, prepared on the pool up to [`IN_FLIGHT`] scans
//! ahead, then taken in order by the map, the windows, the voxel map and the trajectory, and
//! written.

use std::collections::VecDeque;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, sync_channel};

use super::feed::{Feed, FirstPose, Frames};
use super::fixed_poses::{FirstPass, FixedPoses};
use super::odometry_poses::Matched;
use super::outputs::{Outputs, ScanTime};
use super::passthrough::Passthrough;
use super::pictures::PictureDir;
use super::poses::{PoseMode, PoseSource, Posed};
use super::prepare::{Buffers, Encoding, IN_FLIGHT, Pending, Prepared, ToVoxels, prepare};
use super::tf_poses::Waiting;
use super::voxel_worker::{VoxelParams, VoxelWorker};

mod finish;
use super::{Event, Observer, ProcessParams, ProcessSummary};
use crate::cloud_file::CloudWriter;
use crate::error::{Error, Result};
use crate::grid::mapper::Mapper;
use crate::input;
use crate::map3d::Map3d;
use crate::math::Isometry;
use crate::mcap_io::{InputMessage, LogEvent, LogWriter, WriterParams};
use crate::names;
use crate::octomap::Stream;
use crate::output::{AtomicFile, Writeback};
use crate::profile::Profile;
use crate::ros2::{Header, PoseStamped};
use crate::source::Source;
use crate::trajectory;

/// A posed scan on its way through the thread pool.
struct InFlight {
    at: ScanTime,
    world: String,
    world_from_sensor: Isometry,
    /// For the first scan, the frames fixed below the sensor, for the observer.
    fixed: Option<(String, Vec<(String, Isometry)>)>,
    /// The cloud's frame and, when scan matching posed it, what its Odometry message needs.
    matched: Option<(String, Matched)>,
    /// `map_from_odom`, when the world frame is a corrected `map` above `odom`.
    map_from_odom: Option<Isometry>,
    prepared: Receiver<Prepared>,
}

/// Which pass over the log a run is.
pub(super) enum Pass {
    /// The only one: poses from TF, or odometry without loop closure.
    Only,
    /// The first of two: every pose is kept for a second pass. With `feed`, the pass writes
    /// the outputs itself until its first scan shows where poses come from: when no loop can
    /// close (TF), it goes on writing and is the only pass; when scan matching closes loops,
    /// it only poses from then on, and tells every pose to `feed`, the writer beside it,
    /// until a loop closes. Without `feed` (a viewer watches the second pass), it only poses.
    First { feed: Option<Arc<Feed>> },
    /// The second: the first pass's poses, corrected, and the lines of the closures to draw.
    Second(Box<FixedPoses>, Vec<[[f64; 3]; 2]>),
}

/// How a run ended: its summary if it wrote the outputs, and what the first pass of two
/// found.
pub(super) struct Finished {
    pub summary: Option<ProcessSummary>,
    pub first: Option<FirstPass>,
    pub loops: Option<crate::loops::LoopCloser>,
    /// The warnings of a run that did not write (a written one has them in its summary).
    pub warnings: Vec<String>,
}

/// How the clouds fared.
#[derive(Debug, Default)]
struct Counts {
    clouds: usize,
    scans: usize,
    malformed: usize,
    unposed: usize,
    points: u64,
}

/// The whole run's state.
pub(super) struct Run<'p> {
    params: &'p ProcessParams,
    input: PathBuf,
    cloud_topic: String,
    passthrough: Passthrough,
    out: Outputs<'p>,
    poses: PoseSource,
    pending: VecDeque<Pending>,
    in_flight: VecDeque<InFlight>,
    buffers: Buffers,
    mapper: Mapper,
    /// The 3D occupancy map, when one is built.
    map3d: Option<Map3d>,
    voxels: VoxelWorker,
    trajectory: Vec<PoseStamped>,
    counts: Counts,
    warnings: Vec<String>,
    last_log_time: u64,
    map_published_at: usize,
    last_scan: Option<ScanTime>,
    /// `--trajectory-out`, written a scan at a time and put in place after the log.
    trajectory_out: Option<(AtomicFile, BufWriter<Writeback>)>,
    /// `--octomap-out`, written after the log.
    octomap_out: Option<AtomicFile>,
    /// Whether the outputs are written (not in a first pass).
    writing: bool,
    /// In a first pass, the writer beside it, until a loop closes.
    feed: Option<Arc<Feed>>,
    /// In a first pass, every cloud's pose so far by index.
    first: Option<FirstPass>,
    /// In a second pass, the closures to draw.
    closure_lines: Vec<[[f64; 3]; 2]>,
}

impl<'p> Run<'p> {
    /// Starts the output at `output`: the pictures' folder, the copied channels and the added
    /// ones. Warnings so far (the input's recovery, dropped topics) go to `events`.
    pub fn start(
        reader: &Source,
        output: &Path,
        params: &'p ProcessParams,
        cloud_topic: String,
        observer: Option<&'p mut dyn Observer>,
        events: &mut dyn FnMut(Event),
        pass: Pass,
    ) -> Result<Self> {
        let input = reader.path().to_path_buf();
        let pictures = params
            .png_dir
            .as_deref()
            .map(PictureDir::create)
            .transpose()?;
        let trajectory_out = match &params.trajectory_out {
            Some(path) => {
                let file = AtomicFile::create(path)?;
                let writer = file.writer()?;
                Some((file, writer))
            }
            None => None,
        };
        let octomap_out = params
            .octomap_out
            .as_deref()
            .map(AtomicFile::create)
            .transpose()?;
        // The output keeps the input's profile: its new topics are in the same encoding.
        let writer = WriterParams {
            profile: Profile::of(reader.summary()),
            ..params.writer.clone()
        };
        let mut log = LogWriter::create(output, &writer)?;
        let at = |w: &String| format!("{}: {w}", input.display());
        let mut warnings: Vec<String> = reader.warnings().iter().map(at).collect();
        let passthrough = Passthrough::new(reader, &mut log, &mut warnings)?;
        let resolution = params.mapper.resolution;
        let mut out = Outputs::new(log, &params.mapper.windows, pictures, resolution, observer)?;
        if input_has_tf(reader.summary()) {
            out.keep_off_tf();
        }
        if let Some(path) = &params.map_out {
            out.write_map_file(CloudWriter::create(path)?);
        }
        for w in &warnings {
            events(Event::Warning(w));
        }
        Ok(Run {
            params,
            input,
            cloud_topic,
            passthrough,
            out,
            writing: match &pass {
                Pass::First { feed } => feed.is_some(),
                Pass::Only | Pass::Second(..) => true,
            },
            feed: match &pass {
                Pass::First { feed } => feed.clone(),
                _ => None,
            },
            first: matches!(pass, Pass::First { .. }).then(|| FirstPass {
                poses: Vec::new(),
                world: String::new(),
                odom_frame: None,
                mode: params.poses,
                fixed_below: Vec::new(),
                odometry_counts: None,
            }),
            closure_lines: match &pass {
                Pass::Second(_, lines) => lines.clone(),
                _ => Vec::new(),
            },
            poses: match pass {
                Pass::Second(fixed, _) => PoseSource::Fixed(fixed),
                Pass::Only | Pass::First { .. } => PoseSource::new(
                    params.poses,
                    params.tf.clone(),
                    params.world_frame.clone(),
                    params.tf_wait_ns,
                    params.odometry.clone(),
                    matches!(pass, Pass::First { .. })
                        .then(|| params.loops.clone())
                        .flatten(),
                ),
            },
            pending: VecDeque::new(),
            in_flight: VecDeque::new(),
            buffers: Buffers::default(),
            mapper: Mapper::new(params.mapper.clone()),
            map3d: params.map3d_params().map(Map3d::new),
            voxels: VoxelWorker::new(VoxelParams {
                size: params.voxel,
                range: params.voxel_range(),
                every: params.map_every,
            }),
            trajectory: Vec::new(),
            counts: Counts::default(),
            warnings,
            last_log_time: 0,
            map_published_at: 0,
            last_scan: None,
            trajectory_out,
            octomap_out,
        })
    }

    /// Takes one event of the input in: copies it, and maps what clouds it lets through.
    /// Returns the clouds handled so far.
    pub fn visit(&mut self, event: LogEvent<'_>, events: &mut dyn FnMut(Event)) -> Result<usize> {
        crate::interrupt::check()?;
        let message = match event {
            LogEvent::Chunk(chunk) => {
                if self.writing {
                    self.passthrough.chunk(&mut self.out.log, chunk)?;
                }
                return Ok(self.handled());
            }
            LogEvent::Damaged(fault) => {
                self.fault(format!("{}: {fault}", self.input.display()), events)?;
                return Ok(self.handled());
            }
            LogEvent::Message(message) => message,
        };
        if self.writing {
            self.passthrough.message(&mut self.out.log, &message)?;
        }
        self.last_log_time = self.last_log_time.max(message.log_time);
        self.ingest(&message, events)?;
        self.drain(false, events)?;
        Ok(self.handled())
    }

    /// The cloud topic.
    pub fn cloud_topic(&self) -> &str {
        &self.cloud_topic
    }

    /// Clouds mapped or skipped.
    fn handled(&self) -> usize {
        self.counts.clouds - self.pending.len()
    }

    fn warn(&mut self, message: String, events: &mut dyn FnMut(Event)) {
        events(Event::Warning(&message));
        self.warnings.push(message);
    }

    /// A fault in one message: fatal with `--strict`, else a warning.
    fn fault(&mut self, message: String, events: &mut dyn FnMut(Event)) -> Result<()> {
        if self.params.strict {
            return Err(Error::Log {
                path: self.input.clone(),
                message: format!("{message} (--strict)"),
            });
        }
        self.warn(message, events);
        Ok(())
    }

    /// A message in: the pose source learns from it, or it is a cloud, which waits for its
    /// pose.
    fn ingest(&mut self, message: &InputMessage<'_>, events: &mut dyn FnMut(Event)) -> Result<()> {
        if let Some(faults) = self.poses.take(message) {
            for fault in faults {
                self.fault(fault, events)?;
            }
            return Ok(());
        }
        let topic = message.channel.topic.as_str();
        if topic != self.cloud_topic {
            return Ok(());
        }
        self.counts.clouds += 1;
        while let Some(spent) = self.voxels.spent() {
            self.buffers.recycle_points(spent);
        }
        let points = self.buffers.points.pop().unwrap_or_default();
        let mut times = Vec::new();
        let wanted = self.poses.wants_point_times().then_some(&mut times);
        match input::decode_cloud_timed(message, points, wanted) {
            Ok((header, points)) => self.pending.push_back(Pending {
                index: self.counts.clouds - 1,
                log_time: message.log_time,
                stamp: header.stamp,
                frame: header.frame_id.trim_start_matches('/').to_string(),
                points,
                times,
            }),
            Err(fault) => {
                self.counts.malformed += 1;
                self.remember(self.counts.clouds - 1, None);
                let at = format!("{topic} at log time {}", message.log_time);
                self.fault(format!("{at}: skipped: {fault}"), events)?;
            }
        }
        Ok(())
    }

    /// Maps the waiting clouds that the pose source lets through (all of them at the end), in
    /// order.
    fn drain(&mut self, at_end: bool, events: &mut dyn FnMut(Event)) -> Result<()> {
        while let Some(front) = self.pending.front() {
            let waiting = Waiting {
                frame: &front.frame,
                stamp_ns: front.stamp.to_nanos(),
                log_time: front.log_time,
            };
            if !(at_end
                || self
                    .poses
                    .ready(waiting, self.last_log_time, self.pending.len()))
            {
                return Ok(());
            }
            let (frame, stamp_ns) = (front.frame.clone(), front.stamp.to_nanos());
            if let Some(decided) = self.poses.decide(&frame, stamp_ns) {
                events(Event::Note(&decided));
            }
            if self.poses.waits_to_look_ahead(&self.pending, at_end) {
                return Ok(());
            }
            let cloud = self.pending.pop_front().expect("front exists");
            self.map_cloud(cloud, events)?;
        }
        Ok(())
    }

    /// Poses a cloud and starts its registration and observation on the thread pool; finishes
    /// the oldest scans in flight beyond [`IN_FLIGHT`].
    fn map_cloud(&mut self, mut cloud: Pending, events: &mut dyn FnMut(Event)) -> Result<()> {
        let (world, warning) = self.poses.world(&cloud.frame);
        if let Some(warning) = warning {
            self.warn(warning, events);
        }
        let stamp_ns = cloud.stamp.to_nanos();
        let (world_from_sensor, matched, map_from_odom) = match self.poses.pose(&world, &mut cloud)
        {
            Ok(Posed {
                world_from_sensor,
                matched,
                map_from_odom,
            }) => (world_from_sensor, matched, map_from_odom),
            Err(e) => {
                self.remember(cloud.index, Some(Err(e.to_string())));
                self.counts.unposed += 1;
                let message = format!(
                    "{} at log time {}: skipped: no pose for frame {:?} at {:.6} s: {e}",
                    self.cloud_topic,
                    cloud.log_time,
                    cloud.frame,
                    stamp_ns as f64 / 1e9
                );
                return self.fault(message, events);
            }
        };
        if let Some(warning) = matched.as_ref().and_then(|m| m.warning.clone()) {
            self.warn(format!("{}: {warning}", self.cloud_topic), events);
        }
        let first_scan = self.counts.scans + self.in_flight.len() == 0;
        if let Some(first) = self.first.as_mut().filter(|_| first_scan) {
            first.fixed_below = self.poses.fixed_below(&cloud.frame);
            if !self.poses.closes_loops() {
                // Poses are final as they come: this pass writes everything, and the writer
                // beside it never starts.
                if let Some(feed) = self.feed.take() {
                    feed.abandon();
                }
            } else if let Some(feed) = &self.feed {
                // A loop may close: the writer beside this pass maps from its poses, and this
                // pass only poses.
                self.writing = false;
                feed.frames(Frames {
                    world: self.poses.world_name().to_string(),
                    odom_frame: self.poses.odom_frame().map(str::to_string),
                    mode: self.poses.mode(),
                    fixed_below: first.fixed_below.clone(),
                });
            }
        }
        let posed = FirstPose {
            world_from_sensor,
            matched: matched.clone(),
        };
        self.remember(cloud.index, Some(Ok(posed)));
        if let Some(feed) = self.feed.take_if(|_| self.poses.closed_loop()) {
            // The writer's outputs are from poses the closure will change: a second pass maps
            // with the corrected poses.
            feed.abandon();
            events(Event::Note(
                "a loop closed: the scans are mapped again with the corrected poses after \
                 this pass",
            ));
        }
        if !self.writing {
            self.counts.scans += 1;
            return Ok(());
        }
        let at = ScanTime {
            index: cloud.index,
            log_time: cloud.log_time,
            stamp: cloud.stamp,
        };
        let matched = matched.map(|m| (cloud.frame.clone(), m));
        let fixed = (first_scan && self.out.observer.is_some())
            .then(|| (cloud.frame.clone(), self.poses.fixed_below(&cloud.frame)));
        let (sender, prepared) = sync_channel(1);
        let (mapper, frame) = (self.params.mapper.clone(), world.clone());
        let encoding = Encoding {
            profile: self.out.log.profile(),
            bytes: self.buffers.bytes.pop().unwrap_or_default(),
            hash: self.out.log.is_uncompressed(),
        };
        let voxels = ToVoxels {
            feed: self.voxels.feed(),
            scan: self.counts.scans + self.in_flight.len() + 1,
            keep: self.out.observer.is_some(),
        };
        let map3d = self.map3d.as_ref().map(|m| *m.params());
        rayon::spawn(move || {
            let prepared = prepare(
                cloud,
                world_from_sensor,
                &frame,
                &mapper,
                map3d,
                encoding,
                voxels,
            );
            let _ = sender.send(prepared);
        });
        self.in_flight.push_back(InFlight {
            at,
            world,
            world_from_sensor,
            fixed,
            matched,
            map_from_odom,
            prepared,
        });
        while self.in_flight.len() > IN_FLIGHT {
            self.finish_scan()?;
        }
        Ok(())
    }

    /// Finishes the oldest scan in flight: the map, the windows, the voxels and the trajectory
    /// take it in, in scan order, and its messages are written.
    fn finish_scan(&mut self) -> Result<()> {
        let Some(scan) = self.in_flight.pop_front() else {
            return Ok(());
        };
        let Ok(prepared) = scan.prepared.recv() else {
            return Err(Error::Log {
                path: self.input.clone(),
                message: format!("mapping the cloud at log time {} failed", scan.at.log_time),
            });
        };
        if let (Some(observer), Some(points)) = (self.out.observer.as_deref_mut(), &prepared.points)
        {
            if let Some((sensor, fixed)) = &scan.fixed {
                observer.frames(&scan.world, sensor, fixed)?;
            }
            let stamp = scan.at.stamp.to_nanos();
            observer.scan(scan.at.index, stamp, &scan.world_from_sensor, points)?;
        }
        self.counts.scans += 1;
        self.counts.points += prepared.count as u64;
        // On this thread: a join would queue behind the pool's work on later scans.
        let grids = self.mapper.add(prepared.observation);
        if let (Some(map3d), Some(seen)) = (&mut self.map3d, &prepared.observation3d) {
            map3d.add(seen);
        }
        if let Some((file, writer)) = &mut self.trajectory_out {
            let line = [(scan.at.stamp.to_nanos(), scan.world_from_sensor)];
            trajectory::write(writer, self.params.trajectory_format, &line)
                .map_err(|e| Error::io(file.path(), e))?;
        }
        self.trajectory.push(PoseStamped {
            header: Header {
                stamp: scan.at.stamp,
                frame_id: scan.world.clone(),
            },
            pose: (&scan.world_from_sensor).into(),
        });
        let (registered, crc) = (prepared.registered?, prepared.registered_crc);
        self.out
            .scan(&scan.at, &scan.world, registered, crc, grids)?;
        if let Some((frame, matched)) = &scan.matched {
            // With loop closure of odometry's own frame: the odometry in `odom`, below `map`.
            match (self.poses.odom_frame(), scan.map_from_odom) {
                (Some(odom), Some(map_from_odom)) => {
                    let map = Some((scan.world.as_str(), map_from_odom));
                    self.out.odometry(&scan.at, odom, frame, matched, map)?
                }
                _ => self
                    .out
                    .odometry(&scan.at, &scan.world, frame, matched, None)?,
            }
        }
        for spent in self.out.log.take_returned() {
            self.buffers.recycle(spent);
        }
        if self.voxels.evicts_after(self.counts.scans) {
            // The voxels left behind: more than half the extent away and not seen in the last
            // `--map-every` scans; then forgotten.
            let far = self.voxels.evicted().map_err(|_| self.voxels_stopped())?;
            if !far.is_empty() {
                self.out.map_points(&scan.at, &scan.world, &far)?;
            }
        }
        if is_map_scan(self.counts.scans, self.params.map_every.max(1)) {
            self.publish_map(&scan.at, &scan.world)?;
        }
        self.last_scan = Some(scan.at);
        Ok(())
    }

    /// Publishes the map and the trajectory so far at the time of scan `at`; returns the 3D
    /// map's tree, if one is built.
    fn publish_map(&mut self, at: &ScanTime, world: &str) -> Result<Option<Stream>> {
        self.map_published_at = self.counts.scans;
        self.out.map(at, world, &self.mapper, &self.trajectory)?;
        self.map3d
            .as_ref()
            .map(|map3d| self.out.octomap(at, world, map3d))
            .transpose()
    }

    fn voxels_stopped(&self) -> Error {
        Error::Log {
            path: self.input.clone(),
            message: "the voxel map's thread stopped".into(),
        }
    }
}

/// Whether the input has messages on `/tf` (a channel without any, as `convert` writes for a
/// sequence without poses, does not count; without statistics, a channel does).
fn input_has_tf(summary: &mcap::Summary) -> bool {
    summary
        .channels
        .values()
        .filter(|c| c.topic == names::TF_TOPIC)
        .any(|c| {
            summary.stats.as_ref().is_none_or(|stats| {
                stats
                    .channel_message_counts
                    .get(&c.id)
                    .copied()
                    .unwrap_or(0)
                    > 0
            })
        })
}

/// Whether the map and trajectory are published after `scans` scans: at `every`, 2·`every`,
/// 4·`every`, … Each holds everything so far, so a fixed cadence would make the output grow with
/// the square of the log's length; doubling keeps their total under twice the last one.
fn is_map_scan(scans: usize, every: usize) -> bool {
    scans.is_multiple_of(every) && (scans / every).is_power_of_two()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_map_cadence_doubles() {
        let at: Vec<usize> = (1..=200).filter(|&n| is_map_scan(n, 10)).collect();
        assert_eq!(at, [10, 20, 40, 80, 160]);
        assert!(is_map_scan(1, 1) && is_map_scan(4, 1) && !is_map_scan(3, 1));
    }
}
