//! The one Rerun logging path: `scanmap view` and `process --rerun` both drive a
//! [`SceneLogger`] scan by scan.

use std::path::PathBuf;
use std::sync::Arc;

use rerun::blueprint::{
    Blueprint, BlueprintActivation, Horizontal, Spatial2DView, Spatial3DView, TextDocumentView,
    TimePanel, Vertical,
};
use rerun::{RecordingStream, RecordingStreamBuilder};

use super::entities::*;
use crate::error::{Error, Result};
use crate::grid::GridWindow;
use crate::math::Isometry;
use crate::names::GridKind;
use crate::output::AtomicFile;
use crate::pointcloud::Point;

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    /// An `.rrd` file, written under a temporary name and renamed when complete.
    Save(PathBuf),
    /// A viewer started from the `rerun` on PATH (`pip install rerun-sdk==0.36.3`).
    Spawn,
    /// A running viewer at a gRPC URL (default `rerun+http://127.0.0.1:9876/proxy`).
    Connect(Option<String>),
}

impl std::str::FromStr for Sink {
    type Err = String;

    /// `save:OUT.rrd`, `spawn`, `connect` or `connect:URL`.
    fn from_str(s: &str) -> std::result::Result<Sink, String> {
        match s.split_once(':') {
            Some(("save", path)) if !path.is_empty() => Ok(Sink::Save(path.into())),
            Some(("connect", url)) if !url.is_empty() => Ok(Sink::Connect(Some(url.into()))),
            None if s == "spawn" => Ok(Sink::Spawn),
            None if s == "connect" => Ok(Sink::Connect(None)),
            _ => Err(format!(
                "{s:?} is not save:OUT.rrd, spawn, connect or connect:URL"
            )),
        }
    }
}

/// What the logger shows.
#[derive(Debug, Clone)]
pub struct LoggerParams {
    /// Show at most this many points of each scan (evenly spaced); default all. Only the display
    /// is decimated, never an MCAP output.
    pub max_points: Option<usize>,
    /// Show the 3D map's occupied voxels. Default on.
    pub voxels: bool,
}

impl Default for LoggerParams {
    fn default() -> Self {
        LoggerParams {
            max_points: None,
            voxels: true,
        }
    }
}

/// A Rerun recording of a drive: scans, poses, the path, grids and the voxel map on the `scan`
/// and `time` timelines.
pub struct SceneLogger {
    rec: RecordingStream,
    file: Option<AtomicFile>,
    params: LoggerParams,
    path: Stretches,
    /// The path scan matching estimated, when the log has TF's too.
    odometry_path: Stretches,
    increments: usize,
    ground: Option<f32>,
    framed: bool,
    /// Scans logged.
    pub scans: usize,
    /// Points logged (after decimation).
    pub points: u64,
}

fn viewer_error(e: impl std::fmt::Display) -> Error {
    Error::Viewer {
        message: e.to_string(),
    }
}

/// The layout: the world in 3D beside the map in 2D and the frames; the `scan` timeline,
/// played at the LiDAR's 10 Hz.
fn blueprint() -> Blueprint {
    Blueprint::new(Horizontal::new([
        Spatial3DView::new("Scan, path and grids")
            .with_origin(WORLD)
            .into(),
        Vertical::new([
            Spatial2DView::new("Map").with_origin(MAP_IMAGE).into(),
            TextDocumentView::new("Frames")
                .with_origin(CALIBRATION)
                .into(),
        ])
        .into(),
    ]))
    .with_time_panel(
        TimePanel::new()
            .with_timeline(SCAN_TIMELINE)
            .with_fps(SCAN_FPS),
    )
}

