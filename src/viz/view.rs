//! `scanmap view`: a converted or a processed log, shown in Rerun.
//!
//! Two passes over the log: the first reads TF and where each cloud is (log time, stamp,
//! frame), the second logs each scan posed from TF. A processed log (one with
//! `/scanmap/points_world`) brings its registered clouds, grids and voxel map; a converted one
//! is registered here, and has no grids (run `process`, or `process --rerun`, for those).

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::logger::{LoggerParams, SceneLogger, Sink};
use crate::error::{Error, Result};
use crate::grid::GridWindow;
use crate::input;
use crate::mcap_io::{InputMessage, LogEvent};
use crate::names::{self, GridKind};
use crate::octomap;
use crate::register::register;
use crate::ros1;
use crate::ros2::markers::{MarkerArray, Ros1MarkerArray};
use crate::ros2::{self, OccupancyGrid, Odometry, PointCloud2, RosMessage};
use crate::source::Source;
use crate::tf::{TfBuffer, TfParams};

/// Threads reading and decompressing chunks ahead: logging leaves a core idle, and two keep
/// it busy.
const READERS: usize = 2;

/// What `view` reads and shows.
#[derive(Debug, Clone, Default)]
pub struct ViewParams {
    /// The cloud topic; default the log's only PointCloud2 topic (but `process`'s own).
    pub cloud_topic: Option<String>,
    /// The fixed frame; default `world`, or the root of the clouds' TF tree.
    pub world_frame: Option<String>,
    /// Display options.
    pub logger: LoggerParams,
}

/// What a `view` run logged.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ViewSummary {
    /// The log read.
    pub input: PathBuf,
    /// The `.rrd` written, if saving.
    pub output: Option<PathBuf>,
    /// Whether the log was processed (its grids and registered clouds were shown).
    pub processed: bool,
    /// Scans logged.
    pub scans: usize,
    /// Points logged.
    pub points: u64,
    /// Grids logged.
    pub grids: usize,
    /// Clouds skipped for want of a pose.
    pub unposed: usize,
    /// Wall time.
    pub seconds: f64,
    /// Every warning, in order.
    pub warnings: Vec<String>,
}

/// Where a cloud of the log is.
#[derive(Debug, Clone)]
struct Cloud {
    index: usize,
    stamp_ns: u64,
    frame: String,
}

