//! `scanmap process`: one pass over a ROS 2 log in log-time order. Every input message is
//! copied unchanged; each cloud is posed through TF, registered in the world frame and mapped,
//! and the results are written beside the input as new channels.
//!
//! ```text
//! input message ──copy──────────────────────────────────────────────▶ output
//!   /tf, /tf_static ──▶ TF buffer
//!   cloud ──decode──▶ wait for TF ──pose──▶ register ──▶ mapper ──▶ /scanmap/* (+ PNGs)
//! ```
//!
//! Registering, encoding the registered cloud and the scan's own evidence need no other scan:
//! they run on the thread pool, up to four scans ahead. The map and the windows then take the
//! scans in order on this thread; the pool hands each scan's points to the voxel cloud's own
//! thread (`voxel_worker`), which takes them in order whatever order they arrive in, so the
//! output does not depend on timing.

mod mapper;
mod pictures;
mod register;
mod voxel_worker;

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use mapper::{MapperParams, Method, Observation, ScanGrids};
pub use register::register;

use crate::error::{Error, Result};
use crate::grid::GridWindow;
use crate::math::{Isometry, Point3};
use crate::mcap_io::{InputMessage, LogEvent, LogReader, LogWriter, WriterParams};
use crate::names::{self, WORLD_FRAME};
use crate::pointcloud::{self, Layout, Point};
use crate::ros2::{
    self, Header, OccupancyGrid, Path as PathMsg, PointCloud2, PoseStamped, RosMessage, TFMessage,
    Time,
};
use crate::tf::{TfBuffer, TfParams};
use mapper::Mapper;
use pictures::PictureDir;
use voxel_worker::{VoxelFeed, VoxelParams, VoxelWorker};

/// What `process` does beyond the defaults.
#[derive(Debug, Clone)]
pub struct ProcessParams {
    /// The cloud topic; default the log's only PointCloud2 topic.
    pub cloud_topic: Option<String>,
    /// The fixed frame; default `world`, or the root of the clouds' TF tree if there is none.
    pub world_frame: Option<String>,
    /// Grids.
    pub mapper: MapperParams,
    /// Publish the map and trajectory every this many scans (and after the last). Default 10.
    pub map_every: usize,
    /// Voxel size of the accumulated map cloud in m. Default 0.2.
    pub voxel: f64,
    /// Any malformed or unposed cloud is fatal. Default off: skipped with a warning.
    pub strict: bool,
    /// TF lookups.
    pub tf: TfParams,
    /// How long (log time) a cloud waits for TF to cover its stamp, in ns. Default 0.5 s. Where
    /// TF comes slower than that, a cloud waits twice the interval between the last two
    /// samples on its way to the world frame instead, or, before a second sample, up to
    /// [`MAX_TF_WAIT_NS`]; and no more than [`MAX_WAITING`] clouds wait at once.
    pub tf_wait_ns: u64,
    /// Output layout.
    pub writer: WriterParams,
    /// Where to write PNGs, if anywhere.
    pub png_dir: Option<PathBuf>,
}

impl ProcessParams {
    /// How far from the sensor (horizontally) returns enter the voxel cloud, and beyond which
    /// its voxels are left behind: half the grid extent, the reach of the scan grids.
    pub fn voxel_range(&self) -> f64 {
        0.5 * self.mapper.extent
    }
}

impl Default for ProcessParams {
    fn default() -> Self {
        ProcessParams {
            cloud_topic: None,
            world_frame: None,
            mapper: MapperParams::default(),
            map_every: 10,
            voxel: 0.2,
            strict: false,
            tf: TfParams::default(),
            tf_wait_ns: 500_000_000,
            writer: WriterParams::default(),
            png_dir: None,
        }
    }
}

/// What a run did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProcessSummary {
    /// The log read.
    pub input: PathBuf,
    /// The log written.
    pub output: PathBuf,
    /// The cloud topic used.
    pub cloud_topic: String,
    /// The fixed frame used.
    pub world_frame: String,
    /// Grid method.
    pub method: Method,
    /// Clouds on the cloud topic.
    pub clouds: usize,
    /// Clouds registered and mapped.
    pub scans: usize,
    /// Clouds skipped as malformed.
    pub malformed: usize,
    /// Clouds skipped for want of a pose.
    pub unposed: usize,
    /// Points registered.
    pub points: u64,
    /// Input messages copied.
    pub copied: u64,
    /// Messages added.
    pub added: u64,
    /// Size of the output log.
    pub output_bytes: u64,
    /// Where the pictures are, and how many files.
    pub png_dir: Option<PathBuf>,
    /// Picture files written.
    pub pictures: usize,
    /// Wall time.
    pub seconds: f64,
    /// Scans mapped per second.
    pub scans_per_s: f64,
    /// Every warning, in order.
    pub warnings: Vec<String>,
}

