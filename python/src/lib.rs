//! `scanmap._scanmap`: the Rust side of the Python package. It runs scanmap's own commands
//! (`scanmap::cli::summary`, the very code the command line runs) and reads logs through
//! `scanmap::source`, each on a thread of its own while Python waits without the GIL and looks
//! for Ctrl-C.

use std::sync::Mutex;
use std::sync::mpsc::{Receiver, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use scanmap::input;
use scanmap::mcap_io::LogEvent;
use scanmap::pointcloud;
use scanmap::ros2::{OccupancyGrid, Path as PathMsg, PointCloud2, RosMessage};
use scanmap::source::Source;

create_exception!(
    _scanmap,
    ScanmapError,
    PyException,
    "An error of scanmap's, with the message the command line prints."
);

/// The message of an error and its causes, as the command line prints them.
fn message(err: &anyhow::Error) -> String {
    let mut text = err.to_string();
    for cause in err.chain().skip(1) {
        text.push_str("\n  caused by: ");
        text.push_str(&cause.to_string());
    }
    text
}

/// Waits for `worker` without the GIL, waking to let Python handle signals: on Ctrl-C the run
/// is asked to stop, and its KeyboardInterrupt raised once it has (leaving no output).
fn wait<T: Send + 'static>(py: Python<'_>, worker: JoinHandle<T>) -> PyResult<T> {
    loop {
        if worker.is_finished() {
            break;
        }
        py.detach(|| std::thread::sleep(Duration::from_millis(20)));
        if let Err(interrupted) = py.check_signals() {
            scanmap::interrupt::request();
            let _ = py.detach(|| worker.join());
            return Err(interrupted);
        }
    }
    worker
        .join()
        .map_err(|_| ScanmapError::new_err("scanmap panicked; please report it"))
}

/// Runs `scanmap ARGV…` (convert, process of one log, or info) and returns its summary as
/// JSON.
#[pyfunction]
fn run(py: Python<'_>, argv: Vec<String>) -> PyResult<String> {
    scanmap::interrupt::reset();
    let worker = std::thread::spawn(move || scanmap::cli::summary(&argv));
    let summary = wait(py, worker)?.map_err(|e| ScanmapError::new_err(message(&e)))?;
    Ok(summary.to_string())
}

/// The file name `process --out-dir` gives the output of the log at `path`.
#[pyfunction]
fn output_name(path: std::path::PathBuf) -> PyResult<String> {
    scanmap::cli::output_name(&path)
        .map(|name| name.to_string_lossy().into_owned())
        .ok_or_else(|| ScanmapError::new_err(format!("{}: not a file name", path.display())))
}

/// What a reader thread sends: a grid, a cloud, a path, or why it stopped.
enum Item {
    Grid {
        stamp: f64,
        frame: String,
        width: u32,
        height: u32,
        resolution: f32,
        origin: [f64; 7],
        cells: Vec<u8>,
    },
    Cloud {
        stamp: f64,
        frame: String,
        names: Vec<String>,
        points: usize,
        values: Vec<f32>,
    },
    Path(Vec<[f64; 8]>),
    Failed(String),
}

fn seconds(stamp: scanmap::ros2::Time) -> f64 {
    stamp.sec as f64 + stamp.nanosec as f64 * 1e-9
}

/// The item a message of `kind` makes, or why it does not decode.
fn item(kind: &str, message: &scanmap::mcap_io::InputMessage<'_>) -> Item {
    let decoded = match kind {
        "grid" => input::decode::<OccupancyGrid>(message, OccupancyGrid::TYPE_NAME).map(|g| {
            let p = g.info.origin.position;
            let q = g.info.origin.orientation;
            Item::Grid {
                stamp: seconds(g.header.stamp),
                frame: g.header.frame_id,
                width: g.info.width,
                height: g.info.height,
                resolution: g.info.resolution,
                origin: [p.x, p.y, p.z, q.x, q.y, q.z, q.w],
                cells: g.data.iter().map(|&c| c as u8).collect(),
            }
        }),
        "cloud" => input::decode::<PointCloud2>(message, PointCloud2::TYPE_NAME).map(|c| {
            match pointcloud::columns(&c) {
                Ok((names, values)) => Item::Cloud {
                    stamp: seconds(c.header.stamp),
                    frame: c.header.frame_id.clone(),
                    points: c.width as usize * c.height as usize,
                    names,
                    values,
                },
                Err(why) => Item::Failed(format!(
                    "{} at log time {}: {why}",
                    message.channel.topic, message.log_time
                )),
            }
        }),
        _ => input::decode::<PathMsg>(message, PathMsg::TYPE_NAME).map(|path| {
            Item::Path(
                path.poses
                    .iter()
                    .map(|p| {
                        let (t, q) = (p.pose.position, p.pose.orientation);
                        [seconds(p.header.stamp), t.x, t.y, t.z, q.x, q.y, q.z, q.w]
                    })
                    .collect(),
            )
        }),
    };
    decoded.unwrap_or_else(|e| {
        Item::Failed(format!(
            "{} at log time {}: {e}",
            message.channel.topic, message.log_time
        ))
    })
}

/// The messages of one topic of a log, decoded on a thread of their own, in log-time order.
#[pyclass]
struct Messages {
    items: Mutex<Receiver<Item>>,
}

