//! `scanmap convert` and `scanmap info` end to end: what lands in the log, and a clear error
//! for each bad input.

mod common;

use std::path::Path;

use common::*;
use scanmap::math::{Isometry, Point3, isometry_from_row_major_3x4};
use scanmap::ros2::{self, PointCloud2, PoseStamped, TFMessage};

fn read_truth_poses(seq: &Path) -> Vec<Isometry> {
    std::fs::read_to_string(seq.join("truth/world_from_lidar.txt"))
        .unwrap()
        .lines()
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
            isometry_from_row_major_3x4(&v.try_into().unwrap()).unwrap()
        })
        .collect()
}

#[test]
fn poses_in_the_log_are_the_generators_true_poses_and_points_register_onto_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 4, 16, 500);
    let log = dir.path().join("out.mcap");
    run_ok(&["convert", s(&seq), "-o", s(&log), "--quiet"]);
    let truth = read_truth_poses(&seq);
    let msgs = messages(&log);
    let poses: Vec<PoseStamped> = msgs
        .iter()
        .filter(|m| m.0 == "/kitti/pose")
        .map(|m| ros2::cdr::decode(&m.3, "pose").unwrap())
        .collect();
    assert_eq!(poses.len(), 4);
    let clouds: Vec<_> = msgs
        .iter()
        .filter(|m| m.0 == "/kitti/velodyne_points")
        .collect();
    for (frame, (pose, cloud_msg)) in poses.iter().zip(&clouds).enumerate() {
        let p = pose.pose.position;
        let t = truth[frame].translation.vector;
        assert!((p.x - t.x).abs() < 1e-6 && (p.y - t.y).abs() < 1e-6 && (p.z - t.z).abs() < 1e-6);
        let world_from_lidar = scanmap::ros2::Transform {
            translation: scanmap::ros2::Vector3 {
                x: p.x,
                y: p.y,
                z: p.z,
            },
            rotation: pose.pose.orientation,
        }
        .to_isometry();
        assert!(world_from_lidar.rotation.angle_to(&truth[frame].rotation) < 1e-6);

        // Register the cloud with the logged pose; it lands on the generator's world points.
        let cloud: PointCloud2 = ros2::cdr::decode(&cloud_msg.3, "cloud").unwrap();
        let world_truth = std::fs::read(seq.join(format!("truth/{frame:06}.bin"))).unwrap();
        assert_eq!(world_truth.len(), cloud.data.len());
        let mut worst: f64 = 0.0;
        for (point, truth) in
            scanmap::kitti::scan_points(cloud.data).zip(scanmap::kitti::scan_points(&world_truth))
        {
            let w =
                world_from_lidar * Point3::new(point[0] as f64, point[1] as f64, point[2] as f64);
            let d = (w - Point3::new(truth[0] as f64, truth[1] as f64, truth[2] as f64)).norm();
            worst = worst.max(d);
        }
        assert!(
            worst < 1e-3,
            "frame {frame}: registered points off by {worst} m"
        );
    }
}

#[test]
fn messages_are_stamped_with_the_times_file_and_ordered_tf_pose_cloud() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 3, 4, 100);
    std::fs::write(seq.join("times.txt"), "0.0\n0.1036\n0.2072\n").unwrap();
    let log = dir.path().join("out.mcap");
    run_ok(&[
        "convert",
        s(&seq),
        "-o",
        s(&log),
        "--quiet",
        "--start-time",
        "2011-09-30T12:00:00Z",
    ]);
    let start = 1_317_384_000_000_000_000u64;
    let msgs = messages(&log);
    let topics: Vec<&str> = msgs.iter().map(|m| m.0.as_str()).collect();
    assert_eq!(
        topics[..4],
        ["/tf_static", "/tf", "/kitti/pose", "/kitti/velodyne_points"]
    );
    assert_eq!(msgs.len(), 1 + 3 * 3);
    for m in &msgs {
        assert_eq!(m.1, m.2, "log time = publish time");
    }
    let cloud_times: Vec<u64> = msgs
        .iter()
        .filter(|m| m.0.ends_with("points"))
        .map(|m| m.1)
        .collect();
    assert_eq!(
        cloud_times,
        [start, start + 103_600_000, start + 207_200_000]
    );
    let tf: TFMessage = ros2::cdr::decode(&msgs[1].3, "tf").unwrap();
    assert_eq!(tf.transforms[0].header.stamp.to_nanos(), start);
}

#[test]
fn the_same_input_gives_a_byte_identical_file() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 5, 16, 400);
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    run_ok(&["convert", s(&seq), "-o", s(&a), "--quiet"]);
    run_ok(&["convert", s(&seq), "-o", s(&b), "--quiet"]);
    assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap());
}