/// Progress events.
#[derive(Debug, Clone)]
pub enum Event<'a> {
    /// Clouds handled so far.
    Progress {
        /// Clouds mapped or skipped.
        done: usize,
        /// Clouds in the log, from its statistics (0 if unknown).
        total: usize,
    },
    /// Something was skipped or replaced.
    Warning(&'a str),
}

/// A cloud decoded and waiting for its pose.
struct Pending {
    index: usize,
    log_time: u64,
    stamp: Time,
    frame: String,
    points: Vec<Point>,
}

/// The longest a cloud waits for slow TF, in ns of log time.
pub const MAX_TF_WAIT_NS: u64 = 10_000_000_000;

/// The most clouds that wait for TF at once: they hold their points.
pub const MAX_WAITING: usize = 32;

/// Scans registered and observed ahead of the one being finished: enough to keep both cores
/// busy while the map takes scans in order, few enough to bound memory.
const IN_FLIGHT: usize = 4;

/// Emptied per-scan buffers, reused: a fresh multi-megabyte buffer costs a page fault per
/// 4 KiB.
#[derive(Default)]
struct Buffers {
    points: Vec<Vec<Point>>,
    bytes: Vec<Vec<u8>>,
}

impl Buffers {
    /// Keeps a scan's encoding buffer, as many as the scans in flight need.
    fn recycle(&mut self, bytes: Vec<u8>) {
        if self.bytes.len() <= IN_FLIGHT {
            self.bytes.push(bytes);
        }
    }
}

/// A posed scan on its way through the thread pool.
struct InFlight {
    at: ScanTime,
    world: String,
    frame: String,
    world_from_sensor: Isometry,
    prepared: std::sync::mpsc::Receiver<Prepared>,
}

/// What a scan needs no other scan for: its registered points, their encoded cloud, and its
/// own evidence for the grids.
struct Prepared {
    /// The registered points, if an observer wants them (the voxel map has them).
    points: Option<Vec<Point>>,
    /// How many there are.
    count: usize,
    observation: Observation,
    registered: Result<Vec<u8>>,
    /// The CRC of `registered`, if the log stores it uncompressed (see
    /// [`LogWriter::write_owned`]).
    registered_crc: Option<crc32fast::Hasher>,
}

/// What [`prepare`] does with a scan's registered points: hands them to the voxel map as scan
/// `scan`, and keeps a copy if `keep`.
struct ToVoxels {
    feed: VoxelFeed,
    scan: usize,
    keep: bool,
}

/// Registers `cloud` with `world_from_sensor`, encodes it, observes it for the grids, and
/// hands its points on to the voxel map.
fn prepare(
    cloud: Pending,
    world_from_sensor: Isometry,
    world: &str,
    mapper: &MapperParams,
    mut bytes: Vec<u8>,
    hash: bool,
    voxels: ToVoxels,
) -> Prepared {
    let mut points = cloud.points;
    register(&mut points, &world_from_sensor);
    let sensor = Point3::from(world_from_sensor.translation.vector);
    let observation = mapper::observe(mapper, &points, &sensor);
    let message = pointcloud::xyzi_cloud(&points, world, cloud.stamp);
    bytes.clear();
    bytes.reserve_exact(points.len() * 16 + 256);
    let registered = ros2::cdr::encode_into(&message, &mut bytes).map(|()| bytes);
    // While the encoding is in this core's cache.
    let registered_crc = match (&registered, hash) {
        (Ok(bytes), true) => {
            let mut crc = crc32fast::Hasher::new();
            crc.update(bytes);
            Some(crc)
        }
        _ => None,
    };
    let (count, kept) = (points.len(), voxels.keep.then(|| points.clone()));
    voxels.feed.add(voxels.scan, points, sensor.x, sensor.y);
    Prepared {
        points: kept,
        count,
        observation,
        registered,
        registered_crc,
    }
}

/// Output channel ids of the added topics.
struct Channels {
    points_world: u16,
    grid_scan: u16,
    windows: BTreeMap<usize, u16>,
    grid_map: u16,
    trajectory: u16,
    map_points: u16,
}