/// Colour of a point `dz` metres above the sensor.
/// A cloud of `points` coloured by `colour`, every point `radius` wide, with its positions'
/// and colours' arrays built directly. `Points3D::new` and `with_colors` would build them
/// through an `Option` for every point, and copy them twice more.
fn cloud<'p>(
    points: impl ExactSizeIterator<Item = &'p Point> + Clone,
    colour: impl Fn(&Point) -> rerun::Color,
    radius: f32,
) -> rerun::Points3D {
    use rerun::external::arrow::array::{FixedSizeListArray, Float32Array, UInt32Array};
    use rerun::external::arrow::datatypes::{DataType, Field};
    let mut xyz = Vec::with_capacity(3 * points.len());
    for p in points.clone() {
        xyz.extend_from_slice(&p[..3]);
    }
    let colours: Vec<u32> = points.map(|p| colour(p).0.0).collect();
    let positions = FixedSizeListArray::new(
        Arc::new(Field::new("item", DataType::Float32, false)),
        3,
        Arc::new(Float32Array::from(xyz)),
        None,
    );
    let mut cloud = rerun::Points3D::update_fields().with_radii([radius]);
    cloud.positions = Some(rerun::SerializedComponentBatch::new(
        Arc::new(positions),
        rerun::Points3D::descriptor_positions(),
    ));
    cloud.colors = Some(rerun::SerializedComponentBatch::new(
        Arc::new(UInt32Array::from(colours)),
        rerun::Points3D::descriptor_colors(),
    ));
    cloud
}