/// Logs the log at `input` to `sink`; `warn` hears each warning as it happens.
pub fn view(
    input: &Path,
    sink: &Sink,
    params: &ViewParams,
    warn: &mut dyn FnMut(&str),
) -> Result<ViewSummary> {
    let started = Instant::now();
    if let Sink::Save(output) = sink {
        crate::source::reads(input).refuse(output)?;
    }
    let reader = Source::open(input, false)?;
    let cloud_topic =
        input::choose_cloud_topic(reader.summary(), params.cloud_topic.as_deref(), input)?;
    let processed = reader
        .summary()
        .channels
        .values()
        .any(|c| c.topic == names::POINTS_WORLD_TOPIC);
    let mut warnings = Vec::new();
    let mut note = |message: String, warnings: &mut Vec<String>| {
        warn(&message);
        warnings.push(message);
    };
    for w in reader.warnings() {
        note(format!("{}: {w}", input.display()), &mut warnings);
    }

    // Pass 1: the whole TF history, and each cloud's stamp and frame by log time.
    let mut tf = TfBuffer::new(TfParams {
        history_ns: u64::MAX,
        ..TfParams::default()
    });
    // By log time, each in log order: two clouds may share one.
    let mut clouds: HashMap<u64, VecDeque<Cloud>> = HashMap::new();
    let mut count = 0;
    // Only the chunks holding these are read: a processed log's own chunks are left alone.
    let wanted = [
        names::TF_TOPIC,
        names::TF_STATIC_TOPIC,
        cloud_topic.as_str(),
    ];
    reader.for_each_read_ahead_of(Some(&wanted), READERS, |event| {
        let message = match event {
            LogEvent::Message(message) => message,
            LogEvent::Damaged(fault) => {
                note(format!("{}: {fault}", input.display()), &mut warnings);
                return Ok(());
            }
            LogEvent::Chunk(_) => return Ok(()),
        };
        let topic = message.channel.topic.as_str();
        if let Some(faults) = input::take_tf(&mut tf, &message) {
            for fault in faults {
                note(fault, &mut warnings);
            }
        } else if topic == cloud_topic {
            match input::decode::<PointCloud2>(&message, PointCloud2::TYPE_NAME) {
                Ok(cloud) => {
                    clouds
                        .entry(message.log_time)
                        .or_default()
                        .push_back(Cloud {
                            index: count,
                            stamp_ns: cloud.header.stamp.to_nanos(),
                            frame: cloud.header.frame_id.trim_start_matches('/').to_string(),
                        });
                    count += 1;
                }
                Err(e) => note(
                    format!("{topic} at log time {}: skipped: {e}", message.log_time),
                    &mut warnings,
                ),
            }
        }
        Ok(())
    })?;
    if clouds.is_empty() {
        return Err(Error::Log {
            path: input.into(),
            message: format!("no clouds on {cloud_topic} to show"),
        });
    }
    let first_frame = clouds
        .values()
        .flatten()
        .min_by_key(|c| c.index)
        .map(|c| c.frame.clone())
        .unwrap_or_default();
    let world = input::world_frame(params.world_frame.as_deref(), &tf, &first_frame)
        .name()
        .to_string();

    // Pass 2: each scan posed, with what `process` made of it.
    let mut logger = SceneLogger::new(sink, params.logger.clone())?;
    logger.frames(&world, &first_frame, &tf.static_children(&first_frame))?;
    let points_topic = if processed {
        names::POINTS_WORLD_TOPIC
    } else {
        cloud_topic.as_str()
    };
    let (mut unposed, mut grids) = (0, 0);
    let mut latest = (0usize, 0u64);
    let mut world_from_odom = None;
    reader.for_each_read_ahead_of(None, READERS, |event| {
        let LogEvent::Message(message) = event else {
            return Ok(());
        };
        let topic = message.channel.topic.as_str();
        if topic == points_topic {
            // The clouds of pass 1 come again in the same order; what else a scan brings (its
            // grids, the map's increments) comes after it, at its log time.
            let Some(cloud) = clouds
                .get_mut(&message.log_time)
                .and_then(VecDeque::pop_front)
            else {
                return Ok(());
            };
            latest = (cloud.index, cloud.stamp_ns);
            let pose = match tf.lookup(&world, &cloud.frame, cloud.stamp_ns) {
                Ok(pose) => pose,
                Err(e) => {
                    unposed += 1;
                    note(
                        format!(
                            "{topic} at log time {}: skipped: no pose for frame {:?}: {e}",
                            message.log_time, cloud.frame
                        ),
                        &mut warnings,
                    );
                    return Ok(());
                }
            };
            let Some(mut points) = cloud_points(&message, &mut |m| note(m, &mut warnings)) else {
                return Ok(());
            };
            if !processed {
                register(&mut points, &pose);
            }
            logger.scan(cloud.index, cloud.stamp_ns, &pose, &points)?;
        } else if let Some(kind) = GridKind::of_topic(topic) {
            match ros2::cdr::decode::<OccupancyGrid>(message.data, OccupancyGrid::TYPE_NAME)
                .ok()
                .and_then(|g| Some((GridWindow::of_message(&g)?, g)))
            {
                Some((window, grid)) => {
                    grids += 1;
                    logger.grid(latest.0, latest.1, kind, &window, &grid.data)?;
                }
                None => note(
                    format!(
                        "{topic} at log time {}: skipped: not a world-aligned OccupancyGrid",
                        message.log_time
                    ),
                    &mut warnings,
                ),
            }
        } else if topic == names::ODOMETRY_TOPIC
            && let Ok(odometry) = ros2::cdr::decode::<Odometry>(message.data, Odometry::TYPE_NAME)
        {
            // Scan matching's path beside TF's, when they are two: from where TF has the
            // first scan it posed.
            // With loop closure, scanmap's odometry frame hangs below the world in TF: the
            // path TF gives is the corrected one, and odometry's is not shown again.
            let stamp = odometry.header.stamp.to_nanos();
            let in_tf = tf.lookup(&world, &odometry.header.frame_id, stamp).is_ok();
            if odometry.header.frame_id != world && !in_tf {
                let odom_from_sensor = odometry.pose.pose.to_isometry();
                let sensor = odometry.child_frame_id.trim_start_matches('/');
                if world_from_odom.is_none() {
                    world_from_odom = tf
                        .lookup(&world, sensor, stamp)
                        .ok()
                        .map(|world_from_sensor| world_from_sensor * odom_from_sensor.inverse());
                }
                if let Some(world_from_odom) = world_from_odom {
                    logger.odometry_pose(latest.0, stamp, &(world_from_odom * odom_from_sensor))?;
                }
            }
        } else if topic == names::MAP_POINTS_TOPIC
            && let Some(points) = cloud_points(&message, &mut |m| note(m, &mut warnings))
        {
            logger.map_points(latest.0, latest.1, &points)?;
        } else if topic == names::OCTOMAP_TOPIC && params.logger.voxels {
            let tree =
                input::decode::<ros2::Octomap>(&message, ros2::Octomap::TYPE_NAME).and_then(|m| {
                    let what = format!("{topic} at log time {}", message.log_time);
                    octomap::tree_of(&m, what.as_ref())
                });
            match tree {
                Ok(tree) => {
                    let occupied = tree.centres(true);
                    logger.voxels(latest.0, latest.1, &occupied, tree.resolution())?;
                }
                Err(e) => note(
                    format!("{topic} at log time {}: skipped: {e}", message.log_time),
                    &mut warnings,
                ),
            }
        } else if topic == names::LOOP_CLOSURES_TOPIC {
            match closure_lines(&message) {
                Ok(lines) => logger.loop_closures(latest.0, latest.1, &lines)?,
                Err(e) => note(
                    format!("{topic} at log time {}: skipped: {e}", message.log_time),
                    &mut warnings,
                ),
            }
        }
        Ok(())
    })?;
    let (scans, points) = (logger.scans, logger.points);
    let output = logger.finish()?;
    Ok(ViewSummary {
        input: input.into(),
        output,
        processed,
        scans,
        points,
        grids,
        unposed,
        seconds: started.elapsed().as_secs_f64(),
        warnings,
    })
}

