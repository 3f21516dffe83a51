//! `process --poses`: scan matching poses logs that TF does not, against the generator's true
//! poses; what it writes, read back with `mcap-ros2-support` and Rerun's MCAP importer; and
//! how it copes with fast turns, motion distortion, a dropped scan, a corridor and an empty
//! cloud.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use scanmap::evaluate;
use scanmap::math::Isometry;
use scanmap::trajectory;
use serde_json::Value;

/// The generator's true LiDAR poses of `seq`, by frame.
fn truth(seq: &Path) -> Vec<Isometry> {
    let text = std::fs::read_to_string(seq.join("truth/world_from_lidar.txt")).unwrap();
    scanmap::kitti::parse_poses(&text, "truth".as_ref()).unwrap()
}

/// A synthetic drive of `scans` scans (64 beams, 1000 columns) with `synth_args`, converted
/// without its poses: a log of bare clouds.
fn bare_drive(dir: &Path, scans: usize, synth_args: &[&str]) -> (PathBuf, PathBuf) {
    let seq = dir.join("seq");
    let n = scans.to_string();
    let mut args = vec![
        "synth",
        s(&seq),
        "--scans",
        &n,
        "--azimuth-steps",
        "1000",
        "-q",
    ];
    args.extend(synth_args);
    run_ok(&args);
    std::fs::remove_file(seq.join("poses.txt")).unwrap();
    let log = dir.join("bare.mcap");
    run_ok(&["convert", s(&seq), "-o", s(&log), "-q"]);
    (seq, log)
}

/// `process` of `log` with `args` and `--json --trajectory-out`: the summary, stderr, and the
/// trajectory.
fn process(log: &Path, args: &[&str]) -> (Value, String, Vec<Isometry>) {
    let dir = log.parent().unwrap();
    let (out, tum) = (dir.join("out.mcap"), dir.join("out.tum"));
    let mut all = vec!["process", s(log), "-o", s(&out), "--json"];
    all.extend(["--trajectory-out", s(&tum)]);
    all.extend(args);
    let result = run(&all);
    let stderr = String::from_utf8_lossy(&result.stderr).into_owned();
    assert!(result.status.success(), "{stderr}");
    let summary = serde_json::from_slice(&result.stdout).unwrap();
    let poses = trajectory::read(&tum).unwrap().poses;
    for pose in &poses {
        assert!(
            pose.to_homogeneous().iter().all(|v| v.is_finite()),
            "{pose:?}"
        );
    }
    (summary, stderr, poses)
}

/// The mean relative translation error over segments of a fifth to four fifths of the path.
fn relative_error(truth: &[Isometry], estimate: &[Isometry]) -> f64 {
    relative_errors(truth, estimate).0
}

/// The mean relative translation (per metre) and rotation (radians per metre) errors over
/// segments of a fifth to four fifths of the path.
fn relative_errors(truth: &[Isometry], estimate: &[Isometry]) -> (f64, f64) {
    let path = *evaluate::path_lengths(truth).last().unwrap();
    let lengths: Vec<f64> = (1..=4).map(|i| path * i as f64 / 5.0).collect();
    evaluate::relative_error(truth, estimate, &lengths).unwrap()
}

#[test]
fn a_bare_log_is_mapped_with_poses_from_scan_matching_and_auto_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let (seq, log) = bare_drive(dir.path(), 40, &[]);
    let (summary, stderr, poses) = process(&log, &[]);
    assert!(
        stderr.contains("poses from scan matching: no TF connects frame \"velodyne\""),
        "{stderr}"
    );
    assert_eq!(summary["poses"], "odometry");
    // Loop closure's corrected frame, above odometry's own `odom`.
    assert_eq!(summary["world_frame"], "map");
    assert_eq!(summary["scans"], 40);
    assert_eq!(summary["odometry"]["predicted"], 0);
    let error = relative_error(&truth(&seq), &poses);
    assert!(error < 0.01, "relative error {:.3}%", error * 100.0);
}

