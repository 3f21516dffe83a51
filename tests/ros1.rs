//! ROS 1 logs (`ros1` message encoding, as `mcap convert` writes them from `.bag` files): the
//! real Ouster OS1-64 recording of `../shared/data/ouster-ros1-mcap/`, read by scanmap and by
//! `mcap-ros1-support`.

mod common;

use std::path::PathBuf;

use common::*;
use scanmap::input;
use scanmap::mcap_io::{LogEvent, LogReader};
use scanmap::ros2::{PointCloud2, TFMessage};

fn ouster() -> Option<PathBuf> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/ouster-ros1-mcap/os1-64-ros1.mcap");
    if path.is_file() {
        Some(path)
    } else {
        skip(format!("no {}", path.display()))
    }
}

#[test]
fn clouds_and_tf_of_a_real_ros1_log_decode_as_mcap_ros1_reads_them() {
    let (Some(python), Some(log)) = (python(), ouster()) else {
        return;
    };
    let theirs: serde_json::Value =
        serde_json::from_str(&run_python(&python, "decode_ros1.py", &[s(&log)])).unwrap();
    let (mut clouds, mut tfs) = (Vec::new(), Vec::new());
    let reader = LogReader::open_or_recover(&log, true).unwrap();
    reader
        .for_each(|event| {
            let LogEvent::Message(message) = event else {
                return Ok(());
            };
            let schema = message.channel.schema.as_ref().map(|s| s.name.clone());
            match schema.as_deref() {
                Some("sensor_msgs/PointCloud2") => {
                    let c: PointCloud2 = input::decode(&message, "sensor_msgs/PointCloud2")?;
                    clouds.push(serde_json::json!({
                        "log_time": message.log_time,
                        "stamp": [c.header.stamp.sec, c.header.stamp.nanosec],
                        "frame_id": c.header.frame_id,
                        "shape": [c.height, c.width, c.point_step, c.row_step],
                        "fields": c.fields.iter()
                            .map(|f| serde_json::json!([f.name, f.offset, f.datatype, f.count]))
                            .collect::<Vec<_>>(),
                        "flags": [c.is_bigendian, c.is_dense],
                        "data_crc": crc32fast::hash(c.data),
                    }));
                }
                Some("tf2_msgs/TFMessage") => {
                    let m: TFMessage = input::decode(&message, "tf2_msgs/TFMessage")?;
                    tfs.push(
                        m.transforms
                            .iter()
                            .map(|t| {
                                let (p, q) = (&t.transform.translation, &t.transform.rotation);
                                serde_json::json!([
                                    t.header.frame_id,
                                    t.child_frame_id,
                                    [p.x, p.y, p.z],
                                    [q.x, q.y, q.z, q.w]
                                ])
                            })
                            .collect::<Vec<_>>(),
                    );
                }
                _ => {}
            }
            Ok(())
        })
        .unwrap();
    assert_eq!(clouds.len(), 2);
    assert_eq!(serde_json::Value::from(clouds), theirs["clouds"]);
    assert_eq!(tfs.len(), 1, "one /tf_static message");
    assert_eq!(serde_json::Value::from(tfs), theirs["tf"]);
}

#[cfg(feature = "rerun")]
#[test]
fn view_shows_the_scans_of_a_ros1_log() {
    let (Some(python), Some(log)) = (python(), ouster()) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("os1.rrd");
    let out = run_ok(&["view", s(&log), "--save", s(&rrd), "--json"]);
    let summary: serde_json::Value = serde_json::from_str(&out).unwrap();
    let theirs: serde_json::Value =
        serde_json::from_str(&run_python(&python, "decode_ros1.py", &[s(&log)])).unwrap();
    // Two organized 64 × 2048 clouds, in their own frame (the log has no world), without the
    // beams that saw nothing, which the driver puts at the origin.
    assert_eq!(summary["scans"], 2);
    assert_eq!(summary["points"], theirs["returns"]);
    let returns = theirs["returns"].as_u64().unwrap();
    assert!((80_000..2 * 64 * 2048).contains(&returns), "{returns}");
    assert_eq!(summary["warnings"], serde_json::json!([]));
    assert_rrd_verifies(&python, &rrd);
}

#[test]
fn process_keeps_a_ros1_log_ros1_and_mcap_ros1_decodes_every_message_it_writes_and_reruns_it() {
    let (Some(python), Some(log)) = (python(), ouster()) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.mcap");
    let rrd = dir.path().join("out.rrd");
    let save = format!("save:{}", s(&rrd));
    run_ok(&["process", s(&log), "-o", s(&out), "-q", "--rerun", &save]);
    // What process --rerun logged while mapping is a sound recording.
    assert_rrd_verifies(&python, &rrd);
    let info: serde_json::Value =
        serde_json::from_str(&run_ok(&["info", s(&out), "--json"])).unwrap();
    assert_eq!(info["profile"], "ros1");
    for c in info["channels"].as_array().unwrap() {
        assert_eq!(c["message_encoding"], "ros1", "{c}");
        assert_eq!(c["schema_encoding"], "ros1msg", "{c}");
    }
    // Every message, the recording's and scanmap's, decodes with mcap-ros1-support.
    let decoded: serde_json::Value =
        serde_json::from_str(&run_python(&python, "grid_cells.py", &[s(&out)])).unwrap();
    let total: u64 = decoded["decoded"]
        .as_object()
        .unwrap()
        .values()
        .map(|n| n.as_u64().unwrap())
        .sum();
    assert_eq!(total, info["messages"].as_u64().unwrap());
    assert_eq!(decoded["decoded"]["nav_msgs/OccupancyGrid"], 3, "{decoded}");
    assert_eq!(decoded["decoded"]["nav_msgs/Path"], 1, "{decoded}");
    // The two scan grids and the map, in the clouds' own frame (the log has no world).
    let grids = decoded["grids"].as_array().unwrap();
    assert!(grids.iter().all(|g| g[3] == "os1_sensor"), "{grids:?}");
    // scanmap's PointCloud2 text is the recording's own, byte for byte: one schema serves
    // the copied clouds and the new ones.
    let schemas: Vec<_> = LogReader::open(&out)
        .unwrap()
        .summary()
        .schemas
        .values()
        .filter(|s| s.name == "sensor_msgs/PointCloud2")
        .map(|s| s.id)
        .collect();
    assert_eq!(schemas.len(), 1, "{schemas:?}");
}

#[test]
fn ros1_definitions_are_those_rosbag_recorded() {
    let Some(log) = ouster() else { return };
    let reader = LogReader::open(&log).unwrap();
    for name in ["sensor_msgs/PointCloud2", "tf2_msgs/TFMessage"] {
        let recorded = reader
            .summary()
            .schemas
            .values()
            .find(|s| s.name == name)
            .unwrap();
        let ours = scanmap::ros1::full_definition(name).unwrap();
        assert_eq!(ours.as_bytes(), &recorded.data[..], "{name}");
        let channel = reader
            .summary()
            .channels
            .values()
            .find(|c| c.schema.as_ref().is_some_and(|s| s.name == name))
            .unwrap();
        assert_eq!(
            scanmap::ros1::md5sum(name).as_ref(),
            channel.metadata.get("md5sum"),
            "{name}"
        );
    }
}