#[test]
fn scans_are_matched_to_poses_and_times_by_frame_number() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 6, 4, 100);
    // Keep frames 3 and 5 only, beside the complete poses and times files.
    for frame in [0, 1, 2, 4] {
        std::fs::remove_file(seq.join(format!("velodyne/{frame:06}.bin"))).unwrap();
    }
    std::fs::write(seq.join("velodyne/README.txt"), "not a scan").unwrap();
    let log = dir.path().join("out.mcap");
    run_ok(&["convert", s(&seq), "-o", s(&log), "--quiet"]);
    let truth = read_truth_poses(&seq);
    let times: Vec<f64> = std::fs::read_to_string(seq.join("times.txt"))
        .unwrap()
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    let poses: Vec<(u64, PoseStamped)> = messages(&log)
        .iter()
        .filter(|m| m.0 == "/kitti/pose")
        .map(|m| (m.1, ros2::cdr::decode(&m.3, "pose").unwrap()))
        .collect();
    assert_eq!(poses.len(), 2);
    for ((time, pose), frame) in poses.iter().zip([3, 5]) {
        assert_eq!(*time, (times[frame] * 1e9).round() as u64);
        assert!((pose.pose.position.x - truth[frame].translation.vector.x).abs() < 1e-6);
    }
}

#[test]
fn convert_json_summary_and_info_agree_with_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 4, 8, 200);
    let log = dir.path().join("out.mcap");
    let summary: serde_json::Value =
        serde_json::from_str(&run_ok(&["convert", s(&seq), "-o", s(&log), "--json"])).unwrap();
    assert_eq!(summary["scans"], 4);
    let points = summary["points"].as_u64().unwrap();
    assert_eq!(summary["input_bytes"].as_u64().unwrap(), points * 16);
    assert_eq!(
        summary["output_bytes"].as_u64().unwrap(),
        std::fs::metadata(&log).unwrap().len()
    );

    let info: serde_json::Value =
        serde_json::from_str(&run_ok(&["info", s(&log), "--json"])).unwrap();
    assert_eq!(info["profile"], "ros2");
    assert_eq!(info["messages"], 13);
    let channels = info["channels"].as_array().unwrap();
    let count =
        |topic: &str| channels.iter().find(|c| c["topic"] == topic).unwrap()["messages"].clone();
    assert_eq!(count("/kitti/velodyne_points"), 4);
    assert_eq!(count("/tf_static"), 1);
    assert!(info["compression"]["zstd"]["chunks"].as_u64().unwrap() >= 1);
    let text = run_ok(&["info", s(&log)]);
    assert!(
        text.contains("sensor_msgs/msg/PointCloud2") && text.contains("zstd"),
        "{text}"
    );
}

#[test]
fn output_is_silent_off_a_terminal_and_with_quiet() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 2, 4, 100);
    let out = run(&[
        "convert",
        s(&seq),
        "-o",
        s(&dir.path().join("o.mcap")),
        "--quiet",
    ]);
    assert!(out.status.success());
    assert!(out.stdout.is_empty() && out.stderr.is_empty(), "{:?}", out);
    let out = run(&["convert", s(&seq), "-o", s(&dir.path().join("o.mcap"))]);
    assert!(
        out.stderr.is_empty(),
        "no progress bar when stderr is not a terminal"
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("2 scans"));
}

// ---- Missing pieces: a warning and a default ----

/// Converts a `scans`-scan sequence without its file `missing`; the conversion must succeed.
/// Returns the folder (kept alive), the log's messages and stderr.
fn convert_without(missing: &str, scans: usize) -> (tempfile::TempDir, Vec<LogMessage>, String) {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, scans, 4, 100);
    std::fs::remove_file(seq.join(missing)).unwrap();
    let log = dir.path().join("o.mcap");
    let out = run(&["convert", s(&seq), "-o", s(&log), "--quiet"]);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    let msgs = messages(&log);
    (dir, msgs, stderr)
}

#[test]
fn without_calib_the_ideal_axes_are_used_with_a_warning() {
    let (_dir, msgs, stderr) = convert_without("calib.txt", 2);
    assert!(
        stderr.contains("warning:") && stderr.contains("calib.txt: no Tr calibration"),
        "{stderr}"
    );
    let tf: TFMessage = ros2::cdr::decode(&msgs[0].3, "tf_static").unwrap();
    let t = tf.transforms[0].transform.translation;
    assert_eq!(
        (t.x, t.y, t.z),
        (0.0, 0.0, 0.0),
        "ideal axes have no lever arm"
    );
}

