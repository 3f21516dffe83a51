//! Interoperability: logs scanmap writes, read by readers scanmap did not write — the Python
//! `mcap` + `mcap-ros2-support` packages and Rerun's MCAP importer — and compared with the source.

mod common;

use common::*;
use scanmap::mcap_io::{LogWriter, WriterParams};
use scanmap::ros2::*;

fn header(frame: &str, sec: i32) -> Header {
    Header {
        stamp: Time {
            sec,
            nanosec: 250_000_000,
        },
        frame_id: frame.into(),
    }
}

fn pose(x: f64) -> Pose {
    Pose {
        position: Point {
            x,
            y: -1.5,
            z: 0.25,
        },
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.6,
            w: 0.8,
        },
    }
}

/// A log holding one message of each of the five types.
fn write_all_types(path: &std::path::Path) {
    let mut log = LogWriter::create(path, &WriterParams::default()).unwrap();
    let data: Vec<u8> = [1.0f32, 2.0, 3.0, 0.5]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let cloud = PointCloud2 {
        header: header("velodyne", 1),
        height: 1,
        width: 1,
        fields: scanmap::pointcloud::xyzi_fields(),
        is_bigendian: false,
        point_step: 16,
        row_step: 16,
        data: &data,
        is_dense: true,
    };
    let id = log.add_channel::<PointCloud2>("/cloud").unwrap();
    log.write_message(id, 1, &cloud).unwrap();
    let tf = TFMessage {
        transforms: vec![TransformStamped {
            header: header("world", 2),
            child_frame_id: "velodyne".into(),
            transform: Transform {
                translation: Vector3 {
                    x: 1.0,
                    y: 2.0,
                    z: 3.0,
                },
                rotation: Quaternion {
                    x: 0.0,
                    y: 0.6,
                    z: 0.0,
                    w: 0.8,
                },
            },
        }],
    };
    let id = log.add_channel::<TFMessage>("/tf").unwrap();
    log.write_message(id, 2, &tf).unwrap();
    let id = log.add_channel::<PoseStamped>("/pose").unwrap();
    log.write_message(
        id,
        3,
        &PoseStamped {
            header: header("world", 3),
            pose: pose(4.0),
        },
    )
    .unwrap();
    let grid = OccupancyGrid {
        header: header("world", 4),
        info: MapMetaData {
            map_load_time: Time { sec: 4, nanosec: 0 },
            resolution: 0.2,
            width: 3,
            height: 2,
            origin: pose(-8.0),
        },
        data: vec![-1, 0, 100, 37, -1, 0],
    };
    let id = log.add_channel::<OccupancyGrid>("/grid").unwrap();
    log.write_message(id, 4, &grid).unwrap();
    let path_msg = Path {
        header: header("world", 5),
        poses: (0..3)
            .map(|i| PoseStamped {
                header: header("world", i),
                pose: pose(i as f64),
            })
            .collect(),
    };
    let id = log.add_channel::<Path>("/path").unwrap();
    log.write_message(id, 5, &path_msg).unwrap();
    log.finish().unwrap();
}

#[test]
fn every_message_type_decodes_with_mcap_ros2_to_the_values_written() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("all.mcap");
    write_all_types(&log);
    let lines = run_python(&python, "decode_to_json.py", &[s(&log)]);
    let decoded: Vec<serde_json::Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(decoded.len(), 5);
    let by_topic = |t: &str| decoded.iter().find(|d| d["topic"] == t).unwrap()["message"].clone();

    let cloud = by_topic("/cloud");
    assert_eq!(cloud["width"], 1);
    assert_eq!(cloud["fields"][3]["name"], "intensity");
    assert_eq!(cloud["header"]["stamp"]["nanosec"], 250_000_000);

    let tf = by_topic("/tf");
    assert_eq!(tf["transforms"][0]["child_frame_id"], "velodyne");
    assert_eq!(tf["transforms"][0]["transform"]["rotation"]["y"], 0.6);

    assert_eq!(by_topic("/pose")["pose"]["position"]["x"], 4.0);

    let grid = by_topic("/grid");
    assert_eq!(grid["info"]["width"], 3);
    assert!((grid["info"]["resolution"].as_f64().unwrap() - 0.2).abs() < 1e-7);
    assert_eq!(grid["info"]["origin"]["position"]["x"], -8.0);
    assert_eq!(grid["data"], serde_json::json!([-1, 0, 100, 37, -1, 0]));

    let path = by_topic("/path");
    assert_eq!(path["poses"].as_array().unwrap().len(), 3);
    assert_eq!(path["poses"][2]["pose"]["position"]["x"], 2.0);
    assert_eq!(path["poses"][2]["header"]["stamp"]["sec"], 2);
}

#[test]
fn schemas_in_the_log_are_byte_identical_to_rosbag2s() {
    let Some(shared) = shared_ros2() else { return };
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("all.mcap");
    write_all_types(&log);
    let bytes = std::fs::read(&log).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.schemas.len(), 5);
    for schema in summary.schemas.values() {
        let file = shared
            .join("full-schemas")
            .join(format!("{}.ros2msg", schema.name.replace('/', "__")));
        let expected = std::fs::read(&file).unwrap();
        assert_eq!(schema.encoding, "ros2msg");
        assert!(
            schema.data.as_ref() == expected.as_slice(),
            "{} differs from {}",
            schema.name,
            file.display()
        );
    }
}