fn height_colour(dz: f32) -> rerun::Color {
    let t = (dz - HEIGHT_SPAN.0) / (HEIGHT_SPAN.1 - HEIGHT_SPAN.0);
    let c = crate::png::ramp(t.clamp(0.0, 1.0));
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

impl SceneLogger {
    /// Starts a recording into `sink`.
    pub fn new(sink: &Sink, params: LoggerParams) -> Result<SceneLogger> {
        let builder = RecordingStreamBuilder::new("scanmap");
        let (rec, file) = match sink {
            Sink::Save(path) => {
                if crate::output::is_special(path) {
                    return Err(Error::Output {
                        path: path.clone(),
                        message: "is a device, a FIFO or a socket: the Rerun SDK writes a \
                                  recording to a file it can name, and cannot tell a failed \
                                  write there; save to a regular file"
                            .into(),
                    });
                }
                let file = AtomicFile::create(path)?;
                let rec = builder.save(file.path()).map_err(viewer_error)?;
                (rec, Some(file))
            }
            Sink::Spawn => {
                let rec = builder.spawn().map_err(|e| Error::Viewer {
                    message: format!(
                        "cannot start the viewer ({e}); install it with \
                         `pip install rerun-sdk==0.36.3`, or save a file with --save"
                    ),
                })?;
                (rec, None)
            }
            Sink::Connect(url) => {
                let rec = match url {
                    Some(url) => builder.connect_grpc_opts(url.clone()),
                    None => builder.connect_grpc(),
                }
                .map_err(viewer_error)?;
                (rec, None)
            }
        };
        rec.log_static(WORLD, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(viewer_error)?;
        blueprint()
            .send(&rec, BlueprintActivation::default())
            .map_err(viewer_error)?;
        Ok(SceneLogger {
            rec,
            file,
            params,
            path: Stretches::new(TRAJECTORY, TRAJECTORY_COLOR),
            odometry_path: Stretches::new(ODOMETRY_PATH, ODOMETRY_PATH_COLOR),
            increments: 0,
            ground: None,
            framed: false,
            scans: 0,
            points: 0,
        })
    }

    fn at(&self, index: usize, stamp_ns: u64) {
        self.rec.set_time_sequence(SCAN_TIMELINE, index as i64);
        self.rec
            .set_timestamp_nanos_since_epoch(TIME_TIMELINE, stamp_ns as i64);
    }

    fn log(&self, entity: &str, what: &impl rerun::AsComponents) -> Result<()> {
        self.rec.log(entity, what).map_err(viewer_error)
    }

    /// Logs, once and as static, the frame names and the fixed transforms below the sensor
    /// (`(child frame, sensor_from_child)`), e.g. KITTI's camera.
    pub fn frames(
        &mut self,
        world: &str,
        sensor: &str,
        fixed: &[(String, Isometry)],
    ) -> Result<()> {
        if std::mem::replace(&mut self.framed, true) {
            return Ok(());
        }
        let mut text = format!(
            "# Frames\n\n- world frame: `{world}` (entity `{WORLD}`, z up)\n\
             - sensor frame: `{sensor}` (entity `{SENSOR}`, posed per scan from TF)\n"
        );
        for (child, sensor_from_child) in fixed {
            let entity = format!("{SENSOR}/{child}");
            self.rec
                .log_static(entity.as_str(), &transform(sensor_from_child))
                .map_err(viewer_error)?;
            let t = sensor_from_child.translation.vector;
            let q = sensor_from_child.rotation.coords;
            text.push_str(&format!(
                "- fixed frame `{child}` (entity `{entity}`): {sensor} ← {child} translation \
                 ({:.4}, {:.4}, {:.4}) m, rotation xyzw ({:.5}, {:.5}, {:.5}, {:.5})\n",
                t.x, t.y, t.z, q.x, q.y, q.z, q.w
            ));
        }
        self.rec
            .log_static(CALIBRATION, &rerun::TextDocument::from_markdown(text))
            .map_err(viewer_error)
    }

    /// Logs scan `index` at `stamp_ns`: the sensor pose, the scan's world-frame `points`
    /// coloured by height above the sensor, and the path so far.
    pub fn scan(
        &mut self,
        index: usize,
        stamp_ns: u64,
        world_from_sensor: &Isometry,
        points: &[Point],
    ) -> Result<()> {
        self.at(index, stamp_ns);
        let sensor = world_from_sensor.translation.vector;
        let sz = sensor.z as f32;
        self.log(SENSOR, &transform(world_from_sensor))?;
        self.log(SENSOR, &rerun::TransformAxes3D::new(AXIS_LENGTH))?;
        let stride = match self.params.max_points {
            Some(max) if max > 0 && points.len() > max => points.len().div_ceil(max),
            _ => 1,
        };
        let shown: Vec<&Point> = points.iter().step_by(stride).collect();
        self.ground = ground_below(&shown, sensor.x as f32, sensor.y as f32).or(self.ground);
        self.log(
            SCAN_POINTS,
            &cloud(
                shown.iter().copied(),
                |p| height_colour(p[2] - sz),
                POINT_RADIUS,
            ),
        )?;
        self.scans += 1;
        self.points += shown.len() as u64;

        let point = [sensor.x as f32, sensor.y as f32, sensor.z as f32];
        for (entity, line) in self.path.push(point) {
            self.log(&entity, &line)?;
        }
        Ok(())
    }

    /// Logs the pose scan matching estimated for scan `index` (`world_from_sensor`, placed in
    /// the world of TF's path), as a second path beside TF's.
    pub fn odometry_pose(
        &mut self,
        index: usize,
        stamp_ns: u64,
        world_from_sensor: &Isometry,
    ) -> Result<()> {
        self.at(index, stamp_ns);
        let t = world_from_sensor.translation.vector;
        for (entity, line) in self
            .odometry_path
            .push([t.x as f32, t.y as f32, t.z as f32])
        {
            self.log(&entity, &line)?;
        }
        Ok(())
    }

    /// Logs a grid of `process` at scan `index`, placed in the world under the ground; the map
    /// also as an image for the 2D view.
    pub fn grid(
        &mut self,
        index: usize,
        stamp_ns: u64,
        kind: GridKind,
        window: &GridWindow,
        cells: &[i8],
    ) -> Result<()> {
        self.at(index, stamp_ns);
        let entity = grid_entity(kind);
        let (drop, order) = grid_drop(kind);
        let z = self.ground.unwrap_or(0.0) - drop;
        let data: Vec<u8> = cells.iter().map(|&c| c as u8).collect();
        let format = rerun::components::ImageFormat::from_color_model(
            [window.width as u32, window.height as u32],
            rerun::ColorModel::L,
            rerun::ChannelDatatype::U8,
        );
        let mut grid = rerun::GridMap::new(data, format, window.resolution as f32)
            .with_translation([
                (window.origin.0 as f64 * window.resolution) as f32,
                (window.origin.1 as f64 * window.resolution) as f32,
                z,
            ])
            .with_colormap(rerun::components::Colormap::RvizMap)
            .with_draw_order(order);
        match kind {
            GridKind::Scan => grid = grid.with_opacity(GRID_OPACITY),
            GridKind::Window(_) => grid = grid.with_opacity(WINDOW_OPACITY),
            GridKind::Map => {}
        }
        self.log(&entity, &grid)?;
        if kind == GridKind::Map {
            let image = crate::png::grid_image(window, cells);
            self.log(
                MAP_IMAGE,
                &rerun::Image::from_elements(
                    image.as_raw(),
                    [image.width(), image.height()],
                    rerun::ColorModel::L,
                ),
            )?;
        }
        Ok(())
    }

    /// Logs an increment of the voxel map cloud at scan `index`: it stays shown beside the
    /// increments before it.
    pub fn map_points(&mut self, index: usize, stamp_ns: u64, points: &[Point]) -> Result<()> {
        self.at(index, stamp_ns);
        let base = self.ground.unwrap_or(0.0) + 1.7;
        let entity = map_points_entity(self.increments);
        self.increments += 1;
        self.log(
            &entity,
            &cloud(
                points.iter(),
                |p| height_colour(p[2] - base),
                MAP_POINT_RADIUS,
            ),
        )
    }

    /// Logs the 3D map's occupied voxels (their centres, and their edge in m) at scan `index`,
    /// as points as wide as a voxel coloured by height: each map replaces the one before.
    pub fn voxels(
        &mut self,
        index: usize,
        stamp_ns: u64,
        centres: &[[f64; 3]],
        size: f64,
    ) -> Result<()> {
        if !self.params.voxels {
            return Ok(());
        }
        self.at(index, stamp_ns);
        let base = self.ground.unwrap_or(0.0) + 1.7;
        let points: Vec<Point> = centres
            .iter()
            .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32, 0.0])
            .collect();
        let colour = |p: &Point| height_colour(p[2] - base);
        self.log(VOXELS, &cloud(points.iter(), colour, 0.5 * size as f32))
    }

    /// Logs the accepted loop closures (a line each between the two places) at the last scan
    /// `index`: shown from then on, beside the path.
    pub fn loop_closures(
        &mut self,
        index: usize,
        stamp_ns: u64,
        lines: &[[[f64; 3]; 2]],
    ) -> Result<()> {
        self.at(index, stamp_ns);
        let strips = lines
            .iter()
            .map(|[a, b]| [a.map(|v| v as f32), b.map(|v| v as f32)]);
        self.log(
            LOOP_CLOSURES,
            &rerun::LineStrips3D::new(strips)
                .with_colors([rerun::Color::from_rgb(
                    LOOP_CLOSURE_COLOR[0],
                    LOOP_CLOSURE_COLOR[1],
                    LOOP_CLOSURE_COLOR[2],
                )])
                .with_radii([0.15f32]),
        )
    }

    /// Completes the recording: the whole path, flushed, and an `.rrd` moved into place.
    /// Returns the file written, if any.
    pub fn finish(mut self) -> Result<Option<PathBuf>> {
        for path in [&mut self.path, &mut self.odometry_path] {
            if let Some((entity, line)) = path.rest() {
                self.rec.log(entity, &line).map_err(viewer_error)?;
            }
        }
        self.rec.flush_blocking().map_err(viewer_error)?;
        drop(self.rec);
        match self.file {
            Some(file) => {
                let destination = file.destination().to_path_buf();
                file.commit()?;
                Ok(Some(destination))
            }
            None => Ok(None),
        }
    }
}