/// The whole run's state.
struct Run<'p> {
    params: &'p ProcessParams,
    observer: Option<&'p mut dyn Observer>,
    input: PathBuf,
    cloud_topic: String,
    world_frame: Option<String>,
    log: LogWriter,
    channels: Channels,
    tf: TfBuffer,
    mapper: Mapper,
    voxels: VoxelWorker,
    trajectory: Vec<PoseStamped>,
    pending: VecDeque<Pending>,
    in_flight: VecDeque<InFlight>,
    buffers: Buffers,
    pictures: Option<PictureDir>,
    summary_warnings: Vec<String>,
    clouds: usize,
    scans: usize,
    malformed: usize,
    unposed: usize,
    points: u64,
    copied: u64,
    added: u64,
    last_log_time: u64,
    map_published_at: usize,
    last_scan: Option<ScanTime>,
    top_view: Option<crate::png::TopView>,
}

/// When a scan was: its index among the clouds, log time and stamp.
#[derive(Debug, Clone, Copy)]
struct ScanTime {
    index: usize,
    log_time: u64,
    stamp: Time,
}

/// The cloud topic: `wanted`, else the only PointCloud2 topic; an error lists the candidates.
pub(crate) fn choose_cloud_topic(
    summary: &mcap::Summary,
    wanted: Option<&str>,
    path: &Path,
) -> Result<String> {
    let mut clouds: Vec<&str> = summary
        .channels
        .values()
        .filter(|c| !c.topic.starts_with(names::PROCESS_PREFIX))
        .filter(|c| {
            c.schema
                .as_ref()
                .is_some_and(|s| is_type(&s.name, PointCloud2::TYPE_NAME))
        })
        .map(|c| c.topic.as_str())
        .collect();
    clouds.sort_unstable();
    clouds.dedup();
    let fail = |message: String| Error::Log {
        path: path.into(),
        message,
    };
    match wanted {
        Some(topic) if clouds.contains(&topic) => Ok(topic.to_string()),
        Some(topic) => Err(fail(format!(
            "no sensor_msgs/msg/PointCloud2 topic {topic:?}; the PointCloud2 topics are: {}",
            if clouds.is_empty() {
                "(none)".to_string()
            } else {
                clouds.join(", ")
            }
        ))),
        None => match clouds.as_slice() {
            [one] => Ok(one.to_string()),
            [] => {
                let mut topics: Vec<String> = summary
                    .channels
                    .values()
                    .map(|c| {
                        format!(
                            "{} ({})",
                            c.topic,
                            c.schema.as_ref().map_or("no schema", |s| s.name.as_str())
                        )
                    })
                    .collect();
                topics.sort();
                Err(fail(format!(
                    "no sensor_msgs/msg/PointCloud2 topic; the log has: {}",
                    if topics.is_empty() {
                        "no channels".to_string()
                    } else {
                        topics.join(", ")
                    }
                )))
            }
            many => Err(fail(format!(
                "several PointCloud2 topics ({}); choose one with --cloud-topic",
                many.join(", ")
            ))),
        },
    }
}

/// Whether the map and trajectory are published after `scans` scans: at `every`, 2·`every`,
/// 4·`every`, … Each holds everything so far, so a fixed cadence would make the output grow with
/// the square of the log's length; doubling keeps their total under twice the last one.
fn is_map_scan(scans: usize, every: usize) -> bool {
    scans.is_multiple_of(every) && (scans / every).is_power_of_two()
}

/// Whether schema name `name` is ROS 2 type `type_name` (`pkg/msg/Type`, or `pkg/Type`).
fn is_type(name: &str, type_name: &str) -> bool {
    name == type_name || name == type_name.replacen("/msg/", "/", 1)
}

/// What a run shows as it goes, beside the log it writes: a viewer (`scanmap::viz`, with the
/// `rerun` feature). Called in scan order, with each scan's index among the clouds and stamp.
pub trait Observer {
    /// The world and sensor frames, and the frames fixed below the sensor as
    /// `(child, sensor_from_child)`; once, at the first scan.
    fn frames(&mut self, world: &str, sensor: &str, fixed: &[(String, Isometry)]) -> Result<()>;
    /// A scan posed and registered: `points` are in the world frame.
    fn scan(
        &mut self,
        index: usize,
        stamp_ns: u64,
        world_from_sensor: &Isometry,
        points: &[Point],
    ) -> Result<()>;
    /// A grid written on `topic`.
    fn grid(
        &mut self,
        index: usize,
        stamp_ns: u64,
        topic: &str,
        window: &GridWindow,
        cells: &[i8],
    ) -> Result<()>;
    /// An increment of the voxel map cloud.
    fn map_points(&mut self, index: usize, stamp_ns: u64, points: &[Point]) -> Result<()>;
}

