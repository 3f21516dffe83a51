//! `view` against `process` on logs that other tools wrote, in the layouts they write: the Python
//! `mcap-ros2-support` writer's 1 MiB chunks, chunks of mixed topics, a chunk per message, no
//! chunks; TF slower than the clouds, TF on `/tf_static` only, a log longer than the TF
//! history; each starting at a real date. For each, `view` of the log and `view` of what
//! `process` made of it must pose every cloud `process` mapped, with the same poses (read back
//! from the recording with Rerun's CLI) and no "skipped" warning; and the poses must be the
//! writer's.
#![cfg(feature = "rerun")]

mod common;

use std::path::Path;

use common::*;
use serde_json::Value;

/// A pose as (translation, quaternion xyzw).
type Pose = ([f64; 3], [f64; 4]);

fn pose_of(translation: &Value, rotation: &Value) -> Pose {
    let f = |v: &Value, i: usize| v[i].as_f64().unwrap();
    (
        [f(translation, 0), f(translation, 1), f(translation, 2)],
        [
            f(rotation, 0),
            f(rotation, 1),
            f(rotation, 2),
            f(rotation, 3),
        ],
    )
}

/// Whether two poses agree to the precision of a Rerun recording (float32).
fn close(a: &Pose, b: &Pose) -> bool {
    let t = (0..3).all(|i| (a.0[i] - b.0[i]).abs() < 1e-4 * (1.0 + a.0[i].abs()));
    // q and −q are the same rotation.
    let dot: f64 = (0..4).map(|i| a.1[i] * b.1[i]).sum();
    t && (dot.abs() - 1.0).abs() < 1e-6
}

/// The poses of the last `/scanmap/trajectory` of a processed log, decoded by mcap-ros2.
fn trajectory(python: &Path, log: &Path) -> Vec<Pose> {
    let out = run_python(
        python,
        "decode_to_json.py",
        &[s(log), "/scanmap/trajectory"],
    );
    let last: Value = serde_json::from_str(out.lines().last().expect("a trajectory")).unwrap();
    last["message"]["poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let pose = &p["pose"];
            let t = &pose["position"];
            let q = &pose["orientation"];
            pose_of(
                &serde_json::json!([t["x"], t["y"], t["z"]]),
                &serde_json::json!([q["x"], q["y"], q["z"], q["w"]]),
            )
        })
        .collect()
}

/// `view LOG --save`: its summary, which must report no skipped cloud, and the sensor poses of
/// the recording, one per scan in scan order.
fn view_poses(python: &Path, log: &Path, rrd: &Path) -> (Value, Vec<Pose>) {
    let out = run_ok(&["view", s(log), "--save", s(rrd), "--json"]);
    let summary: Value = serde_json::from_str(&out).unwrap();
    let warnings = summary["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .all(|w| !w.as_str().unwrap().contains("skipped")),
        "view {}: {warnings:#?}",
        log.display()
    );
    assert_eq!(summary["unposed"], 0, "{summary:#}");
    let rows = run_python(python, "rrd_poses.py", &[s(rrd), s(&rerun_cli(python))]);
    let rows: Value = serde_json::from_str(&rows).unwrap();
    let poses = rows
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(i, row)| {
            assert_eq!(row["scan"], i, "scans in order, none missing: {rows}");
            pose_of(&row["translation"], &row["quaternion"])
        })
        .collect();
    (summary, poses)
}

fn assert_same_poses(what: &str, got: &[Pose], want: &[Pose]) {
    assert_eq!(
        got.len(),
        want.len(),
        "{what}: {} poses, not {}",
        got.len(),
        want.len()
    );
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(close(g, w), "{what}: scan {i}: {g:?}, not {w:?}");
    }
}

