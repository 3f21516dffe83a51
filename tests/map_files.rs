//! `process --map-out`: the voxel map cloud as PLY and PCD files, read back by Open3D and by
//! scanmap's own scan-file readers, against the points `/scanmap/map_points` carries.

mod common;

use std::path::Path;

use common::*;
use scanmap::pointcloud::Point;
use scanmap::ros2::{self, PointCloud2};

/// Points sorted by their bits, so that sets compare exactly.
fn sorted(mut points: Vec<Point>) -> Vec<Point> {
    points.sort_by_key(|p| p.map(f32::to_bits));
    points
}

/// Every point of every `/scanmap/map_points` message of `log`.
fn map_points(log: &Path) -> Vec<Point> {
    let mut all = Vec::new();
    for (topic, _, _, data) in messages(log) {
        if topic == "/scanmap/map_points" {
            let cloud: PointCloud2 = ros2::cdr::decode(&data, "cloud").unwrap();
            all.extend(scanmap::kitti::scan_points(cloud.data));
        }
    }
    all
}

fn floats(bytes: &[u8]) -> Vec<Point> {
    bytes
        .chunks_exact(16)
        .map(|p| {
            std::array::from_fn(|i| f32::from_le_bytes(p[4 * i..4 * i + 4].try_into().unwrap()))
        })
        .collect()
}

#[test]
fn ply_and_pcd_map_files_hold_exactly_the_map_points_open3d_and_scanmap_read_them() {
    let dir = tempfile::tempdir().unwrap();
    let (_, log) = converted(dir.path(), "in", (25, 16, 500), &[]);
    let (ply, pcd) = (dir.path().join("map.ply"), dir.path().join("map.PCD"));
    let mut outs = Vec::new();
    for file in [&ply, &pcd] {
        let out = dir.path().join(format!(
            "{}.mcap",
            file.extension().unwrap().to_string_lossy()
        ));
        run_ok(&[
            "process",
            s(&log),
            "-o",
            s(&out),
            "-q",
            "--map-out",
            s(file),
        ]);
        outs.push(out);
    }
    let want = sorted(map_points(&outs[0]));
    assert!(want.len() > 10_000, "{}", want.len());
    assert_eq!(sorted(map_points(&outs[1])), want);
    // scanmap's own scan-file readers.
    let read = |path: &Path| {
        let bytes = std::fs::read(path).unwrap();
        let cloud = if path == ply {
            scanmap::cloud_file::ply::read(&bytes, path).unwrap()
        } else {
            scanmap::cloud_file::pcd::read(&bytes, path).unwrap()
        };
        let names: Vec<&str> = cloud.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "y", "z", "intensity"]);
        assert_eq!(cloud.point_step, 16);
        floats(&cloud.data)
    };
    assert_eq!(sorted(read(&ply)), want);
    assert_eq!(sorted(read(&pcd)), want);
    // Open3D.
    let Some(python) = python() else { return };
    for file in [&ply, &pcd] {
        let raw = dir.path().join("open3d.bin");
        let out = run_python(&python, "read_cloud_file.py", &[s(file), s(&raw)]);
        let info: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(
            info["legacy_points"].as_u64().unwrap() as usize,
            want.len(),
            "{info}"
        );
        assert_eq!(
            sorted(floats(&std::fs::read(&raw).unwrap())),
            want,
            "{}",
            file.display()
        );
    }
}

#[test]
fn a_map_file_of_an_unknown_kind_or_in_a_missing_folder_is_an_error_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let (_, log) = converted(dir.path(), "in", (2, 8, 200), &[]);
    let out = dir.path().join("out.mcap");
    let las = dir.path().join("map.las");
    let err = run_err(&["process", s(&log), "-o", s(&out), "--map-out", s(&las)]);
    assert!(
        err.contains(s(&las)) && err.contains(".ply or .pcd"),
        "{err}"
    );
    let missing = dir.path().join("gone/map.ply");
    let err = run_err(&["process", s(&log), "-o", s(&out), "--map-out", s(&missing)]);
    assert!(err.contains("does not exist"), "{err}");
    assert!(!out.exists() && !las.exists());
}
