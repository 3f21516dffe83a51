//! `convert` of KITTI raw drives: a synthetic drive laid out as the KITTI raw data set ships
//! it (`write_raw_drive.py`), checked against the drive as pykitti reads it.

mod common;

use std::path::{Path, PathBuf};

use common::*;

/// A synthetic sequence written again as a raw drive under `dir`; the drive's folder.
fn drive(python: &Path, dir: &Path) -> PathBuf {
    let seq = dir.join("seq");
    synth(&seq, 6, 16, 600);
    let out = run_python(
        python,
        "write_raw_drive.py",
        &[s(&seq), s(&dir.join("raw"))],
    );
    PathBuf::from(out.trim())
}

#[test]
fn a_raw_drive_converts_with_the_poses_and_times_pykitti_reads_from_it() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let drive = drive(&python, dir.path());
    let log = dir.path().join("raw.mcap");
    // Told from what the folder holds.
    run_ok(&["convert", s(&drive), "-o", s(&log), "-q"]);
    let check: serde_json::Value = serde_json::from_str(&run_python(
        &python,
        "check_raw_drive.py",
        &[s(&log), s(&drive)],
    ))
    .unwrap();
    assert_eq!(check["scans"], 6, "{check}");
    assert_eq!(check["tf"], 6, "{check}");
    assert_eq!(check["frames"], serde_json::json!([["world", "velo_link"]]));
    let error = check["pose_error"].as_f64().unwrap();
    assert!(error < 1e-6, "{check}");
    for exact in [
        "tf_stamps_exact",
        "cloud_stamps_exact",
        "cloud_bytes_exact",
        "fix_stamps_exact",
        "fixes_exact",
        "imu_exact",
    ] {
        assert_eq!(check[exact], true, "{exact}: {check}");
    }
    assert_eq!(check["cloud_frames"], serde_json::json!(["velo_link"]));
    // 6 × (tf, pose, fix, imu, cloud) and the static velo_link → imu_link.
    assert_eq!(check["decoded"], 31, "{check}");

    // It maps, posed by its own TF.
    let out = dir.path().join("processed.mcap");
    let summary: serde_json::Value = serde_json::from_str(&run_ok(&[
        "process",
        s(&log),
        "-o",
        s(&out),
        "--json",
        "--poses",
        "tf",
    ]))
    .unwrap();
    assert_eq!(summary["scans"], 6, "{summary}");
    assert_eq!(summary["world_frame"], "world");
}

#[test]
fn a_bad_raw_drive_fails_naming_the_file_and_line_and_writes_nothing() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let drive = drive(&python, dir.path());
    let log = dir.path().join("raw.mcap");
    let record = drive.join("oxts/data/0000000003.txt");
    let text = std::fs::read_to_string(&record).unwrap();
    let short = text.trim_end().rsplit_once(' ').unwrap().0.to_string();
    std::fs::write(&record, short + "\n").unwrap();
    let err = run_err(&["convert", s(&drive), "-o", s(&log)]);
    assert!(
        err.contains("0000000003.txt:1: oxts: expected 30 numbers, found 29"),
        "{err}"
    );
    assert!(!log.exists());
    std::fs::write(&record, text).unwrap();

    let stamps = drive.join("velodyne_points/timestamps.txt");
    let lines = std::fs::read_to_string(&stamps).unwrap();
    std::fs::write(
        &stamps,
        lines.replacen("2011-09-26 13:02:2", "2011-09-26 13:62:2", 1),
    )
    .unwrap();
    let err = run_err(&["convert", s(&drive), "-o", s(&log)]);
    assert!(err.contains("timestamps.txt:1:"), "{err}");
    std::fs::write(&stamps, &lines).unwrap();
    let fewer: String = lines.lines().skip(1).map(|l| format!("{l}\n")).collect();
    std::fs::write(&stamps, fewer).unwrap();
    let err = run_err(&["convert", s(&drive), "-o", s(&log)]);
    assert!(err.contains("5 timestamps for 6 scans"), "{err}");
    std::fs::write(&stamps, &lines).unwrap();

    std::fs::remove_file(drive.parent().unwrap().join("calib_imu_to_velo.txt")).unwrap();
    let err = run_err(&["convert", s(&drive), "-o", s(&log), "--format", "kitti-raw"]);
    assert!(err.contains("no calib_imu_to_velo.txt"), "{err}");
    assert!(!log.exists());
}
