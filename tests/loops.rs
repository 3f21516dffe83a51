//! Loop closure against the generator's truth: laps of a block close and their revisits agree;
//! a street whose blocks repeat gets no closure and odometry's poses and maps, unchanged; real
//! KITTI scans without a revisit get none. What `process` writes for it is read back with
//! `mcap-ros2-support` and Rerun's importer, and `view` draws it.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::*;
use scanmap::evaluate;
use scanmap::loops::g2o;
use scanmap::math::Isometry;
use scanmap::ros2::{self, OccupancyGrid, PointCloud2};
use scanmap::trajectory;
use serde_json::Value;

/// A synthetic drive of 16 beams, converted without its poses.
struct Drive {
    seq: PathBuf,
    log: PathBuf,
}

fn bare(name: &str, synth_args: &[&str]) -> Drive {
    let dir = fixture_dir(name);
    let seq = dir.join("seq");
    let mut args = vec!["synth", s(&seq), "--beams", "16", "--azimuth-steps", "1000"];
    args.extend(synth_args);
    args.push("-q");
    run_ok(&args);
    std::fs::remove_file(seq.join("poses.txt")).unwrap();
    let log = dir.join("bare.mcap");
    run_ok(&["convert", s(&seq), "-o", s(&log), "-q"]);
    Drive { seq, log }
}

/// 1.4 laps of the block: the last 0.4 of a lap revisits the first.
fn laps() -> &'static Drive {
    static DRIVE: OnceLock<Drive> = OnceLock::new();
    DRIVE.get_or_init(|| bare("loops-laps", &["--route", "loop", "--laps", "1.4"]))
}

/// 260 m of a straight street whose 60 m blocks repeat exactly.
fn aliased() -> &'static Drive {
    static DRIVE: OnceLock<Drive> = OnceLock::new();
    DRIVE.get_or_init(|| bare("loops-aliased", &["--route", "aliased", "--scans", "300"]))
}

fn truth(seq: &Path) -> Vec<Isometry> {
    let text = std::fs::read_to_string(seq.join("truth/world_from_lidar.txt")).unwrap();
    scanmap::kitti::parse_poses(&text, "truth".as_ref()).unwrap()
}

/// What a run wrote.
struct Processed {
    summary: Value,
    poses: Vec<Isometry>,
    out: PathBuf,
    graph: PathBuf,
}

/// `process` of `log` into `dir/NAME.mcap` with `args`, its trajectory and pose graph.
fn process(log: &Path, name: &str, args: &[&str]) -> Processed {
    let dir = log.parent().unwrap();
    let out = dir.join(format!("{name}.mcap"));
    let tum = dir.join(format!("{name}.tum"));
    let graph = dir.join(format!("{name}.g2o"));
    let mut all = vec!["process", s(log), "-o", s(&out), "--json"];
    all.extend(["--trajectory-out", s(&tum)]);
    all.extend(args);
    let summary: Value = serde_json::from_str(&run_ok(&all)).unwrap();
    let poses = trajectory::read(&tum).unwrap().poses;
    Processed {
        summary,
        poses,
        out,
        graph,
    }
}