/// Processes the log at `input` into `output`.
pub fn process(
    input: &Path,
    output: &Path,
    params: &ProcessParams,
    events: &mut dyn FnMut(Event),
) -> Result<ProcessSummary> {
    process_observed(input, output, params, events, None)
}

/// [`process`], showing each scan to `observer` too.
pub fn process_observed<'a>(
    input: &Path,
    output: &Path,
    params: &'a ProcessParams,
    events: &mut dyn FnMut(Event),
    observer: Option<&'a mut dyn Observer>,
) -> Result<ProcessSummary> {
    let started = Instant::now();
    let reader = LogReader::open_or_recover(input, params.strict)?;
    let cloud_topic = choose_cloud_topic(reader.summary(), params.cloud_topic.as_deref(), input)?;
    let total = reader
        .summary()
        .stats
        .as_ref()
        .map(|s| {
            reader
                .summary()
                .channels
                .values()
                .filter(|c| c.topic == cloud_topic)
                .map(|c| s.channel_message_counts.get(&c.id).copied().unwrap_or(0))
                .sum::<u64>() as usize
        })
        .unwrap_or(0);

    let pictures = params
        .png_dir
        .as_deref()
        .map(PictureDir::create)
        .transpose()?;
    let mut log = LogWriter::create(output, &params.writer)?;
    let mut warnings: Vec<String> = reader
        .recovered()
        .map(|r| {
            r.warnings
                .iter()
                .map(|w| format!("{}: {w}", input.display()))
                .collect()
        })
        .unwrap_or_default();
    // Chunks are copied as they are, undecompressed, unless some input topics are dropped or
    // the log has no chunk indexes.
    let passthrough = reader.has_chunk_indexes() && !has_earlier_output(reader.summary());
    let id_map = copy_channels(&mut log, reader.summary(), passthrough, &mut warnings)?;
    let channels = add_channels(&mut log, &params.mapper.windows)?;
    for w in &warnings {
        events(Event::Warning(w));
    }

    let mut run = Run {
        params,
        observer,
        input: input.into(),
        cloud_topic,
        world_frame: params.world_frame.clone(),
        log,
        channels,
        tf: TfBuffer::new(params.tf.clone()),
        mapper: Mapper::new(params.mapper.clone()),
        voxels: VoxelWorker::new(VoxelParams {
            size: params.voxel,
            range: params.voxel_range(),
            every: params.map_every,
        }),
        trajectory: Vec::new(),
        pending: VecDeque::new(),
        in_flight: VecDeque::new(),
        buffers: Buffers::default(),
        pictures,
        summary_warnings: warnings,
        clouds: 0,
        scans: 0,
        malformed: 0,
        unposed: 0,
        points: 0,
        copied: 0,
        added: 0,
        last_log_time: 0,
        map_published_at: 0,
        last_scan: None,
        top_view: params
            .png_dir
            .as_ref()
            .map(|_| crate::png::TopView::new(params.mapper.resolution)),
    };

    // One thread reads and decompresses the next chunk while this one writes: decompressing
    // point clouds is a large part of this thread's work otherwise. Each reader holds a chunk
    // more in memory, and the pool keeps both cores busy meanwhile.
    reader.for_each_read_ahead(1, |event| {
        let message = match event {
            LogEvent::Chunk(chunk) if passthrough => {
                let (index, record, indexes) = (chunk.index, chunk.record, chunk.message_indexes);
                return run.log.write_raw_chunk(index, record, indexes);
            }
            LogEvent::Chunk(_) => return Ok(()),
            LogEvent::Damaged(fault) => {
                return run.fault(format!("{}: {fault}", run.input.display()), events);
            }
            LogEvent::Message(message) => message,
        };
        if let Some(&out) = id_map.get(&message.channel.id) {
            if passthrough {
                run.log.note_copied(out, message.log_time);
            } else {
                let (seq, log_time, publish_time) =
                    (message.sequence, message.log_time, message.publish_time);
                run.log
                    .write_raw(out, seq, log_time, publish_time, message.data)?;
            }
            run.copied += 1;
        }
        run.last_log_time = run.last_log_time.max(message.log_time);
        run.ingest(&message, events)?;
        run.drain(false, events)?;
        events(Event::Progress {
            done: run.clouds - run.pending.len(),
            total,
        });
        Ok(())
    })?;
    run.drain(true, events)?;
    run.request_rest()?;
    run.finish_scans()?;
    run.finish(output, started)
}

