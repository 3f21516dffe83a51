//! `scanmap process` on logs as robots record them, written here message by message: driver
//! point layouts, TF chains through static transforms, late TF, malformed clouds.

mod common;

use std::path::Path;

use common::*;
use scanmap::math::{Isometry, Point3, Translation3, UnitQuaternion, Vector3};
use scanmap::mcap_io::{LogWriter, WriterParams};
use scanmap::ros2::{
    self, Header, PointCloud2, PointField, TFMessage, Time, TransformStamped, datatype,
};

const NS: u64 = 1_000_000_000;

fn tf(parent: &str, child: &str, ns: u64, iso: &Isometry) -> TFMessage {
    TFMessage {
        transforms: vec![TransformStamped {
            header: Header {
                stamp: Time::from_nanos(ns),
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            transform: iso.into(),
        }],
    }
}

/// The robot base in odom at `ns`: 2 m/s along x, constant heading, so interpolation is exact.
fn odom_from_base(ns: u64) -> Isometry {
    let t = ns as f64 / 1e9;
    Isometry::from_parts(
        Translation3::new(2.0 * t, 1.0, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
    )
}

fn base_from_lidar() -> Isometry {
    Isometry::from_parts(
        Translation3::new(0.5, 0.0, 1.8),
        UnitQuaternion::from_euler_angles(0.0, 0.02, 0.1),
    )
}

fn field(name: &str, offset: u32, datatype: u8) -> PointField {
    PointField {
        name: name.into(),
        offset,
        datatype,
        count: 1,
    }
}

/// A Velodyne-driver cloud: x y z intensity float32, ring uint16, time float32 (point_step 22),
/// organized as 16 rings × `columns`; every 7th point NaN.
fn driver_cloud(columns: u32) -> (Vec<PointField>, Vec<u8>, Vec<[f32; 4]>) {
    let fields = vec![
        field("x", 0, datatype::FLOAT32),
        field("y", 4, datatype::FLOAT32),
        field("z", 8, datatype::FLOAT32),
        field("intensity", 12, datatype::FLOAT32),
        field("ring", 16, datatype::UINT16),
        field("time", 18, datatype::FLOAT32),
    ];
    let mut data = Vec::new();
    let mut valid = Vec::new();
    for ring in 0..16u16 {
        for col in 0..columns {
            let k = ring as u32 * columns + col;
            let a = col as f32 * std::f32::consts::TAU / columns as f32;
            let r = 5.0 + ring as f32;
            let p = if k % 7 == 3 {
                [f32::NAN, 0.0, 0.0, 0.0]
            } else {
                [r * a.cos(), r * a.sin(), -1.8, ring as f32]
            };
            for v in p {
                data.extend_from_slice(&v.to_le_bytes());
            }
            data.extend_from_slice(&ring.to_le_bytes());
            data.extend_from_slice(&0.0f32.to_le_bytes());
            if !p[0].is_nan() {
                valid.push(p);
            }
        }
    }
    (fields, data, valid)
}

fn cloud<'a>(fields: &[PointField], data: &'a [u8], columns: u32, ns: u64) -> PointCloud2<'a> {
    PointCloud2 {
        header: Header {
            stamp: Time::from_nanos(ns),
            frame_id: "velodyne".into(),
        },
        height: 16,
        width: columns,
        fields: fields.to_vec(),
        is_bigendian: false,
        point_step: 22,
        row_step: 22 * columns,
        data,
        is_dense: false,
    }
}

/// A robot log: /tf_static base_link → velodyne, /tf odom → base_link at 20 Hz (each sample
/// logged 30 ms late), /velodyne_points at 10 Hz stamped between TF samples. `tamper` may
/// replace cloud `i`'s bytes.
fn robot_log(
    path: &Path,
    clouds: usize,
    tamper: &dyn Fn(usize, Vec<u8>) -> Vec<u8>,
) -> Vec<[f32; 4]> {
    let mut log = LogWriter::create(path, &WriterParams::default()).unwrap();
    let tf_static = log.add_channel::<TFMessage>("/tf_static").unwrap();
    let tf_id = log.add_channel::<TFMessage>("/tf").unwrap();
    let points = log.add_channel::<PointCloud2>("/velodyne_points").unwrap();
    log.write_message(
        tf_static,
        0,
        &tf("base_link", "velodyne", 0, &base_from_lidar()),
    )
    .unwrap();
    let columns = 90;
    let (fields, data, valid) = driver_cloud(columns);
    let mut events: Vec<(u64, u16, Vec<u8>)> = Vec::new();
    for k in 0..(clouds as u64 * 2 + 4) {
        let stamp = k * NS / 20;
        events.push((
            stamp + 30_000_000,
            tf_id,
            ros2::cdr::encode(&tf("odom", "base_link", stamp, &odom_from_base(stamp))).unwrap(),
        ));
    }
    for i in 0..clouds {
        let stamp = i as u64 * NS / 10 + 25_000_000;
        let bytes = ros2::cdr::encode(&cloud(&fields, &data, columns, stamp)).unwrap();
        events.push((stamp + 1_000_000, points, tamper(i, bytes)));
    }
    events.sort_by_key(|e| e.0);
    for (t, channel, bytes) in events {
        log.write(channel, t, &bytes).unwrap();
    }
    log.finish().unwrap();
    valid
}

