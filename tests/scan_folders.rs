//! `convert` of folders of PCD and PLY scans, as mapping tools export them: every form gives the
//! same map as the same scans and poses converted from the KITTI layout, and every field of
//! the files reaches the PointCloud2.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use scanmap::ros2::{self, PointCloud2, datatype};

const FORMATS: [&str; 6] = [
    "pcd-ascii",
    "pcd-binary",
    "pcd-compressed",
    "ply-ascii",
    "ply-binary",
    "ply-binary-be",
];

/// The scans of the KITTI-layout `seq` written as a folder `dir/FORMAT` (see
/// `write_scan_folder.py`), and where its log goes.
fn scan_folder(python: &Path, seq: &Path, dir: &Path, format: &str) -> (PathBuf, PathBuf) {
    let folder = dir.join(format);
    run_python(
        python,
        "write_scan_folder.py",
        &[s(seq), s(&folder), format],
    );
    (folder, dir.join(format!("{format}.mcap")))
}

/// The grid messages of `log` processed with TF's poses: topic, log time, CRC-32 of the bytes.
fn grids(python: &Path, log: &Path, dir: &Path) -> String {
    let processed = dir.join(format!(
        "{}-processed.mcap",
        log.file_stem().unwrap().to_str().unwrap()
    ));
    run_ok(&[
        "process",
        s(log),
        "-o",
        s(&processed),
        "-q",
        "--poses",
        "tf",
    ]);
    run_python(python, "grid_digest.py", &[s(&processed)])
}

#[test]
fn every_pcd_and_ply_form_gives_the_grids_of_the_same_scans_from_kitti() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (seq, kitti) = converted(dir.path(), "kitti", (4, 16, 600), &[]);
    let expected = grids(&python, &kitti, dir.path());
    assert!(
        expected.matches("/scanmap/grid/scan").count() == 4,
        "{expected}"
    );
    // The poses to the bit: those the KITTI log's TF holds.
    let poses = dir.path().join("poses.tum");
    run_python(&python, "tf_to_tum.py", &[s(&kitti), s(&poses)]);
    for format in FORMATS {
        let (folder, log) = scan_folder(&python, &seq, dir.path(), format);
        let out = run_ok(&[
            "convert",
            s(&folder),
            "-o",
            s(&log),
            "--poses",
            s(&poses),
            "--json",
        ]);
        let summary: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(summary["scans"], 4, "{format}");
        assert_eq!(grids(&python, &log, dir.path()), expected, "{format}");
    }
}

#[test]
fn every_field_of_the_files_reaches_the_cloud_with_its_type() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 2, 16, 300);
    for format in ["pcd-compressed", "ply-binary-be"] {
        let (folder, log) = scan_folder(&python, &seq, dir.path(), format);
        // No poses: a warning, the clouds alone, at 10 Hz.
        let err = run(&["convert", s(&folder), "-o", s(&log), "--json"]);
        assert!(err.status.success());
        assert!(String::from_utf8_lossy(&err.stderr).contains("no --poses"));
        let messages = messages(&log);
        let clouds: Vec<_> = messages.iter().filter(|m| m.0 == "/points").collect();
        assert_eq!(clouds.len(), 2, "{format}");
        assert_eq!(clouds[1].1, 100_000_000, "{format}: 10 Hz");
        assert!(!messages.iter().any(|m| m.0 == "/tf"), "{format}");
        let cloud: PointCloud2 = ros2::cdr::decode(&clouds[0].3, "PointCloud2").unwrap();
        let fields: Vec<_> = cloud
            .fields
            .iter()
            .map(|f| (f.name.as_str(), f.offset, f.datatype))
            .collect();
        assert_eq!(
            fields,
            [
                ("x", 0, datatype::FLOAT32),
                ("y", 4, datatype::FLOAT32),
                ("z", 8, datatype::FLOAT32),
                ("intensity", 12, datatype::FLOAT32),
                ("ring", 16, datatype::UINT16)
            ],
            "{format}"
        );
        assert_eq!(
            (cloud.point_step, cloud.header.frame_id.as_str()),
            (18, "lidar")
        );
        let bin = std::fs::read(seq.join("velodyne/000000.bin")).unwrap();
        assert_eq!(cloud.width as usize, bin.len() / 16, "{format}");
        for (k, point) in cloud.data.chunks(18).enumerate().take(100) {
            assert_eq!(point[..16], bin[k * 16..k * 16 + 16], "{format}: point {k}");
            assert_eq!(u16::from_le_bytes([point[16], point[17]]), (k % 64) as u16);
        }
    }
}

#[test]
fn a_bad_scan_file_is_an_error_naming_it_and_leaves_no_log() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("scans");
    std::fs::create_dir(&folder).unwrap();
    let good =
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n";
    std::fs::write(folder.join("a.pcd"), good).unwrap();
    std::fs::write(
        folder.join("b.pcd"),
        good.replace("DATA ascii", "DATA lzma"),
    )
    .unwrap();
    std::fs::write(
        folder.join("c.ply"),
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar float x\nend_header\n",
    )
    .unwrap();
    let out = dir.path().join("out.mcap");
    let err = run_err(&["convert", s(&folder), "-o", s(&out)]);
    assert!(err.contains("b.pcd:7:") && err.contains("lzma"), "{err}");
    assert!(!out.exists());
    std::fs::remove_file(folder.join("b.pcd")).unwrap();
    let err = run_err(&["convert", s(&folder), "-o", s(&out)]);
    assert!(err.contains("c.ply:4:") && err.contains("list"), "{err}");
    assert!(!out.exists());
    // Poses that do not match the scans in number.
    std::fs::remove_file(folder.join("c.ply")).unwrap();
    let poses = dir.path().join("poses.tum");
    std::fs::write(&poses, "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n").unwrap();
    let err = run_err(&["convert", s(&folder), "-o", s(&out), "--poses", s(&poses)]);
    assert!(err.contains("2 poses for the 1 scans"), "{err}");
    assert!(!out.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        2,
        "only the folder and poses"
    );
}
