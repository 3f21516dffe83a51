//! The run: clouds in, waiting for their pose, prepared on the pool up to [`IN_FLIGHT`] scans
//! ahead, then taken in order by the map, the windows, the voxel map and the trajectory, and
//! written.

use std::collections::VecDeque;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, sync_channel};
use std::time::Instant;

use super::odometry_poses::Matched;
use super::outputs::{Outputs, ScanTime};
use super::passthrough::Passthrough;
use super::pictures::PictureDir;
use super::poses::{PoseMode, PoseSource, Posed};
use super::prepare::{Buffers, Encoding, IN_FLIGHT, Pending, Prepared, ToVoxels, prepare};
use super::tf_poses::Waiting;
use super::voxel_worker::{VoxelParams, VoxelWorker};
use super::{Event, Observer, OdometrySummary, ProcessParams, ProcessSummary};
use crate::error::{Error, Result};
use crate::grid::mapper::Mapper;
use crate::input;
use crate::math::Isometry;
use crate::mcap_io::{InputMessage, LogEvent, LogWriter, WriterParams};
use crate::names;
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
    prepared: Receiver<Prepared>,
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
    voxels: VoxelWorker,
    trajectory: Vec<PoseStamped>,
    counts: Counts,
    warnings: Vec<String>,
    last_log_time: u64,
    map_published_at: usize,
    last_scan: Option<ScanTime>,
    /// `--trajectory-out`, written a scan at a time and put in place after the log.
    trajectory_out: Option<(AtomicFile, BufWriter<Writeback>)>,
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
        for w in &warnings {
            events(Event::Warning(w));
        }
        Ok(Run {
            params,
            input,
            cloud_topic,
            passthrough,
            out,
            poses: PoseSource::new(
                params.poses,
                params.tf.clone(),
                params.world_frame.clone(),
                params.tf_wait_ns,
                params.odometry.clone(),
            ),
            pending: VecDeque::new(),
            in_flight: VecDeque::new(),
            buffers: Buffers::default(),
            mapper: Mapper::new(params.mapper.clone()),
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
        })
    }

    /// Takes one event of the input in: copies it, and maps what clouds it lets through.
    /// Returns the clouds handled so far.
    pub fn visit(&mut self, event: LogEvent<'_>, events: &mut dyn FnMut(Event)) -> Result<usize> {
        crate::interrupt::check()?;
        let message = match event {
            LogEvent::Chunk(chunk) => {
                self.passthrough.chunk(&mut self.out.log, chunk)?;
                return Ok(self.handled());
            }
            LogEvent::Damaged(fault) => {
                self.fault(format!("{}: {fault}", self.input.display()), events)?;
                return Ok(self.handled());
            }
            LogEvent::Message(message) => message,
        };
        self.passthrough.message(&mut self.out.log, &message)?;
        self.last_log_time = self.last_log_time.max(message.log_time);
        self.ingest(&message, events)?;
        self.drain(false, events)?;
        Ok(self.handled())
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
            let cloud = self.pending.pop_front().expect("front exists");
            if let Some(decided) = self.poses.decide(&cloud.frame, cloud.stamp.to_nanos()) {
                events(Event::Note(&decided));
            }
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
        let (world_from_sensor, matched) = match self.poses.pose(&world, &mut cloud) {
            Ok(Posed {
                world_from_sensor,
                matched,
            }) => (world_from_sensor, matched),
            Err(e) => {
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
        let at = ScanTime {
            index: cloud.index,
            log_time: cloud.log_time,
            stamp: cloud.stamp,
        };
        let matched = matched.map(|m| (cloud.frame.clone(), m));
        let first = self.counts.scans + self.in_flight.len() == 0;
        let fixed = (first && self.out.observer.is_some())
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
        rayon::spawn(move || {
            let prepared = prepare(cloud, world_from_sensor, &frame, &mapper, encoding, voxels);
            let _ = sender.send(prepared);
        });
        self.in_flight.push_back(InFlight {
            at,
            world,
            world_from_sensor,
            fixed,
            matched,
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
            self.out.odometry(&scan.at, &scan.world, frame, matched)?;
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

    /// Publishes the map and the trajectory so far at the time of scan `at`.
    fn publish_map(&mut self, at: &ScanTime, world: &str) -> Result<()> {
        self.map_published_at = self.counts.scans;
        self.out.map(at, world, &self.mapper, &self.trajectory)
    }

    fn voxels_stopped(&self) -> Error {
        Error::Log {
            path: self.input.clone(),
            message: "the voxel map's thread stopped".into(),
        }
    }

    /// Maps every cloud still waiting, finishes every scan, publishes the last map, the rest
    /// of the voxel cloud and the final pictures, and finishes the log.
    pub fn finish(
        mut self,
        output: &Path,
        started: Instant,
        events: &mut dyn FnMut(Event),
    ) -> Result<ProcessSummary> {
        self.drain(true, events)?;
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
            if self.map_published_at != self.counts.scans {
                self.publish_map(&at, &world)?;
            }
            let rest = self.voxels.points().map_err(|_| self.voxels_stopped())?;
            self.out.map_points(&at, &world, &rest)?;
            self.out.final_pictures(self.mapper.map())?;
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