/// Whether the input holds topics of an earlier `process` run.
fn has_earlier_output(summary: &mcap::Summary) -> bool {
    summary
        .channels
        .values()
        .any(|c| c.topic.starts_with(names::PROCESS_PREFIX))
}

/// Copies the input's schemas and channels (but earlier `/scanmap/` output), under their own
/// ids if `keep_ids`; returns the map from input to output channel ids.
fn copy_channels(
    log: &mut LogWriter,
    summary: &mcap::Summary,
    keep_ids: bool,
    warnings: &mut Vec<String>,
) -> Result<BTreeMap<u16, u16>> {
    let mut ids = BTreeMap::new();
    let mut channels: Vec<_> = summary.channels.values().collect();
    channels.sort_by_key(|c| c.id);
    for c in channels {
        if c.topic.starts_with(names::PROCESS_PREFIX) {
            let count = summary
                .stats
                .as_ref()
                .and_then(|s| s.channel_message_counts.get(&c.id))
                .copied()
                .unwrap_or(0);
            warnings.push(format!(
                "{}: {count} messages from an earlier scanmap run are not copied; this run writes the topic anew",
                c.topic
            ));
            continue;
        }
        let schema_id = match &c.schema {
            Some(s) if keep_ids => log.add_schema_with_id(s.id, &s.name, &s.encoding, &s.data)?,
            Some(s) => log.add_schema(&s.name, &s.encoding, &s.data),
            None => 0,
        };
        let (topic, encoding, metadata) = (&c.topic, &c.message_encoding, &c.metadata);
        let id = if keep_ids {
            log.add_raw_channel_with_id(c.id, topic, schema_id, encoding, metadata)?
        } else {
            log.add_raw_channel(topic, schema_id, encoding, metadata)?
        };
        ids.insert(c.id, id);
    }
    Ok(ids)
}

fn add_channels(log: &mut LogWriter, windows: &[usize]) -> Result<Channels> {
    let mut sizes: Vec<usize> = windows.iter().copied().filter(|&n| n > 0).collect();
    sizes.sort_unstable();
    sizes.dedup();
    Ok(Channels {
        points_world: log.add_channel::<PointCloud2>(names::POINTS_WORLD_TOPIC)?,
        grid_scan: log.add_channel::<OccupancyGrid>(names::GRID_SCAN_TOPIC)?,
        windows: sizes
            .into_iter()
            .map(|n| {
                Ok((
                    n,
                    log.add_channel::<OccupancyGrid>(&names::grid_window_topic(n))?,
                ))
            })
            .collect::<Result<_>>()?,
        grid_map: log.add_channel::<OccupancyGrid>(names::GRID_MAP_TOPIC)?,
        trajectory: log.add_channel::<PathMsg>(names::TRAJECTORY_TOPIC)?,
        map_points: log.add_channel::<PointCloud2>(names::MAP_POINTS_TOPIC)?,
    })
}

/// A picture file name for a grid topic and scan: `/scanmap/grid/window_5`, 12 →
/// `grid_window_5_000012`.
fn picture_name(topic: &str, scan: usize) -> String {
    format!(
        "{}_{scan:06}",
        topic
            .trim_start_matches(names::PROCESS_PREFIX)
            .replace('/', "_")
    )
}