/// Writes world → velodyne at `stamp`, logged at `stamp`.
fn write_world_tf(log: &mut LogWriter, channel: u16, stamp: u64) {
    let message = tf("world", "velodyne", stamp, &odom_from_base(stamp));
    log.write_message(channel, stamp, &message).unwrap();
}

fn topic_messages(log: &Path, topic: &str) -> Vec<Vec<u8>> {
    messages(log)
        .into_iter()
        .filter(|m| m.0 == topic)
        .map(|m| m.3)
        .collect()
}

#[test]
fn a_driver_layout_posed_through_a_static_chain_with_late_tf_registers_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("robot.mcap");
    let valid = robot_log(&input, 5, &|_, b| b);
    let output = dir.path().join("out.mcap");
    let run = run(&[
        "process",
        s(&input),
        "-o",
        s(&output),
        "--json",
        "--windows",
        "2",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("no frame \"world\" in TF; using the root frame \"odom\""),
        "{stderr}"
    );
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(
        (summary["scans"].as_u64(), summary["world_frame"].as_str()),
        (Some(5), Some("odom"))
    );

    for (i, bytes) in topic_messages(&output, "/scanmap/points_world")
        .iter()
        .enumerate()
    {
        let registered: PointCloud2 = ros2::cdr::decode(bytes, "cloud").unwrap();
        assert_eq!(registered.header.frame_id, "odom");
        let stamp = i as u64 * NS / 10 + 25_000_000;
        let odom_from_lidar = odom_from_base(stamp) * base_from_lidar();
        let points: Vec<[f32; 4]> = scanmap::kitti::scan_points(registered.data).collect();
        assert_eq!(
            points.len(),
            valid.len(),
            "NaN points dropped, the rest kept in order"
        );
        for (p, v) in points.iter().zip(&valid) {
            let expected = odom_from_lidar * Point3::new(v[0] as f64, v[1] as f64, v[2] as f64);
            let d = (Point3::new(p[0] as f64, p[1] as f64, p[2] as f64) - expected).norm();
            assert!(d < 1e-4, "scan {i}: {d} m off");
            assert_eq!(p[3], v[3], "intensity carried");
        }
    }
}

#[test]
fn malformed_clouds_are_skipped_with_a_warning_counted_and_fatal_under_strict() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("robot.mcap");
    robot_log(&input, 6, &|i, bytes| {
        let mut c: PointCloud2 = ros2::cdr::decode(&bytes, "c").unwrap();
        match i {
            1 => ros2::cdr::encode(&PointCloud2 {
                data: &c.data[..100],
                ..c.clone()
            })
            .unwrap(),
            2 => {
                c.fields.retain(|f| f.name != "z");
                ros2::cdr::encode(&c).unwrap()
            }
            3 => ros2::cdr::encode(&PointCloud2 {
                width: 1 << 31,
                ..c.clone()
            })
            .unwrap(),
            4 => bytes[..bytes.len() / 3].to_vec(),
            _ => bytes,
        }
    });
    let output = dir.path().join("out.mcap");
    let run = run(&["process", s(&input), "-o", s(&output), "--json"]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(
        (summary["scans"].as_u64(), summary["malformed"].as_u64()),
        (Some(2), Some(4))
    );
    let log_time = |i: u64| i * NS / 10 + 26_000_000;
    for (i, fault) in [
        (1, "data is 100 bytes, less than row_step"),
        (2, "no \"z\" field"),
        (3, "more than"),
        (4, "cannot decode"),
    ] {
        let expected = format!("/velodyne_points at log time {}: skipped: ", log_time(i));
        let line = stderr
            .lines()
            .find(|l| l.contains(&expected))
            .unwrap_or_else(|| panic!("{expected} in {stderr}"));
        assert!(line.contains(fault), "{line}");
    }
    assert_eq!(topic_messages(&output, "/scanmap/points_world").len(), 2);

    let strict = dir.path().join("strict.mcap");
    let err = run_err(&["process", s(&input), "-o", s(&strict), "--strict"]);
    assert!(
        err.contains(&format!("log time {}", log_time(1))) && err.contains("--strict"),
        "{err}"
    );
    assert!(!strict.exists());
}