/// `drive` processed once for all tests: with loop closure (and its pose graph), or without.
fn processed(drive: &'static Drive, closing: bool) -> &'static Processed {
    static RUNS: [OnceLock<Processed>; 4] = [const { OnceLock::new() }; 4];
    let k = 2 * usize::from(std::ptr::eq(drive, aliased())) + usize::from(closing);
    RUNS[k].get_or_init(|| {
        if closing {
            let graph = drive.log.with_file_name("closed.g2o");
            process(&drive.log, "closed", &["--pose-graph-out", s(&graph)])
        } else {
            process(&drive.log, "odometry", &["--no-loop-closure"])
        }
    })
}

fn with_loops(drive: &'static Drive) -> &'static Processed {
    processed(drive, true)
}

fn without_loops(drive: &'static Drive) -> &'static Processed {
    processed(drive, false)
}

/// Each closure's two scans, and how far apart they truly are.
fn closures(summary: &Value, truth: &[Isometry]) -> Vec<(usize, usize, f64)> {
    summary["loop_closures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let (i, j) = (
                c["scans"][0].as_u64().unwrap(),
                c["scans"][1].as_u64().unwrap(),
            );
            let (a, b) = (&truth[i as usize], &truth[j as usize]);
            let apart = (a.translation.vector - b.translation.vector).norm();
            (i as usize, j as usize, apart)
        })
        .collect()
}

/// The error of each true revisit's relative pose (`truth/revisits.txt`), metres.
fn revisit_errors(seq: &Path, truth: &[Isometry], poses: &[Isometry]) -> Vec<f64> {
    let text = std::fs::read_to_string(seq.join("truth/revisits.txt")).unwrap();
    text.lines()
        .map(|line| {
            let w: Vec<usize> = line
                .split_whitespace()
                .take(2)
                .map(|v| v.parse().unwrap())
                .collect();
            let true_ij = truth[w[1]].inverse() * truth[w[0]];
            let estimated = poses[w[1]].inverse() * poses[w[0]];
            (true_ij.translation.vector - estimated.translation.vector).norm()
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn laps_of_a_block_close_the_loop_and_the_revisits_agree_with_the_truth() {
    let drive = laps();
    let truth = truth(&drive.seq);
    let (closed, odometry) = (with_loops(drive), without_loops(drive));
    assert_eq!(closed.poses.len(), truth.len());
    let found = closures(&closed.summary, &truth);
    assert!(!found.is_empty(), "{}", closed.summary);
    for (i, j, apart) in &found {
        assert!(*apart < 5.0, "scans {i} and {j} are {apart} m apart");
        assert!(j - i > 300, "scans {i} and {j} are not a lap apart");
    }
    // Each closure's measured relative pose (its edge in the pose graph) is the true one.
    let text = std::fs::read_to_string(&closed.graph).unwrap();
    let edges = g2o::read_edges(&text).unwrap();
    let revisits: Vec<_> = edges.iter().filter(|(i, j, _)| j - i > 1).collect();
    assert_eq!(revisits.len(), found.len());
    for (i, j, measured) in revisits {
        let true_ij = truth[*i].inverse() * truth[*j];
        let off = (true_ij.translation.vector - measured.translation.vector).norm();
        assert!(off < 0.06, "closure {i}–{j} is {off} m off the truth");
    }
    let s = &closed.summary;
    assert_eq!(s["world_frame"], "map");
    let (candidates, rejected) = (
        s["loop_candidates"].as_u64().unwrap(),
        s["loop_rejected"].as_u64().unwrap(),
    );
    assert_eq!(candidates, rejected + found.len() as u64, "{s}");
    for c in s["loop_closures"].as_array().unwrap() {
        assert!(c["correction_m"].as_f64().unwrap() < 2.0, "{c}");
    }
    let ate = evaluate::absolute_error(&truth, &closed.poses);
    let ate_odometry = evaluate::absolute_error(&truth, &odometry.poses);
    // Sixteen beams hold the height less well than 64 (tools/bench's drives): what is left
    // of the error after closing is mostly vertical.
    assert!(
        ate <= 0.6 * ate_odometry,
        "ATE {ate} m with loop closure, {ate_odometry} m without"
    );
    let revisits = revisit_errors(&drive.seq, &truth, &closed.poses);
    let before = revisit_errors(&drive.seq, &truth, &odometry.poses);
    assert!(revisits.len() > 100, "{}", revisits.len());
    let (after, before) = (median(revisits), median(before));
    assert!(
        after < 0.05 && after < 0.5 * before,
        "revisits off by {after} m, {before} m before"
    );
}

#[test]
fn the_pose_graph_reads_back_as_the_trajectory_written() {
    let closed = with_loops(laps());
    let text = std::fs::read_to_string(&closed.graph).unwrap();
    let vertices = g2o::read_vertices(&text).unwrap();
    assert_eq!(vertices.len(), closed.poses.len());
    for ((id, vertex), pose) in vertices.iter().zip(&closed.poses) {
        let off = (vertex.to_homogeneous() - pose.to_homogeneous()).amax();
        assert!(off < 1e-6, "vertex {id} is {off} off the trajectory");
    }
    let closures = closed.summary["loop_closures"].as_array().unwrap().len();
    let edges = text
        .lines()
        .filter(|l| l.starts_with("EDGE_SE3:QUAT"))
        .count();
    assert_eq!(edges, vertices.len() - 1 + closures);
    for line in text.lines().filter(|l| l.starts_with("EDGE_SE3:QUAT")) {
        assert_eq!(line.split_whitespace().count(), 3 + 7 + 21, "{line}");
    }
}

#[test]
fn closures_and_the_map_odom_sensor_tree_read_back_in_ros_2_and_rerun() {
    let Some(python) = python() else { return };
    let closed = with_loops(laps());
    let rrd = closed.out.with_extension("import.rrd");
    let rerun = rerun_cli(&python);
    let read: Value = serde_json::from_str(&run_python(
        &python,
        "check_loops.py",
        &[s(&closed.out), rerun.to_str().unwrap(), s(&rrd)],
    ))
    .unwrap();
    let scans = closed.poses.len() as u64;
    assert_eq!(read["tf"]["map -> odom"], scans, "{}", read["tf"]);
    assert_eq!(read["tf"]["odom -> velodyne"], scans, "{}", read["tf"]);
    assert_eq!(read["odometry"], serde_json::json!(["odom -> velodyne"]));
    assert_eq!(
        read["rerun_frames"],
        serde_json::json!(["map", "odom", "velodyne"])
    );
    let markers = read["markers"].as_array().unwrap();
    let accepted = closed.summary["loop_closures"].as_array().unwrap();
    assert_eq!(markers.len(), accepted.len());
    for (marker, closure) in markers.iter().zip(accepted) {
        assert_eq!(marker["frame"], "map");
        assert_eq!(marker["type"], 5, "a LINE_LIST");
        for (end, scan) in [0, 1].iter().zip(closure["scans"].as_array().unwrap()) {
            let at = closed.poses[scan.as_u64().unwrap() as usize]
                .translation
                .vector;
            let p = &marker["points"][*end];
            let off = (0..3)
                .map(|k| (p[k].as_f64().unwrap() - at[k]).abs())
                .fold(0.0, f64::max);
            assert!(off < 1e-6, "marker {marker} is {off} m off scan {scan}");
        }
    }
}

#[test]
fn view_draws_the_closures_beside_the_path() {
    let Some(python) = python() else { return };
    let closed = with_loops(laps());
    let rrd = closed.out.with_extension("view.rrd");
    run_ok(&["view", s(&closed.out), "--save", s(&rrd), "-q"]);
    let rows = rrd_rows(&python, &rrd);
    assert_eq!(
        rows["rows"]["world/loop_closures LineStrips3D:strips"], 1,
        "{rows}"
    );
}

#[test]
fn an_aliased_street_gets_no_closure_and_the_poses_and_maps_of_odometry_alone() {
    let drive = aliased();
    let (closed, odometry) = (with_loops(drive), without_loops(drive));
    assert_eq!(closed.summary["loop_closures"], serde_json::json!([]));
    assert_eq!(closed.poses, odometry.poses);
    let text = std::fs::read_to_string(&closed.graph).unwrap();
    assert!(!text.lines().any(|l| {
        let w: Vec<&str> = l.split_whitespace().collect();
        w.first() == Some(&"EDGE_SE3:QUAT")
            && w[2].parse::<usize>().unwrap() != w[1].parse::<usize>().unwrap() + 1
    }));
    // Every grid, registered cloud and map point alike; only the world frame's name differs.
    let added = |log: &Path| -> Vec<(String, Vec<u8>)> {
        messages(log)
            .into_iter()
            .filter(|m| {
                m.0.starts_with("/scanmap/grid/")
                    || m.0 == "/scanmap/map_points"
                    || m.0 == "/scanmap/points_world"
            })
            .map(|(topic, _, _, data)| {
                let content = if topic.starts_with("/scanmap/grid/") {
                    let grid: OccupancyGrid = ros2::cdr::decode(&data, "grid").unwrap();
                    assert_eq!(
                        grid.header.frame_id,
                        if log == closed.out { "map" } else { "odom" }
                    );
                    let mut bytes = serde_json::to_vec(&grid.info).unwrap();
                    bytes.extend(grid.data.iter().map(|&c| c as u8));
                    bytes
                } else {
                    let cloud: PointCloud2 = ros2::cdr::decode(&data, "cloud").unwrap();
                    cloud.data.to_vec()
                };
                (topic, content)
            })
            .collect()
    };
    let (a, b) = (added(&closed.out), added(&odometry.out));
    assert_eq!(a.len(), b.len());
    assert!(a == b, "the maps differ");
}

#[test]
fn real_kitti_scans_without_a_revisit_get_no_closure_and_the_same_trajectory() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/kitti-00-30");
    if !root.join("sequences/00/velodyne").is_dir() {
        skip::<()>(format!("no {}", root.display()));
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("kitti.mcap");
    run_ok(&[
        "convert",
        s(&root.join("sequences/00")),
        "-o",
        s(&log),
        "-q",
    ]);
    let closed = process(&log, "closed", &["--poses", "odometry"]);
    let odometry = process(
        &log,
        "odometry",
        &["--poses", "odometry", "--no-loop-closure"],
    );
    assert_eq!(closed.summary["loop_closures"], serde_json::json!([]));
    assert!(closed.summary["loop_keyframes"].as_u64().unwrap() >= 2);
    assert_eq!(closed.poses, odometry.poses);
}

#[test]
fn a_pose_graph_needs_scan_matching_and_a_folder_that_exists() {
    let drive = aliased();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.mcap");
    let missing = dir.path().join("no/such/graph.g2o");
    let err = run_err(&[
        "process",
        s(&drive.log),
        "-o",
        s(&out),
        "--pose-graph-out",
        s(&missing),
    ]);
    assert!(err.contains("no/such"), "{err}");
    assert!(!out.exists());
    let graph = dir.path().join("graph.g2o");
    let err = run_err(&[
        "process",
        s(&drive.log),
        "-o",
        s(&out),
        "--pose-graph-out",
        s(&graph),
        "--no-loop-closure",
    ]);
    assert!(
        err.contains("graph.g2o") && err.contains("loop closure"),
        "{err}"
    );
    assert!(!graph.exists() && !out.exists());
}

/// The start of the aliased street, in 64 beams as the bench has it: from no motion, the
/// second scan's fit fell 0.78 m short, and the street holds the drive's direction too loosely
/// for the scans after it to catch up. A trial run over the start gives the second scan the
/// motion the scans after it settle on.
#[test]
fn the_first_scans_of_an_aliased_street_are_where_the_truth_has_them() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    let synth = [
        "--beams",
        "64",
        "--azimuth-steps",
        "1000",
        "--route",
        "aliased",
    ];
    run_ok(&[&["synth", s(&seq), "--scans", "20", "-q"][..], &synth[..]].concat());
    std::fs::remove_file(seq.join("poses.txt")).unwrap();
    let log = dir.path().join("bare.mcap");
    run_ok(&["convert", s(&seq), "-o", s(&log), "-q"]);
    let truth = truth(&seq);
    for args in [&[][..], &["--no-loop-closure"][..]] {
        let poses = process(&log, "start", args).poses;
        for i in 0..10 {
            let want = truth[0].inverse() * truth[i];
            let got = poses[0].inverse() * poses[i];
            let off = (want.translation.vector - got.translation.vector).norm();
            assert!(off < 0.05, "{args:?}: scan {i}: {off:.3} m from the truth");
        }
    }
}