impl Run<'_> {
    fn warn(&mut self, message: String, events: &mut dyn FnMut(Event)) {
        events(Event::Warning(&message));
        self.summary_warnings.push(message);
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

    fn ingest(&mut self, message: &InputMessage<'_>, events: &mut dyn FnMut(Event)) -> Result<()> {
        let topic = message.channel.topic.as_str();
        let schema = message
            .channel
            .schema
            .as_ref()
            .map_or("", |s| s.name.as_str());
        if (topic == names::TF_TOPIC || topic == names::TF_STATIC_TOPIC)
            && is_type(schema, TFMessage::TYPE_NAME)
        {
            match ros2::cdr::decode::<TFMessage>(message.data, TFMessage::TYPE_NAME) {
                Ok(tf) => {
                    for why in self.tf.insert(&tf, topic == names::TF_STATIC_TOPIC) {
                        self.fault(
                            format!("{topic} at log time {}: {why}", message.log_time),
                            events,
                        )?;
                    }
                }
                Err(e) => self.fault(
                    format!("{topic} at log time {}: {e}", message.log_time),
                    events,
                )?,
            }
            return Ok(());
        }
        if topic != self.cloud_topic {
            return Ok(());
        }
        self.clouds += 1;
        while let Some(spent) = self.voxels.spent() {
            if self.buffers.points.len() <= 2 * IN_FLIGHT {
                self.buffers.points.push(spent);
            }
        }
        let points = self.buffers.points.pop().unwrap_or_default();
        match decode_cloud(message, points) {
            Ok((header, points)) => self.pending.push_back(Pending {
                index: self.clouds - 1,
                log_time: message.log_time,
                stamp: header.stamp,
                frame: header.frame_id.trim_start_matches('/').to_string(),
                points,
            }),
            Err(fault) => {
                self.malformed += 1;
                self.fault(
                    format!("{topic} at log time {}: skipped: {fault}", message.log_time),
                    events,
                )?;
            }
        }
        Ok(())
    }

    /// Maps the waiting clouds whose pose can be looked up (all of them at the end), in order.
    /// A cloud waits until TF reaches from its frame to the world frame and past its stamp, or
    /// until the log is `tf_wait_ns` past it (longer for slow TF: see [`ProcessParams`]).
    fn drain(&mut self, at_end: bool, events: &mut dyn FnMut(Event)) -> Result<()> {
        while let Some(front) = self.pending.front() {
            let stamp = front.stamp.to_nanos();
            let world = self.world_frame.clone().or_else(|| {
                self.tf
                    .has_frame(WORLD_FRAME)
                    .then(|| WORLD_FRAME.to_string())
            });
            let wait = world.as_deref().map_or(self.params.tf_wait_ns, |w| {
                let slow = self
                    .tf
                    .sample_interval(&front.frame, w)
                    .map_or(MAX_TF_WAIT_NS, |interval| interval.saturating_mul(2));
                self.params.tf_wait_ns.max(slow.min(MAX_TF_WAIT_NS))
            });
            let forced = at_end
                || self.pending.len() > MAX_WAITING
                || self.last_log_time > front.log_time.saturating_add(wait);
            let posable =
                world.is_some_and(|w| w == front.frame || self.tf.covers(&front.frame, &w, stamp));
            if !(forced || posable) {
                return Ok(());
            }
            let cloud = self.pending.pop_front().expect("front exists");
            self.map_cloud(cloud, events)?;
        }
        Ok(())
    }

    /// The world frame, decided at the first cloud mapped: `--world-frame`, else `world` if TF
    /// has it, else the root of the cloud's TF tree (with a warning).
    fn world_frame_for(&mut self, frame: &str, events: &mut dyn FnMut(Event)) -> String {
        if let Some(world) = &self.world_frame {
            return world.clone();
        }
        let root = self.tf.root_of(frame);
        // A frame with no parent has no pose: lookups in `world` then fail and say so.
        let world = if self.tf.has_frame(WORLD_FRAME) || root == frame {
            WORLD_FRAME.to_string()
        } else {
            self.warn(
                format!(
                    "no frame {WORLD_FRAME:?} in TF; using the root frame {root:?} as the world"
                ),
                events,
            );
            root
        };
        self.world_frame = Some(world.clone());
        world
    }

    /// Poses a cloud and starts its registration and observation on the thread pool; finishes
    /// the oldest scans in flight beyond [`IN_FLIGHT`].
    fn map_cloud(&mut self, cloud: Pending, events: &mut dyn FnMut(Event)) -> Result<()> {
        let world = self.world_frame_for(&cloud.frame, events);
        let stamp_ns = cloud.stamp.to_nanos();
        let world_from_sensor = match self.tf.lookup(&world, &cloud.frame, stamp_ns) {
            Ok(pose) => pose,
            Err(e) => {
                self.unposed += 1;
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
        let at = ScanTime {
            index: cloud.index,
            log_time: cloud.log_time,
            stamp: cloud.stamp,
        };
        let (sender, prepared) = std::sync::mpsc::sync_channel(1);
        let mapper = self.params.mapper.clone();
        let sensor_frame = cloud.frame.clone();
        let frame = world.clone();
        let bytes = self.buffers.bytes.pop().unwrap_or_default();
        let hash = self.log.is_uncompressed();
        let voxels = ToVoxels {
            feed: self.voxels.feed(),
            scan: self.scans + self.in_flight.len() + 1,
            keep: self.observer.is_some(),
        };
        rayon::spawn(move || {
            let prepared = prepare(
                cloud,
                world_from_sensor,
                &frame,
                &mapper,
                bytes,
                hash,
                voxels,
            );
            let _ = sender.send(prepared);
        });
        self.in_flight.push_back(InFlight {
            at,
            world,
            frame: sensor_frame,
            world_from_sensor,
            prepared,
        });
        while self.in_flight.len() > IN_FLIGHT {
            self.finish_scan()?;
        }
        Ok(())
    }

    /// Asks the voxel thread for the rest of its cloud once it has every scan, which are all
    /// on their way: it gathers them while this thread finishes the scans in flight.
    fn request_rest(&mut self) -> Result<()> {
        let scans = self.scans + self.in_flight.len();
        if scans > 0 {
            self.voxels
                .request_points(scans)
                .map_err(|_| self.voxels_stopped())?;
        }
        Ok(())
    }

    /// Finishes every scan in flight.
    fn finish_scans(&mut self) -> Result<()> {
        while !self.in_flight.is_empty() {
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
        let Prepared {
            points,
            count,
            observation,
            registered,
            registered_crc,
        } = prepared;
        if let (Some(observer), Some(points)) = (self.observer.as_deref_mut(), points) {
            let stamp = scan.at.stamp.to_nanos();
            if self.scans == 0 {
                let fixed = self.tf.static_children(&scan.frame);
                observer.frames(&scan.world, &scan.frame, &fixed)?;
            }
            observer.scan(scan.at.index, stamp, &scan.world_from_sensor, &points)?;
        }
        self.scans += 1;
        self.points += count as u64;
        // On this thread: a join would queue behind the pool's work on later scans.
        let grids = self.mapper.add(observation);
        self.trajectory.push(PoseStamped {
            header: Header {
                stamp: scan.at.stamp,
                frame_id: scan.world.clone(),
            },
            pose: (&scan.world_from_sensor).into(),
        });
        self.write_scan(&scan.at, registered?, registered_crc, grids)?;
        for spent in self.log.take_returned() {
            self.buffers.recycle(spent);
        }
        if self.voxels.evicts_after(self.scans) {
            self.publish_voxels_behind(&scan.at, &scan.world)?;
        }
        if is_map_scan(self.scans, self.params.map_every.max(1)) {
            self.publish_map(&scan.at, &scan.world)?;
        }
        self.last_scan = Some(scan.at);
        Ok(())
    }

    fn voxels_stopped(&self) -> Error {
        Error::Log {
            path: self.input.clone(),
            message: "the voxel map's thread stopped".into(),
        }
    }

    /// Writes a grid message (and its picture) at the time of scan `at`.
    fn write_grid(
        &mut self,
        channel: u16,
        topic: &str,
        at: &ScanTime,
        window: &GridWindow,
        cells: Vec<i8>,
    ) -> Result<()> {
        if let Some(pictures) = &mut self.pictures {
            pictures.grid(&picture_name(topic, at.index), window, &cells)?;
        }
        if let Some(observer) = self.observer.as_deref_mut() {
            observer.grid(at.index, at.stamp.to_nanos(), topic, window, &cells)?;
        }
        let world = self
            .world_frame
            .clone()
            .unwrap_or_else(|| WORLD_FRAME.to_string());
        let grid: OccupancyGrid = window.to_message(cells, &world, at.stamp);
        let data = ros2::cdr::encode_with_capacity(&grid, grid.data.len() + 256)?;
        let log_time = at.log_time;
        self.log.write(channel, log_time, &data)?;
        self.added += 1;
        Ok(())
    }

    fn write_scan(
        &mut self,
        at: &ScanTime,
        registered: Vec<u8>,
        crc: Option<crc32fast::Hasher>,
        grids: ScanGrids,
    ) -> Result<()> {
        self.log
            .write_owned(self.channels.points_world, at.log_time, registered, crc)?;
        self.added += 1;
        let (window, cells) = grids.scan;
        self.write_grid(
            self.channels.grid_scan,
            names::GRID_SCAN_TOPIC,
            at,
            &window,
            cells,
        )?;
        for (n, cells) in grids.windows {
            let channel = self.channels.windows[&n];
            self.write_grid(channel, &names::grid_window_topic(n), at, &window, cells)?;
        }
        Ok(())
    }

    /// Publishes voxel map points on `/scanmap/map_points` (and adds them to the top view).
    fn publish_map_points(&mut self, at: &ScanTime, world: &str, points: &[Point]) -> Result<()> {
        if let Some(view) = &mut self.top_view {
            view.add(points);
        }
        if let Some(observer) = self.observer.as_deref_mut() {
            observer.map_points(at.index, at.stamp.to_nanos(), points)?;
        }
        let cloud = pointcloud::xyzi_cloud(points, world, at.stamp);
        let data = ros2::cdr::encode_with_capacity(&cloud, points.len() * 16 + 256)?;
        self.log
            .write(self.channels.map_points, at.log_time, &data)?;
        self.added += 1;
        Ok(())
    }

    /// Publishes the voxels left behind (more than half the extent away and not seen in the
    /// last `--map-every` scans; then forgotten), at the time of scan `at`.
    fn publish_voxels_behind(&mut self, at: &ScanTime, world: &str) -> Result<()> {
        let far = self.voxels.evicted().map_err(|_| self.voxels_stopped())?;
        if !far.is_empty() {
            self.publish_map_points(at, world, &far)?;
        }
        Ok(())
    }

    /// Publishes the map and the trajectory so far at the time of scan `at`.
    fn publish_map(&mut self, at: &ScanTime, world: &str) -> Result<()> {
        self.map_published_at = self.scans;
        if let Some((window, cells)) = self.mapper.map() {
            self.write_grid(
                self.channels.grid_map,
                names::GRID_MAP_TOPIC,
                at,
                &window,
                cells,
            )?;
        }
        let path = PathMsg {
            header: Header {
                stamp: at.stamp,
                frame_id: world.into(),
            },
            poses: self.trajectory.clone(),
        };
        self.log
            .write_message(self.channels.trajectory, at.log_time, &path)?;
        self.added += 1;
        Ok(())
    }

    fn finish(mut self, output: &Path, started: Instant) -> Result<ProcessSummary> {
        let world = self
            .world_frame
            .clone()
            .unwrap_or_else(|| WORLD_FRAME.to_string());
        if let Some(at) = self.last_scan.take() {
            // Asked for by `request_rest`.
            if self.map_published_at != self.scans {
                self.publish_map(&at, &world)?;
            }
            let rest = self.voxels.points().map_err(|_| self.voxels_stopped())?;
            self.publish_map_points(&at, &world, &rest)?;
            if let (Some(pictures), Some((window, cells))) = (&mut self.pictures, self.mapper.map())
            {
                pictures.final_map(&window, &cells)?;
                if let Some(view) = &self.top_view {
                    pictures.top_down(&window, view)?;
                }
            }
        }
        if self.scans == 0 {
            return Err(Error::Log {
                path: self.input.clone(),
                message: if self.clouds == 0 {
                    format!("no messages on {}", self.cloud_topic)
                } else {
                    format!(
                        "every cloud on {} failed ({} malformed, {} without a pose); nothing written",
                        self.cloud_topic, self.malformed, self.unposed
                    )
                },
            });
        }
        let output_bytes = self.log.finish()?;
        let pictures = self.pictures.as_ref().map_or(0, |p| p.written());
        let png_dir = self.pictures.map(|p| p.commit()).transpose()?;
        let seconds = started.elapsed().as_secs_f64();
        Ok(ProcessSummary {
            input: self.input,
            output: output.into(),
            cloud_topic: self.cloud_topic,
            world_frame: world,
            method: self.params.mapper.method,
            clouds: self.clouds,
            scans: self.scans,
            malformed: self.malformed,
            unposed: self.unposed,
            points: self.points,
            copied: self.copied,
            added: self.added,
            output_bytes,
            png_dir,
            pictures,
            seconds,
            scans_per_s: self.scans as f64 / seconds.max(1e-9),
            warnings: self.summary_warnings,
        })
    }
}

/// A cloud's header and its finite points in its own frame, or why not.
pub(crate) fn decode_cloud(
    message: &InputMessage<'_>,
    mut points: Vec<Point>,
) -> std::result::Result<(Header, Vec<Point>), String> {
    if message.channel.message_encoding != ros2::MESSAGE_ENCODING {
        return Err(format!(
            "message encoding {:?} is not cdr",
            message.channel.message_encoding
        ));
    }
    let cloud: PointCloud2 =
        ros2::cdr::decode(message.data, PointCloud2::TYPE_NAME).map_err(|e| e.to_string())?;
    let layout = Layout::of(&cloud).map_err(|e| e.to_string())?;
    layout.points_into(cloud.data, &mut points);
    Ok((cloud.header.clone(), points))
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

    #[test]
    fn picture_names_follow_topics() {
        assert_eq!(
            picture_name("/scanmap/grid/window_5", 12),
            "grid_window_5_000012"
        );
        assert_eq!(picture_name(names::GRID_SCAN_TOPIC, 0), "grid_scan_000000");
    }
}