/// A log at `path` with TF from the world to the sensor over its first second (10 samples),
/// and a 10-point cloud at each of `stamps`.
fn log_with_clouds_at(path: &Path, stamps: impl IntoIterator<Item = u64>) {
    let mut log = LogWriter::create(path, &WriterParams::default()).unwrap();
    let tf_id = log.add_channel::<TFMessage>("/tf").unwrap();
    let points = log.add_channel::<PointCloud2>("/velodyne_points").unwrap();
    let (fields, data, _) = driver_cloud(10);
    for k in 0..10u64 {
        write_world_tf(&mut log, tf_id, k * NS / 10);
    }
    for stamp in stamps {
        let bytes = ros2::cdr::encode(&cloud(&fields, &data, 10, stamp)).unwrap();
        log.write(points, stamp, &bytes).unwrap();
    }
    log.finish().unwrap();
}

#[test]
fn a_cloud_outside_the_tf_time_range_is_skipped_with_its_frame_and_time() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("robot.mcap");
    log_with_clouds_at(&input, [NS / 2, 5 * NS]);
    let output = dir.path().join("out.mcap");
    let run = run(&["process", s(&input), "-o", s(&output)]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains("no pose for frame \"velodyne\" at 5.000000 s"),
        "{stderr}"
    );
    assert!(stderr.contains("outside its samples"), "{stderr}");
    assert_eq!(topic_messages(&output, "/scanmap/points_world").len(), 1);
}

#[test]
fn many_warnings_of_one_kind_are_shown_five_times_then_counted() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("robot.mcap");
    // One cloud inside TF's samples, then 12 after them.
    log_with_clouds_at(
        &input,
        std::iter::once(NS / 2).chain((0..12).map(|k| (5 + k) * NS)),
    );
    let output = dir.path().join("out.mcap");
    let run = run(&["process", s(&input), "-o", s(&output), "--json"]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("warning:"))
        .collect();
    assert_eq!(lines.len(), 7, "{stderr}");
    for (k, line) in lines[..5].iter().enumerate() {
        assert!(line.contains(&format!("at {}.000000 s", 5 + k)), "{line}");
    }
    assert!(lines[5].contains("counted, not shown"), "{stderr}");
    assert_eq!(
        lines[6],
        "warning: 7 more were not shown (--json lists them all)"
    );
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let listed = summary["warnings"].as_array().unwrap();
    assert_eq!(listed.len(), 12);
    assert!(listed[11].as_str().unwrap().contains("at 16.000000 s"));
    assert_eq!(summary["scans"], 1);
}

#[test]
fn several_cloud_topics_need_a_choice() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("two.mcap");
    let mut log = LogWriter::create(&input, &WriterParams::default()).unwrap();
    let tf_id = log.add_channel::<TFMessage>("/tf").unwrap();
    let a = log.add_channel::<PointCloud2>("/front").unwrap();
    let b = log.add_channel::<PointCloud2>("/rear").unwrap();
    let (fields, data, _) = driver_cloud(10);
    for k in 0..5u64 {
        let stamp = k * NS / 10;
        write_world_tf(&mut log, tf_id, stamp);
        let bytes = ros2::cdr::encode(&cloud(&fields, &data, 10, stamp)).unwrap();
        log.write(a, stamp, &bytes).unwrap();
        log.write(b, stamp, &bytes).unwrap();
    }
    log.finish().unwrap();
    let output = dir.path().join("out.mcap");
    let err = run_err(&["process", s(&input), "-o", s(&output)]);
    assert!(
        err.contains("several PointCloud2 topics (/front, /rear); choose one with --cloud-topic"),
        "{err}"
    );
    run_ok(&[
        "process",
        s(&input),
        "-o",
        s(&output),
        "--cloud-topic",
        "/rear",
        "-q",
    ]);
    assert_eq!(topic_messages(&output, "/scanmap/points_world").len(), 5);
}

#[test]
fn an_input_that_is_not_mcap_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("x.mcap");
    std::fs::write(&input, b"not an mcap at all").unwrap();
    let err = run_err(&["process", s(&input), "-o", s(&dir.path().join("o.mcap"))]);
    assert!(err.contains("x.mcap: not an MCAP file"), "{err}");
}

#[test]
fn an_existing_picture_folder_with_files_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("robot.mcap");
    robot_log(&input, 2, &|_, b| b);
    let pngs = dir.path().join("pngs");
    std::fs::create_dir(&pngs).unwrap();
    std::fs::write(pngs.join("mine.txt"), "keep me").unwrap();
    let err = run_err(&[
        "process",
        s(&input),
        "-o",
        s(&dir.path().join("o.mcap")),
        "--png-dir",
        s(&pngs),
    ]);
    assert!(err.contains("exists and is not an empty folder"), "{err}");
    assert_eq!(
        std::fs::read_to_string(pngs.join("mine.txt")).unwrap(),
        "keep me"
    );
}