#[test]
fn auto_takes_tf_where_it_connects_the_clouds() {
    let dir = tempfile::tempdir().unwrap();
    let (_, log) = converted(dir.path(), "tf", (5, 8, 200), &[]);
    let (summary, stderr, _) = process(&log, &[]);
    assert!(
        stderr.contains("poses from TF: it connects frame \"velodyne\""),
        "{stderr}"
    );
    assert_eq!(summary["poses"], "tf");
    assert!(summary["odometry"].is_null());
    let topics: Vec<String> = messages(&dir.path().join("out.mcap"))
        .into_iter()
        .map(|m| m.0)
        .collect();
    assert!(!topics.iter().any(|t| t == "/scanmap/odometry"));
}

#[test]
fn odometry_and_its_tf_decode_with_mcap_ros2_and_match_the_trajectory() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (_, log) = bare_drive(dir.path(), 12, &[]);
    let (_, _, poses) = process(&log, &[]);
    let out = dir.path().join("out.mcap");
    let lines = run_python(
        &python,
        "decode_to_json.py",
        &[s(&out), "/scanmap/odometry", "/tf"],
    );
    let decoded: Vec<Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let odometry: Vec<&Value> = decoded
        .iter()
        .filter(|m| m["topic"] == "/scanmap/odometry")
        .collect();
    let tf: Vec<&Value> = decoded.iter().filter(|m| m["topic"] == "/tf").collect();
    assert_eq!((odometry.len(), tf.len()), (12, 12));
    for (i, (o, t)) in odometry.iter().zip(&tf).enumerate() {
        assert_eq!(o["schema"], "nav_msgs/msg/Odometry");
        let m = &o["message"];
        assert_eq!(m["header"]["frame_id"], "odom");
        assert_eq!(m["child_frame_id"], "velodyne");
        let p = &m["pose"]["pose"]["position"];
        let want = poses[i].translation.vector;
        for (axis, w) in ["x", "y", "z"].iter().zip(want.iter()) {
            assert!(
                (p[axis].as_f64().unwrap() - w).abs() < 1e-9,
                "scan {i} {axis}"
            );
        }
        assert_eq!(m["pose"]["covariance"].as_array().unwrap().len(), 36);
        // map → odom, the correction (none on a drive that does not come back), then
        // odom → velodyne, the odometry.
        let transforms = t["message"]["transforms"].as_array().unwrap();
        assert_eq!(transforms.len(), 2);
        assert_eq!(transforms[0]["header"]["frame_id"], "map");
        assert_eq!(transforms[0]["child_frame_id"], "odom");
        assert_eq!(transforms[0]["transform"]["translation"]["x"], 0.0);
        assert_eq!(transforms[0]["transform"]["rotation"]["w"], 1.0);
        let transform = &transforms[1];
        assert_eq!(transform["header"]["frame_id"], "odom");
        assert_eq!(transform["child_frame_id"], "velodyne");
        let x = transform["transform"]["translation"]["x"].as_f64().unwrap();
        assert!((x - want.x).abs() < 1e-9);
        if i >= 2 {
            // The generator drives at 8.6 m/s along the LiDAR's x.
            let v = m["twist"]["twist"]["linear"]["x"].as_f64().unwrap();
            assert!((v - 8.6).abs() < 0.5, "scan {i}: {v} m/s");
            let c = m["pose"]["covariance"].as_array().unwrap();
            assert!(c[0].as_f64().unwrap() > 0.0, "scan {i}: {c:?}");
        }
    }
}

#[test]
fn with_tf_in_the_input_the_odometry_tf_goes_on_its_own_topic() {
    let dir = tempfile::tempdir().unwrap();
    let (_, log) = converted(dir.path(), "tf", (6, 16, 500), &[]);
    let input_tf = messages(&log).iter().filter(|m| m.0 == "/tf").count();
    let (summary, _, _) = process(&log, &["--poses", "odometry"]);
    assert_eq!(summary["poses"], "odometry");
    let output = messages(&dir.path().join("out.mcap"));
    let count = |topic: &str| output.iter().filter(|m| m.0 == topic).count();
    assert_eq!(count("/tf"), input_tf);
    assert_eq!(count("/scanmap/tf"), 6);
    assert_eq!(count("/scanmap/odometry"), 6);
}