#[test]
fn every_message_definition_we_write_is_jazzys_text_byte_for_byte() {
    let Some(shared) = shared_ros2() else { return };
    let ours = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/ros2/msg");
    let mut compared = 0;
    let mut unreferenced = Vec::new();
    for package in std::fs::read_dir(&ours).unwrap() {
        let msg_dir = package.unwrap().path().join("msg");
        for file in std::fs::read_dir(&msg_dir).unwrap() {
            let file = file.unwrap().path();
            let relative = file.strip_prefix(&ours).unwrap().to_path_buf();
            let reference = shared.join("msgdefs").join(&relative);
            if !reference.exists() {
                unreferenced.push(relative.display().to_string());
                continue;
            }
            let (a, b) = (
                std::fs::read(&file).unwrap(),
                std::fs::read(&reference).unwrap(),
            );
            assert!(
                a == b,
                "{} differs from {}",
                file.display(),
                reference.display()
            );
            compared += 1;
        }
    }
    // CompressedImage (the pictures' topic) is the one type ../shared/ros2 has no text for.
    assert_eq!(unreferenced, ["sensor_msgs/msg/CompressedImage.msg"]);
    assert!(compared >= 29, "{compared} compared");
}

#[test]
fn a_generated_30_scan_kitti_size_sequence_converts_and_decodes_with_python_and_rerun() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (seq, log) = converted(dir.path(), "synth", (30, 64, 2000), &[]);
    let report = run_python(
        &python,
        "check_converted.py",
        &[s(&log), s(&seq), s(&seq.join("poses.txt"))],
    );
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(report["counts"]["/kitti/velodyne_points"], 30);
    assert!(
        report["points"].as_u64().unwrap() > 30 * 100_000,
        "{report}"
    );
    run_python(
        &python,
        "check_rerun_import.py",
        &[
            s(&log),
            "30",
            s(&rerun_cli(&python)),
            s(&dir.path().join("synth.rrd")),
        ],
    );
}

#[test]
fn the_real_kitti_excerpt_converts_and_decodes_with_python_and_rerun() {
    let Some(kitti) = kitti_sample() else { return };
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("kitti.mcap");
    let seq = kitti.join("sequences/00");
    run_ok(&["convert", s(&seq), "-o", s(&log), "--quiet"]);
    let report = run_python(
        &python,
        "check_converted.py",
        &[s(&log), s(&seq), s(&kitti.join("poses/00.txt"))],
    );
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(report["counts"]["/kitti/velodyne_points"], 6);
    assert_eq!(report["counts"]["/tf"], 6);
    run_python(
        &python,
        "check_rerun_import.py",
        &[
            s(&log),
            "6",
            s(&rerun_cli(&python)),
            s(&dir.path().join("kitti.rrd")),
        ],
    );
}

#[test]
fn lz4_and_uncompressed_logs_decode_with_python_too() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 3, 8, 300);
    for compression in ["lz4", "none"] {
        let log = dir.path().join(format!("{compression}.mcap"));
        run_ok(&[
            "convert",
            s(&seq),
            "-o",
            s(&log),
            "--quiet",
            "--compression",
            compression,
        ]);
        run_python(
            &python,
            "check_converted.py",
            &[s(&log), s(&seq), s(&seq.join("poses.txt"))],
        );
        let info: serde_json::Value =
            serde_json::from_str(&run_ok(&["info", s(&log), "--json"])).unwrap();
        assert!(info["compression"].get(compression).is_some(), "{info}");
    }
}

#[test]
fn a_processed_log_decodes_with_mcap_ros2() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 12, 16, 500);
    let log = dir.path().join("in.mcap");
    run_ok(&["convert", s(&seq), "-o", s(&log), "-q"]);
    let out = dir.path().join("out.mcap");
    run_ok(&[
        "process",
        s(&log),
        "-o",
        s(&out),
        "-q",
        "--windows",
        "5",
        "--map-every",
        "5",
    ]);
    let lines = run_python(&python, "decode_to_json.py", &[s(&out)]);
    let decoded: Vec<serde_json::Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let on = |t: &str| {
        decoded
            .iter()
            .filter(|d| d["topic"] == t)
            .collect::<Vec<_>>()
    };
    assert_eq!(on("/kitti/velodyne_points").len(), 12);
    assert_eq!(on("/scanmap/points_world").len(), 12);
    assert_eq!(on("/scanmap/grid/window_5").len(), 8);
    assert_eq!(
        on("/scanmap/grid/map").len(),
        3,
        "after scans 5, 10 and the last"
    );
    let grid = &on("/scanmap/grid/scan")[3]["message"];
    let (w, h) = (
        grid["info"]["width"].as_u64().unwrap(),
        grid["info"]["height"].as_u64().unwrap(),
    );
    assert_eq!(grid["data"].as_array().unwrap().len() as u64, w * h);
    assert_eq!(grid["header"]["frame_id"], "world");
    let path = &on("/scanmap/trajectory").last().unwrap()["message"];
    assert_eq!(path["poses"].as_array().unwrap().len(), 12);
    assert_eq!(
        on("/scanmap/grid/scan")[0]["schema"],
        "nav_msgs/msg/OccupancyGrid"
    );
}
