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
    let verify = std::process::Command::new(rerun_cli(&python))
        .args(["rrd", "verify", s(&rrd)])
        .env("RERUN_ANALYTICS", "0")
        .output()
        .unwrap();
    assert!(
        verify.status.success(),
        "{}",
        String::from_utf8_lossy(&verify.stderr)
    );
}

#[test]
fn process_refuses_a_ros1_log_rather_than_mix_profiles() {
    let Some(log) = ouster() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.mcap");
    let err = run_err(&["process", s(&log), "-o", s(&out)]);
    assert!(err.contains("a ROS 1 log"), "{err}");
    assert!(err.contains("os1-64-ros1.mcap"), "{err}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