/// The lines of a `MarkerArray` of loop closures (each marker's points in pairs), ROS 2 or
/// ROS 1.
fn closure_lines(message: &InputMessage<'_>) -> Result<Vec<[[f64; 3]; 2]>> {
    let name = MarkerArray::TYPE_NAME;
    let points: Vec<Vec<ros2::Point>> =
        if message.channel.message_encoding == ros1::MESSAGE_ENCODING {
            let array: Ros1MarkerArray = input::decode(message, name)?;
            array.markers.into_iter().map(|m| m.points).collect()
        } else {
            let array: MarkerArray = input::decode(message, name)?;
            array.markers.into_iter().map(|m| m.points).collect()
        };
    let xyz = |p: &ros2::Point| [p.x, p.y, p.z];
    Ok(points
        .iter()
        .flat_map(|points| points.chunks_exact(2).map(|ab| [xyz(&ab[0]), xyz(&ab[1])]))
        .collect())
}

/// A cloud message's finite points, or a warning.
fn cloud_points(
    message: &InputMessage<'_>,
    warn: &mut dyn FnMut(String),
) -> Option<Vec<crate::pointcloud::Point>> {
    match input::decode_cloud(message, Vec::new()) {
        Ok((_, points)) => Some(points),
        Err(fault) => {
            warn(format!(
                "{} at log time {}: skipped: {fault}",
                message.channel.topic, message.log_time
            ));
            None
        }
    }
}
