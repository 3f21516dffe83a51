//! `process --trajectory-out`: the sensor's poses as evo reads them (its TUM and KITTI readers,
//! from PyPI `evo`), against the generator's true poses and times.

mod common;

use std::path::Path;

use common::*;
use scanmap::math::{Isometry, Quaternion, UnitQuaternion};
use serde_json::Value;

/// The generator's true LiDAR poses and times of `seq`.
fn truth(seq: &Path) -> (Vec<Isometry>, Vec<f64>) {
    let text = std::fs::read_to_string(seq.join("truth/world_from_lidar.txt")).unwrap();
    let poses = scanmap::kitti::parse_poses(&text, "truth".as_ref()).unwrap();
    let text = std::fs::read_to_string(seq.join("times.txt")).unwrap();
    let times = scanmap::kitti::parse_times(&text, "times".as_ref()).unwrap();
    (poses, times)
}

/// `read_trajectory.py`'s positions and rotations.
fn poses_of(read: &Value) -> Vec<Isometry> {
    let rows = |key: &str| -> Vec<Vec<f64>> {
        (read[key].as_array().unwrap().iter())
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect()
            })
            .collect()
    };
    rows("positions")
        .iter()
        .zip(rows("quaternions_wxyz"))
        .map(|(t, q)| {
            Isometry::from_parts(
                scanmap::math::Translation3::new(t[0], t[1], t[2]),
                UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])),
            )
        })
        .collect()
}

fn assert_poses(got: &[Isometry], want: &[Isometry]) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let off = (g.translation.vector - w.translation.vector).norm();
        let turn = g.rotation.angle_to(&w.rotation);
        assert!(
            off < 1e-6 && turn < 1e-6,
            "scan {i}: {off} m, {turn} rad off"
        );
    }
}

#[test]
fn the_trajectory_file_holds_every_mapped_scan_as_evo_reads_it() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let start_time = ["--start-time", "2011-09-30T12:00:00Z"];
    let (seq, log) = converted(dir.path(), "in", (12, 16, 400), &start_time);
    let (true_poses, times) = truth(&seq);
    let start = 1_317_384_000.0; // 2011-09-30T12:00:00Z

    let tum = dir.path().join("poses.tum");
    let out = dir.path().join("out.mcap");
    run_ok(&[
        "process",
        s(&log),
        "-o",
        s(&out),
        "-q",
        "--trajectory-out",
        s(&tum),
    ]);
    let read: Value = serde_json::from_str(&run_python(
        &python,
        "read_trajectory.py",
        &[s(&tum), "tum"],
    ))
    .unwrap();
    assert_poses(&poses_of(&read), &true_poses);
    let stamps: Vec<f64> = (read["stamps"].as_array().unwrap().iter())
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (got, t) in stamps.iter().zip(&times) {
        assert!((got - (start + t)).abs() < 1e-6, "{got} vs {}", start + t);
    }

    let kitti = dir.path().join("poses.txt");
    let args = [
        "--trajectory-out",
        s(&kitti),
        "--trajectory-format",
        "kitti",
    ];
    let mut all = vec!["process", s(&log), "-o", s(&out), "-q"];
    all.extend(args);
    run_ok(&all);
    let read: Value = serde_json::from_str(&run_python(
        &python,
        "read_trajectory.py",
        &[s(&kitti), "kitti"],
    ))
    .unwrap();
    assert_poses(&poses_of(&read), &true_poses);
}

#[test]
fn a_trajectory_file_in_a_missing_folder_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let (_, log) = converted(dir.path(), "in", (2, 16, 100), &[]);
    let out = dir.path().join("out.mcap");
    let missing = dir.path().join("nope/poses.tum");
    let err = run_err(&[
        "process",
        s(&log),
        "-o",
        s(&out),
        "--trajectory-out",
        s(&missing),
    ]);
    assert!(
        err.contains("output folder") && err.contains("nope"),
        "{err}"
    );
    assert!(!out.exists());
}