#[test]
fn rerun_imports_the_odometry_tf_as_transforms() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (_, log) = bare_drive(dir.path(), 6, &[]);
    process(&log, &[]);
    let rrd = dir.path().join("out.rrd");
    let processed = dir.path().join("out.mcap");
    run_rerun(
        &python,
        &["mcap", "convert", s(&processed), "-o", s(&rrd)],
        "rerun mcap convert",
    );
    let rows = rrd_rows(&python, &rrd);
    let rows = &rows["rows"];
    // map → odom and odom → velodyne for each scan.
    for column in [
        "tf Transform3D:translation",
        "tf Transform3D:quaternion",
        "tf Transform3D:parent_frame",
        "tf Transform3D:child_frame",
    ] {
        assert_eq!(rows[column], 12, "{column}: {rows}");
    }
}

#[test]
fn fast_turns_of_thirty_degrees_a_scan_do_not_throw_it_off() {
    let dir = tempfile::tempdir().unwrap();
    let (seq, log) = bare_drive(dir.path(), 30, &["--turn-rate", "300"]);
    let (summary, _, poses) = process(&log, &[]);
    assert_eq!(summary["scans"], 30);
    let error = relative_error(&truth(&seq), &poses);
    assert!(error < 0.02, "relative error {:.3}%", error * 100.0);
}

#[test]
fn deskewing_takes_out_the_motion_during_each_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let (seq, log) = bare_drive(
        dir.path(),
        60,
        &["--motion-distortion", "--turn-rate", "60"],
    );
    let truth = truth(&seq);
    let (_, _, deskewed) = process(&log, &[]);
    let (_, _, skewed) = process(&log, &["--no-deskew"]);
    let (with, without) = (
        relative_errors(&truth, &deskewed),
        relative_errors(&truth, &skewed),
    );
    // Turning 6° a sweep, a scan left bent is off mostly in its heading.
    let message = format!("deskewed {with:?}, not {without:?} (per metre, radians per metre)");
    assert!(with.0 < 0.02 && with.0 < without.0, "{message}");
    assert!(with.1 < 0.3 * without.1, "{message}");
}

#[test]
fn a_dropped_scan_is_a_longer_step_not_a_jump() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    run_ok(&[
        "synth",
        s(&seq),
        "--scans",
        "40",
        "--azimuth-steps",
        "1000",
        "-q",
    ]);
    std::fs::remove_file(seq.join("poses.txt")).unwrap();
    std::fs::remove_file(seq.join("velodyne/000020.bin")).unwrap();
    let log = dir.path().join("dropped.mcap");
    run_ok(&["convert", s(&seq), "-o", s(&log), "-q"]);
    let (summary, _, poses) = process(&log, &[]);
    assert_eq!(summary["scans"], 39);
    let mut truth = truth(&seq);
    truth.remove(20);
    let step = poses[19].inverse() * poses[20];
    let true_step = truth[19].inverse() * truth[20];
    let off = (step.translation.vector - true_step.translation.vector).norm();
    assert!(off < 0.1, "the step over the gap is {off} m off");
    let error = relative_error(&truth, &poses);
    assert!(error < 0.01, "relative error {:.3}%", error * 100.0);
}

#[test]
fn a_corridor_and_an_empty_cloud_give_warnings_and_no_nan() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("corridor.mcap");
    run_python(
        &python,
        "write_corridor_log.py",
        &[s(&log), "--scans", "20", "--empty", "10"],
    );
    let (summary, stderr, poses) = process(&log, &[]);
    assert_eq!(summary["poses"], "odometry");
    assert_eq!((summary["scans"].as_u64(), poses.len()), (Some(19), 19));
    assert!(
        stderr.contains("1700000001.000000 s: 0 points left after the range filter"),
        "{stderr}"
    );
    assert!(
        stderr.contains("does not constrain the motion along (1.00, 0.00,"),
        "{stderr}"
    );
    assert!(summary["odometry"]["degenerate"].as_u64().unwrap() >= 15);
    // Nothing to see along the corridor: the scans keep the prediction there, and nothing
    // else moves.
    for pose in &poses {
        let t = pose.translation.vector;
        assert!(t.y.abs() < 0.05 && t.z.abs() < 0.05, "{t:?}");
    }
}