/// Opens `path` (any log form) and reads `topic` (the log's only PointCloud2 topic if `None`
/// and `kind` is `cloud`) as `kind`: `grid`, `cloud` or `path`.
#[pyfunction]
#[pyo3(signature = (path, kind, topic=None))]
fn messages(
    py: Python<'_>,
    path: String,
    kind: String,
    topic: Option<String>,
) -> PyResult<Messages> {
    let opened = std::thread::spawn(move || -> anyhow::Result<(Source, String)> {
        let source = Source::open(path.as_ref(), false)?;
        let topic = match (topic, kind.as_str()) {
            (Some(t), _) => t,
            (None, "cloud") => input::choose_cloud_topic(source.summary(), None, path.as_ref())?,
            (None, _) => anyhow::bail!("a topic is needed"),
        };
        Ok((source, topic))
    });
    let (source, topic) = wait(py, opened)?.map_err(|e| ScanmapError::new_err(message(&e)))?;
    let kind_name = match kind_of(&source, &topic) {
        Some(k) => k,
        None => {
            return Err(ScanmapError::new_err(format!(
                "{}: no topic {topic:?}",
                source.path().display()
            )));
        }
    };
    let (send, items) = sync_channel(2);
    std::thread::spawn(move || {
        let topics = [topic.as_str()];
        let read = source.for_each_read_ahead_of(Some(&topics), 1, |event| {
            match event {
                LogEvent::Message(m) if m.channel.topic == topic => {
                    let got = item(&kind_name, &m);
                    let failed = matches!(got, Item::Failed(_));
                    if send.send(got).is_err() || failed {
                        return Err(scanmap::Error::Interrupted);
                    }
                }
                LogEvent::Damaged(why) => eprintln!("warning: {}: {why}", source.path().display()),
                _ => {}
            }
            Ok(())
        });
        if let Err(e) = read
            && !matches!(e, scanmap::Error::Interrupted)
        {
            let _ = send.send(Item::Failed(e.to_string()));
        }
    });
    Ok(Messages {
        items: Mutex::new(items),
    })
}

/// The kind the reader takes `topic` as, from its channel's type; `None` without the topic.
fn kind_of(source: &Source, topic: &str) -> Option<String> {
    let channel = source
        .summary()
        .channels
        .values()
        .find(|c| c.topic == topic)?;
    let schema = channel.schema.as_ref().map_or("", |s| s.name.as_str());
    Some(
        if input::is_type(schema, OccupancyGrid::TYPE_NAME) {
            "grid"
        } else if input::is_type(schema, PointCloud2::TYPE_NAME) {
            "cloud"
        } else {
            "path"
        }
        .to_string(),
    )
}

#[pymethods]
impl Messages {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(slf: PyRef<'_, Self>, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        let items = &slf.items;
        let next = loop {
            let wait = || {
                let items = items.lock().expect("no reader panicked holding it");
                items.recv_timeout(Duration::from_millis(50))
            };
            match py.detach(wait) {
                Ok(item) => break Some(item),
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break None,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => py.check_signals()?,
            }
        };
        let Some(next) = next else { return Ok(None) };
        Ok(Some(match next {
            Item::Grid {
                stamp,
                frame,
                width,
                height,
                resolution,
                origin,
                cells,
            } => (
                stamp,
                frame,
                width,
                height,
                resolution,
                origin,
                PyBytes::new(py, &cells),
            )
                .into_pyobject(py)?
                .into_any()
                .unbind(),
            Item::Cloud {
                stamp,
                frame,
                names,
                points,
                values,
            } => {
                let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
                (stamp, frame, names, points, PyBytes::new(py, &bytes))
                    .into_pyobject(py)?
                    .into_any()
                    .unbind()
            }
            Item::Path(poses) => poses.into_pyobject(py)?.into_any().unbind(),
            Item::Failed(why) => return Err(ScanmapError::new_err(why)),
        }))
    }
}

/// The tree of a `.bt` file or of the last `/scanmap/octomap` message of a log: its
/// resolution, and its occupied and free voxel centres as packed little-endian float64 x y z.
#[pyfunction]
fn octomap(py: Python<'_>, path: std::path::PathBuf) -> PyResult<(f64, Py<PyBytes>, Py<PyBytes>)> {
    let worker = std::thread::spawn(move || -> anyhow::Result<(f64, Vec<u8>, Vec<u8>)> {
        let tree = scanmap::octomap::read_tree(&path)?;
        let (occupied, free) = tree.voxel_centres();
        let bytes = |centres: Vec<[f64; 3]>| -> Vec<u8> {
            centres
                .iter()
                .flatten()
                .flat_map(|v| v.to_le_bytes())
                .collect()
        };
        Ok((tree.resolution(), bytes(occupied), bytes(free)))
    });
    let (resolution, occupied, free) =
        wait(py, worker)?.map_err(|e| ScanmapError::new_err(message(&e)))?;
    Ok((
        resolution,
        PyBytes::new(py, &occupied).unbind(),
        PyBytes::new(py, &free).unbind(),
    ))
}

#[pymodule]
fn _scanmap(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(messages, m)?)?;
    m.add_function(wrap_pyfunction!(output_name, m)?)?;
    m.add_function(wrap_pyfunction!(octomap, m)?)?;
    m.add("ScanmapError", m.py().get_type::<ScanmapError>())?;
    Ok(())
}