/// A path logged in stretches of [`TRAJECTORY_EVERY`] poses, each an entity of its own below
/// `entity` that stays shown, and the stretch since the last one as `entity/recent`: the
/// recording grows linearly with the log.
struct Stretches {
    entity: &'static str,
    colour: [u8; 3],
    points: Vec<[f32; 3]>,
    published: usize,
    stretches: usize,
}

impl Stretches {
    fn new(entity: &'static str, colour: [u8; 3]) -> Self {
        Stretches {
            entity,
            colour,
            points: Vec::new(),
            published: 0,
            stretches: 0,
        }
    }

    /// Adds a pose; returns what to log.
    fn push(&mut self, point: [f32; 3]) -> Vec<(String, rerun::LineStrips3D)> {
        self.points.push(point);
        let mut out = Vec::new();
        if self.points.len() - self.published >= TRAJECTORY_EVERY || self.points.len() == 1 {
            out.extend(self.stretch());
        }
        let recent = &self.points[self.published.saturating_sub(1)..];
        out.push((
            format!("{}/recent", self.entity),
            self.line(recent.to_vec()),
        ));
        out
    }

    /// The poses since the last stretch, as a stretch, if there are any.
    fn rest(&mut self) -> Option<(String, rerun::LineStrips3D)> {
        (self.published != self.points.len()).then(|| self.stretch())?
    }