#[test]
fn without_times_frames_are_10_hz_with_a_warning() {
    let (_dir, msgs, stderr) = convert_without("times.txt", 3);
    assert!(
        stderr.contains("times.txt: missing; assuming 10 Hz"),
        "{stderr}"
    );
    let times: Vec<u64> = msgs
        .iter()
        .filter(|m| m.0.ends_with("points"))
        .map(|m| m.1)
        .collect();
    assert_eq!(times, [0, 100_000_000, 200_000_000]);
}

#[test]
fn without_poses_the_scans_are_converted_alone_with_a_warning() {
    let (_dir, msgs, stderr) = convert_without("poses.txt", 2);
    assert!(stderr.contains("no poses"), "{stderr}");
    let topics: Vec<&str> = msgs.iter().map(|m| m.0.as_str()).collect();
    assert_eq!(
        topics,
        [
            "/tf_static",
            "/kitti/velodyne_points",
            "/kitti/velodyne_points"
        ]
    );
}

#[test]
fn poses_are_found_in_the_official_layout_beside_sequences() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("sequences/07");
    synth(&seq, 2, 4, 100);
    std::fs::create_dir_all(dir.path().join("poses")).unwrap();
    std::fs::rename(seq.join("poses.txt"), dir.path().join("poses/07.txt")).unwrap();
    let out = run(&[
        "convert",
        s(&seq),
        "-o",
        s(&dir.path().join("o.mcap")),
        "--quiet",
    ]);
    assert!(out.status.success());
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        messages(&dir.path().join("o.mcap"))
            .iter()
            .filter(|m| m.0 == "/tf")
            .count(),
        2
    );
}

// ---- Bad input: an error naming the file and position, exit 1, nothing written ----

/// A 2-scan sequence in a fresh folder; returns (tempdir, sequence, output path).
fn sequence() -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 2, 4, 100);
    let out = dir.path().join("out.mcap");
    (dir, seq, out)
}

fn convert_fails(seq: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec!["convert", s(seq), "-o", s(out)];
    args.extend_from_slice(extra);
    let stderr = run_err(&args);
    assert!(
        !out.exists(),
        "no output under the requested name after a failure"
    );
    let leftovers: Vec<_> = std::fs::read_dir(out.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("partial"))
        .collect();
    assert!(
        leftovers.is_empty(),
        "temporary files left behind: {leftovers:?}"
    );
    stderr
}

#[test]
fn a_bin_whose_size_is_not_a_multiple_of_16_is_named_with_its_offset() {
    let (_dir, seq, out) = sequence();
    let bin = seq.join("velodyne/000001.bin");
    let mut bytes = std::fs::read(&bin).unwrap();
    bytes.truncate(bytes.len() - 5);
    std::fs::write(&bin, &bytes).unwrap();
    let err = convert_fails(&seq, &out, &[]);
    assert!(
        err.contains("000001.bin") && err.contains("not a multiple of 16"),
        "{err}"
    );
    assert!(
        err.contains(&format!("byte offset {}", bytes.len() / 16 * 16)),
        "{err}"
    );
}

#[test]
fn a_pose_line_without_12_numbers_is_named_with_its_line() {
    let (_dir, seq, out) = sequence();
    let text = std::fs::read_to_string(seq.join("poses.txt")).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    let short = lines[1].rsplit_once(' ').unwrap().0.to_string();
    lines[1] = &short;
    std::fs::write(seq.join("poses.txt"), lines.join("\n")).unwrap();
    let err = convert_fails(&seq, &out, &[]);
    assert!(
        err.contains("poses.txt:2: pose: expected 12 numbers, found 11"),
        "{err}"
    );
}

#[test]
fn a_non_number_in_a_pose_is_named_with_line_and_field() {
    let (_dir, seq, out) = sequence();
    let text = std::fs::read_to_string(seq.join("poses.txt")).unwrap();
    let bad = text.replacen(' ', " abc ", 1);
    std::fs::write(seq.join("poses.txt"), bad).unwrap();
    let err = convert_fails(&seq, &out, &[]);
    assert!(
        err.contains("poses.txt:1: pose: field 2 is \"abc\", not a number"),
        "{err}"
    );
}

#[test]
fn a_non_rotation_pose_is_rejected() {
    let (_dir, seq, out) = sequence();
    std::fs::write(
        seq.join("poses.txt"),
        "2 0 0 0 0 2 0 0 0 0 2 0\n1 0 0 0 0 1 0 0 0 0 1 0\n",
    )
    .unwrap();
    let err = convert_fails(&seq, &out, &[]);
    assert!(
        err.contains("poses.txt:1: pose: the 3x3 block is not a rotation"),
        "{err}"
    );
}