/// Writes a log with `write_ros2_log.py ARGS`, processes it and views both; every pose must
/// agree with the writer's truth.
fn check(name: &str, scans: usize, args: &[&str]) {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join(format!("{name}.mcap"));
    let mut all = vec![s(&input).to_string(), "--scans".into(), scans.to_string()];
    all.extend(args.iter().map(|a| a.to_string()));
    let all: Vec<&str> = all.iter().map(String::as_str).collect();
    let truth: Value =
        serde_json::from_str(&run_python(&python, "write_ros2_log.py", &all)).unwrap();
    let truth: Vec<Pose> = truth
        .as_array()
        .unwrap()
        .iter()
        .map(|p| pose_of(&p["translation"], &p["rotation"]))
        .collect();
    assert_eq!(truth.len(), scans);

    let processed = dir.path().join("processed.mcap");
    let out = run_ok(&["process", s(&input), "-o", s(&processed), "--json"]);
    let summary: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(summary["scans"], scans, "process: {summary:#}");
    assert_eq!(summary["unposed"], 0, "process: {summary:#}");
    let mapped = trajectory(&python, &processed);
    assert_same_poses("process", &mapped, &truth);

    let (summary, viewed) = view_poses(&python, &input, &dir.path().join("input.rrd"));
    assert_eq!(summary["scans"], scans, "view: {summary:#}");
    assert_same_poses("view of the log", &viewed, &mapped);
    let (summary, viewed) = view_poses(&python, &processed, &dir.path().join("processed.rrd"));
    assert_eq!(summary["scans"], scans, "view: {summary:#}");
    assert!(summary["processed"].as_bool().unwrap(), "{summary:#}");
    assert_same_poses("view of the processed log", &viewed, &mapped);
}

#[test]
fn view_poses_every_cloud_of_a_log_in_the_python_writers_one_mib_chunks() {
    // Clouds of about 1 MB: each chunk holds about one cloud, its /tf and a chatter message.
    check("chunked", 30, &["--points", "60000"]);
}

#[test]
fn view_poses_every_cloud_of_a_log_whose_chunks_mix_every_topic() {
    check("mixed", 30, &["--chunk-size", "64000000"]);
}

#[test]
fn view_poses_every_cloud_of_a_log_with_a_chunk_per_message() {
    check("per-message", 30, &["--chunk-size", "1"]);
}

#[test]
fn view_poses_every_cloud_of_an_unchunked_log() {
    check("unchunked", 30, &["--unchunked"]);
}

#[test]
fn view_poses_every_cloud_with_tf_at_a_tenth_of_the_cloud_rate() {
    // 1 Hz TF: each cloud waits longer than process's 0.5 s for the sample after it.
    check("slow-tf", 30, &["--tf-every", "10"]);
}

#[test]
fn view_poses_every_cloud_with_tf_on_tf_static_only() {
    check("static", 30, &["--tf-static"]);
}

#[test]
fn view_poses_every_cloud_when_two_share_a_log_time() {
    check("pairs", 30, &["--pairs"]);
}

#[test]
fn view_poses_every_cloud_of_a_log_longer_than_the_tf_history() {
    // 40 s at 2 Hz; process keeps 30 s of TF.
    check("long", 80, &["--rate", "2", "--points", "1000"]);
}

#[test]
fn view_poses_every_cloud_of_a_converted_log_that_starts_at_a_real_date() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let start_time = ["--start-time", "2011-09-30T12:00:00Z"];
    let (_, log) = converted(dir.path(), "dated", (12, 16, 400), &start_time);
    let processed = dir.path().join("processed.mcap");
    run_ok(&["process", s(&log), "-o", s(&processed), "-q"]);
    let mapped = trajectory(&python, &processed);
    assert_eq!(mapped.len(), 12);
    let (_, viewed) = view_poses(&python, &log, &dir.path().join("log.rrd"));
    assert_same_poses("view of the converted log", &viewed, &mapped);
    let (_, viewed) = view_poses(&python, &processed, &dir.path().join("processed.rrd"));
    assert_same_poses("view of the processed log", &viewed, &mapped);
}