    fn stretch(&mut self) -> Option<(String, rerun::LineStrips3D)> {
        let from = self.published.saturating_sub(1);
        let stretch = self.points[from..].to_vec();
        let entity = stretch_entity(self.entity, self.stretches);
        self.stretches += 1;
        self.published = self.points.len();
        Some((entity, self.line(stretch)))
    }

    /// A stretch in the path's colour and width.
    fn line(&self, points: Vec<[f32; 3]>) -> rerun::LineStrips3D {
        let [r, g, b] = self.colour;
        rerun::LineStrips3D::new([points])
            .with_colors([rerun::Color::from_rgb(r, g, b)])
            .with_radii([TRAJECTORY_RADIUS])
    }
}

fn transform(iso: &Isometry) -> rerun::Transform3D {
    let t = iso.translation.vector;
    let q = iso.rotation.coords;
    rerun::Transform3D::from_translation_rotation(
        [t.x as f32, t.y as f32, t.z as f32],
        rerun::Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
    )
}

/// The ground under the sensor at `(x, y)`: the 5th percentile of the heights within 10 m, if
/// there are enough returns there.
fn ground_below(points: &[&Point], x: f32, y: f32) -> Option<f32> {
    let mut near: Vec<f32> = points
        .iter()
        .step_by(7)
        .filter(|p| (p[0] - x).powi(2) + (p[1] - y).powi(2) < 100.0)
        .map(|p| p[2])
        .collect();
    if near.len() < 50 {
        return None;
    }
    let k = near.len() / 20;
    let (_, z, _) = near.select_nth_unstable_by(k, f32::total_cmp);
    Some(*z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cloud_built_directly_is_what_rerun_builds() {
        let points: Vec<Point> = (0..1000)
            .map(|i| {
                let t = i as f32 * 0.37;
                [
                    t.cos() * 20.0,
                    t.sin() * 20.0,
                    (t * 0.1).sin() * 3.0 - 1.0,
                    t,
                ]
            })
            .collect();
        let colour = |p: &Point| height_colour(p[2] + 1.5);
        for points in [&points[..], &points[..1], &[]] {
            let rerun_s = rerun::Points3D::new(points.iter().map(|p| [p[0], p[1], p[2]]))
                .with_colors(points.iter().map(colour))
                .with_radii([0.05]);
            assert_eq!(cloud(points.iter(), colour, 0.05), rerun_s);
        }
        // And it fails when the data differ: another colour.
        let other = rerun::Points3D::new(points.iter().map(|p| [p[0], p[1], p[2]]))
            .with_colors(points.iter().map(|p| height_colour(p[2])))
            .with_radii([0.05]);
        assert_ne!(cloud(points.iter(), colour, 0.05), other);
    }

    #[test]
    fn rerun_targets_parse_and_bad_ones_say_what_is_accepted() {
        assert_eq!("save:a/b.rrd".parse(), Ok(Sink::Save("a/b.rrd".into())));
        assert_eq!("spawn".parse(), Ok(Sink::Spawn));
        assert_eq!("connect".parse(), Ok(Sink::Connect(None)));
        assert_eq!(
            "connect:rerun+http://127.0.0.1:9876/proxy".parse(),
            Ok(Sink::Connect(Some(
                "rerun+http://127.0.0.1:9876/proxy".into()
            )))
        );
        for bad in ["save:", "upload:x", "spawn:now", ""] {
            let err = bad.parse::<Sink>().unwrap_err();
            assert!(err.contains("save:OUT.rrd"), "{bad}: {err}");
        }
    }
}