#[test]
fn tf_init_refines_tf_and_stays_in_its_world_frame() {
    let dir = tempfile::tempdir().unwrap();
    let (seq, log) = converted(dir.path(), "tf", (30, 64, 1000), &[]);
    let (summary, _, poses) = process(&log, &["--poses", "tf-init"]);
    assert_eq!(summary["poses"], "tf-init");
    assert_eq!(summary["world_frame"], "world");
    // In TF's world from the first scan on: the first pose is TF's, the truth's.
    let truth = truth(&seq);
    let off = (poses[0].translation.vector - truth[0].translation.vector).norm();
    assert!(off < 1e-6, "{off}");
    let error = relative_error(&truth, &poses);
    assert!(error < 0.005, "relative error {:.3}%", error * 100.0);
}

#[test]
fn on_real_kitti_scans_it_agrees_with_kiss_icp() {
    let Some(python) = python() else { return };
    let scans = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/kitti-raw-22");
    let velodyne = scans.join("sequences/00/velodyne");
    if !velodyne.is_dir() {
        return skip(format!("no {}", velodyne.display())).unwrap_or(());
    }
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("raw.mcap");
    run_ok(&[
        "convert",
        s(&scans.join("sequences/00")),
        "-o",
        s(&log),
        "-q",
    ]);
    let (summary, _, ours) = process(&log, &[]);
    assert_eq!(summary["scans"], 22);
    let kiss = python.with_file_name("kiss_icp_pipeline");
    let run = std::process::Command::new(&kiss)
        .arg(&velodyne)
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let theirs = trajectory::read(&dir.path().join("results/latest/velodyne_poses_kitti.txt"))
        .unwrap()
        .poses;
    assert_eq!(theirs.len(), 22);
    // 22 scans of a car driving about 17 m: the two estimates stay within 10 cm, and end half a
    // degree apart at most.
    for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        let off = (a.translation.vector - b.translation.vector).norm();
        assert!(off < 0.1, "scan {i}: {off} m apart");
    }
    let (a, b) = (ours[21], theirs[21]);
    assert!(a.translation.vector.norm() > 15.0);
    assert!(a.rotation.angle_to(&b.rotation) < 0.5f64.to_radians());
}

#[cfg(feature = "rerun")]
#[test]
fn view_shows_the_odometry_path_beside_tf_and_not_twice_without_it() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let rows = |log: &Path, name: &str| -> Value {
        let rrd = dir.path().join(format!("{name}.rrd"));
        run_ok(&["view", s(log), "--save", s(&rrd), "-q"]);
        rrd_rows(&python, &rrd)["rows"].clone()
    };
    // TF's path and scan matching's: 12 scans, stretches of 10 → two of each.
    let (_, log) = converted(dir.path(), "tf", (12, 32, 1000), &[]);
    process(&log, &["--poses", "odometry"]);
    let both = rows(&dir.path().join("out.mcap"), "both");
    for path in ["world/trajectory", "world/odometry_path"] {
        assert_eq!(
            both[format!("{path}/recent LineStrips3D:strips")],
            12,
            "{both}"
        );
        assert_eq!(
            both[format!("{path}/00001 LineStrips3D:strips")],
            1,
            "{both}"
        );
    }
    // A bare log: the odometry is the only path, shown once.
    let (_, bare) = bare_drive(&dir.path().join("bare"), 6, &[]);
    process(&bare, &[]);
    let one = rows(&bare.with_file_name("out.mcap"), "one");
    assert_eq!(
        one["world/trajectory/recent LineStrips3D:strips"], 6,
        "{one}"
    );
    assert!(
        one["world/odometry_path/recent LineStrips3D:strips"].is_null(),
        "{one}"
    );
}