#[test]
fn a_frame_past_the_end_of_the_poses_names_both_files() {
    let (_dir, seq, out) = sequence();
    let text = std::fs::read_to_string(seq.join("poses.txt")).unwrap();
    std::fs::write(seq.join("poses.txt"), text.lines().next().unwrap()).unwrap();
    let err = convert_fails(&seq, &out, &[]);
    assert!(err.contains("poses.txt: frame 1 (from"), "{err}");
    assert!(
        err.contains("000001.bin) is past the end of the file, which has 1 entries"),
        "{err}"
    );
}

#[test]
fn a_frame_past_the_end_of_the_times_is_an_error() {
    let (_dir, seq, out) = sequence();
    std::fs::write(seq.join("times.txt"), "0.0\n").unwrap();
    let err = convert_fails(&seq, &out, &[]);
    assert!(err.contains("times.txt: frame 1"), "{err}");
}

#[test]
fn a_malformed_time_is_named_with_its_line() {
    let (_dir, seq, out) = sequence();
    std::fs::write(seq.join("times.txt"), "0.0\n0.1s\n").unwrap();
    let err = convert_fails(&seq, &out, &[]);
    assert!(
        err.contains("times.txt:2: time: field 1 is \"0.1s\", not a number"),
        "{err}"
    );
}

#[test]
fn a_malformed_tr_is_named_with_its_line() {
    let (_dir, seq, out) = sequence();
    let calib = std::fs::read_to_string(seq.join("calib.txt")).unwrap();
    let broken: String = calib
        .lines()
        .map(|l| {
            if l.starts_with("Tr:") {
                "Tr: 1 0 0 0 0 1".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(seq.join("calib.txt"), broken).unwrap();
    let err = convert_fails(&seq, &out, &[]);
    assert!(
        err.contains("calib.txt:5: Tr: expected 12 numbers, found 6"),
        "{err}"
    );
}

#[test]
fn an_empty_velodyne_folder_is_an_error() {
    let (_dir, seq, out) = sequence();
    for entry in std::fs::read_dir(seq.join("velodyne")).unwrap() {
        std::fs::remove_file(entry.unwrap().path()).unwrap();
    }
    let err = convert_fails(&seq, &out, &[]);
    assert!(
        err.contains("velodyne: no NNNNNN.bin scans in this folder"),
        "{err}"
    );
}

#[test]
fn a_missing_velodyne_folder_is_an_error() {
    let (_dir, seq, out) = sequence();
    std::fs::remove_dir_all(seq.join("velodyne")).unwrap();
    let err = convert_fails(&seq, &out, &[]);
    assert!(
        err.contains("velodyne: cannot list the scan folder"),
        "{err}"
    );
}

#[test]
fn a_missing_sequence_folder_is_an_error() {
    let (dir, _seq, out) = sequence();
    let err = convert_fails(&dir.path().join("nope"), &out, &[]);
    assert!(err.contains("nope: no such sequence folder"), "{err}");
}

#[test]
fn an_output_folder_that_does_not_exist_is_an_error() {
    let (dir, seq, _out) = sequence();
    let out = dir.path().join("missing/out.mcap");
    let err = run_err(&["convert", s(&seq), "-o", s(&out)]);
    assert!(
        err.contains("output folder") && err.contains("missing does not exist"),
        "{err}"
    );
}

#[test]
fn a_bad_start_time_is_an_error() {
    let (_dir, seq, out) = sequence();
    let err = convert_fails(&seq, &out, &["--start-time", "yesterday"]);
    assert!(
        err.contains("--start-time \"yesterday\" is not an RFC 3339 time"),
        "{err}"
    );
}

#[test]
fn a_missing_poses_file_given_with_poses_is_an_error() {
    let (dir, seq, out) = sequence();
    let err = convert_fails(&seq, &out, &["--poses", s(&dir.path().join("nope.txt"))]);
    assert!(err.contains("nope.txt"), "{err}");
}

#[test]
fn info_on_a_file_that_is_not_mcap_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("x.mcap");
    std::fs::write(&file, b"definitely not an mcap file").unwrap();
    let err = run_err(&["info", s(&file)]);
    assert!(
        err.contains("x.mcap: not an MCAP file (no MCAP magic at byte 0)"),
        "{err}"
    );
}

#[test]
fn a_huge_frame_number_without_times_needs_no_huge_table() {
    // Regression: the 10 Hz default once built a table up to the largest frame number.
    let (_dir, seq, out) = sequence();
    std::fs::remove_file(seq.join("times.txt")).unwrap();
    std::fs::remove_file(seq.join("poses.txt")).unwrap();
    std::fs::rename(
        seq.join("velodyne/000001.bin"),
        seq.join("velodyne/999999999.bin"),
    )
    .unwrap();
    let run = run(&["convert", s(&seq), "-o", s(&out), "--quiet"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let last = messages(&out).last().unwrap().1;
    assert_eq!(last, 99_999_999_900_000_000);
}
