//! `scanmap process` against the generator's ground truth: registration, the final map's
//! occupied, free and known cells, every output topic, and the error paths.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::*;
use scanmap::grid::{GridWindow, cell_of};
use scanmap::math::{Isometry, Point3, isometry_from_row_major_3x4};
use scanmap::ros2::{self, OccupancyGrid, Path as PathMsg, PointCloud2};
use scanmap::synth::Scene;

/// Every message of a log as (topic, log time, bytes).
fn messages(log: &Path) -> Vec<(String, u64, Vec<u8>)> {
    common::messages(log)
        .into_iter()
        .map(|(topic, log_time, _, data)| (topic, log_time, data))
        .collect()
}

fn on<'a>(msgs: &'a [(String, u64, Vec<u8>)], topic: &str) -> Vec<&'a (String, u64, Vec<u8>)> {
    msgs.iter().filter(|m| m.0 == topic).collect()
}

/// A generated 30-scan KITTI-size drive, converted and processed once for all tests here.
struct Drive {
    seq: PathBuf,
    converted: PathBuf,
    processed: PathBuf,
    pngs: PathBuf,
}

fn drive() -> &'static Drive {
    static DRIVE: OnceLock<Drive> = OnceLock::new();
    DRIVE.get_or_init(|| {
        let dir = fixture_dir("process-drive");
        let seq = dir.join("seq");
        synth(&seq, 30, 64, 2000);
        let converted = dir.join("in.mcap");
        run_ok(&["convert", s(&seq), "-o", s(&converted), "-q"]);
        let processed = dir.join("out.mcap");
        let pngs = dir.join("pngs");
        run_ok(&[
            "process",
            s(&converted),
            "-o",
            s(&processed),
            "--png-dir",
            s(&pngs),
            "-q",
        ]);
        Drive {
            seq,
            converted,
            processed,
            pngs,
        }
    })
}

fn truth_path(seq: &Path) -> Vec<[f64; 2]> {
    std::fs::read_to_string(seq.join("truth/world_from_lidar.txt"))
        .unwrap()
        .lines()
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
            let iso = isometry_from_row_major_3x4(&v.try_into().unwrap()).unwrap();
            [iso.translation.vector.x, iso.translation.vector.y]
        })
        .collect()
}

#[test]
fn every_input_message_is_copied_unchanged() {
    let d = drive();
    let input = messages(&d.converted);
    let output = messages(&d.processed);
    for m in &input {
        assert!(output.contains(m), "{} at {} missing or changed", m.0, m.1);
    }
    let copied = output
        .iter()
        .filter(|m| !m.0.starts_with("/scanmap/"))
        .count();
    assert_eq!(copied, input.len());
}

#[test]
fn registered_points_lie_within_a_millimetre_of_the_truth() {
    let d = drive();
    let output = messages(&d.processed);
    let clouds = on(&output, "/scanmap/points_world");
    assert_eq!(clouds.len(), 30);
    for (frame, m) in clouds.iter().enumerate() {
        let cloud: PointCloud2 = ros2::cdr::decode(&m.2, "cloud").unwrap();
        assert_eq!(cloud.header.frame_id, "world");
        let truth = std::fs::read(d.seq.join(format!("truth/{frame:06}.bin"))).unwrap();
        assert_eq!(
            cloud.data.len(),
            truth.len(),
            "same count and order as the scan"
        );
        let worst = scanmap::kitti::scan_points(cloud.data)
            .zip(scanmap::kitti::scan_points(&truth))
            .map(|(p, t)| {
                ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt()
            })
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-3, "frame {frame}: {worst} m");
    }
}

/// The final map's quality within 30 m of the path, at 0.2 m.
#[test]
fn the_final_map_matches_the_scene() {
    let d = drive();
    assert_map_matches_the_scene(&d.processed, &d.seq, &Isometry::identity());
}

/// The same from poses that scan matching estimated, TF left aside: the map is then in `odom`,
/// the first scan's sensor frame, which the truth places at its first pose.
#[test]
fn the_final_map_from_odometry_poses_matches_the_scene_as_well() {
    let d = drive();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("odometry.mcap");
    run_ok(&[
        "process",
        s(&d.converted),
        "-o",
        s(&out),
        "-q",
        "--poses",
        "odometry",
    ]);
    let text = std::fs::read_to_string(d.seq.join("truth/world_from_lidar.txt")).unwrap();
    let first = scanmap::kitti::parse_poses(&text, "truth".as_ref()).unwrap()[0];
    assert_map_matches_the_scene(&out, &d.seq, &first);
}

/// Occupied cells lie on objects and objects get occupied cells (precision and recall ≥ 95%),
/// free cells lie outside objects (≥ 99%), and cells with returns are known (≥ 95%), within
/// 30 m of the true path. `world_from_map` places the map's frame in the scene.
fn assert_map_matches_the_scene(processed: &Path, seq: &Path, world_from_map: &Isometry) {
    let map_from_world = world_from_map.inverse();
    let output = messages(processed);
    let maps = on(&output, "/scanmap/grid/map");
    let map: OccupancyGrid = ros2::cdr::decode(&maps.last().unwrap().2, "map").unwrap();
    let res = map.info.resolution as f64;
    assert!((res - 0.2).abs() < 1e-6);
    let window = GridWindow {
        resolution: res,
        origin: cell_of(
            map.info.origin.position.x + 1e-6,
            map.info.origin.position.y + 1e-6,
            res,
        ),
        width: map.info.width as usize,
        height: map.info.height as usize,
    };
    let scene: Scene =
        serde_json::from_slice(&std::fs::read(seq.join("truth/scene.json")).unwrap()).unwrap();
    let path = truth_path(seq);
    // A cell's centre, in the scene's frame.
    let centre = |c: (i64, i64)| {
        let p =
            world_from_map * Point3::new((c.0 as f64 + 0.5) * res, (c.1 as f64 + 0.5) * res, 0.0);
        (p.x, p.y)
    };
    let near_path = |(x, y): (f64, f64)| path.iter().any(|p| (p[0] - x).hypot(p[1] - y) <= 30.0);
    let inside = |(x, y): (f64, f64)| scene.objects.iter().any(|o| o.footprint_contains(x, y));
    let near_object =
        |c: (i64, i64)| (-1..=1).any(|di| (-1..=1).any(|dj| inside(centre((c.0 + di, c.1 + dj)))));
    let value = |c: (i64, i64)| window.index(c).map_or(-1, |k| map.data[k]);
    let occupied_near =
        |c: (i64, i64)| (-1..=1).any(|di| (-1..=1).any(|dj| value((c.0 + di, c.1 + dj)) > 50));

    // Cells that hold returns, and those whose returns hit an object in the obstacle band.
    let mut with_returns = std::collections::HashSet::new();
    let mut object_cells = std::collections::HashSet::new();
    for frame in 0..30 {
        let truth = std::fs::read(seq.join(format!("truth/{frame:06}.bin"))).unwrap();
        for p in truth.chunks_exact(16) {
            let f = |i: usize| f32::from_le_bytes(p[i..i + 4].try_into().unwrap()) as f64;
            let label = u32::from_le_bytes(p[12..16].try_into().unwrap());
            let in_map = map_from_world * Point3::new(f(0), f(4), 0.0);
            let c = cell_of(in_map.x, in_map.y, res);
            if !near_path(centre(c)) {
                continue;
            }
            with_returns.insert(c);
            if label != 0 && (0.3..=2.0).contains(&f(8)) {
                object_cells.insert(c);
            }
        }
    }

    let (mut occupied, mut occupied_ok, mut free, mut free_ok) = (0usize, 0usize, 0usize, 0usize);
    for k in 0..window.len() {
        let c = window.cell(k);
        if !near_path(centre(c)) {
            continue;
        }
        match map.data[k] {
            v if v > 50 => {
                occupied += 1;
                occupied_ok += near_object(c) as usize;
            }
            v if (0..50).contains(&v) => {
                free += 1;
                free_ok += !inside(centre(c)) as usize;
            }
            _ => {}
        }
    }
    let recalled = object_cells.iter().filter(|&&c| occupied_near(c)).count();
    if std::env::var_os("SCANMAP_DIAG").is_some() {
        let kind_of = |(x, y): (f64, f64)| {
            scene
                .objects
                .iter()
                .find(|o| o.footprint_contains(x, y))
                .map(|o| format!("{:?}", o.kind))
        };
        let mut missed = std::collections::BTreeMap::new();
        for &c in &object_cells {
            if !occupied_near(c) {
                *missed
                    .entry(kind_of(centre(c)).unwrap_or("outside".into()))
                    .or_insert(0) += 1;
            }
        }
        let mut carved = std::collections::BTreeMap::new();
        for k in 0..window.len() {
            let c = window.cell(k);
            if near_path(centre(c))
                && (0..50).contains(&map.data[k])
                && let Some(kind) = kind_of(centre(c))
            {
                *carved.entry(kind).or_insert(0) += 1;
            }
        }
        eprintln!(
            "missed object cells by kind: {missed:?}; free cells inside objects by kind: {carved:?}"
        );
    }
    let known = with_returns.iter().filter(|&&c| value(c) >= 0).count();
    let precision = occupied_ok as f64 / occupied as f64;
    let recall = recalled as f64 / object_cells.len() as f64;
    let free_precision = free_ok as f64 / free as f64;
    let known_share = known as f64 / with_returns.len() as f64;
    eprintln!(
        "occupied precision {precision:.4} ({occupied} cells), recall {recall:.4} ({} object cells), \
         free outside objects {free_precision:.4} ({free} cells), cells with returns known {known_share:.4} ({} cells)",
        object_cells.len(),
        with_returns.len()
    );
    assert!(precision >= 0.95, "occupied precision {precision}");
    assert!(recall >= 0.95, "occupied recall {recall}");
    assert!(
        free_precision >= 0.99,
        "free cells outside objects {free_precision}"
    );
    assert!(
        known_share >= 0.95,
        "cells with returns known {known_share}"
    );
}

#[test]
fn every_output_topic_is_there_at_its_cadence() {
    let d = drive();
    let output = messages(&d.processed);
    let count = |t: &str| on(&output, t).len();
    assert_eq!(count("/scanmap/grid/scan"), 30);
    assert_eq!(count("/scanmap/grid/window_5"), 26, "from the 5th scan on");
    assert_eq!(count("/scanmap/grid/window_10"), 21);
    assert_eq!(count("/scanmap/grid/window_15"), 16);
    assert_eq!(
        count("/scanmap/grid/map"),
        3,
        "every 10 scans, the last included"
    );
    assert_eq!(count("/scanmap/trajectory"), 3);
    // The voxel cloud comes in increments: what was left behind at each map publication,
    // and the rest after the last scan.
    let increments = on(&output, "/scanmap/map_points");
    assert!(increments.len() >= 2, "{} increments", increments.len());
    let last_scan_time = on(&output, "/scanmap/grid/scan").last().unwrap().1;
    assert_eq!(increments.last().unwrap().1, last_scan_time);
    let voxels: usize = increments
        .iter()
        .map(|m| {
            ros2::cdr::decode::<PointCloud2>(&m.2, "voxels")
                .unwrap()
                .width as usize
        })
        .sum();
    let points: usize = on(&output, "/scanmap/points_world")
        .iter()
        .map(|m| {
            ros2::cdr::decode::<PointCloud2>(&m.2, "cloud")
                .unwrap()
                .width as usize
        })
        .sum();
    assert!(
        voxels > 10_000 && voxels < points / 5,
        "{voxels} voxels of {points} points"
    );

    let scan: OccupancyGrid =
        ros2::cdr::decode(&on(&output, "/scanmap/grid/scan")[7].2, "grid").unwrap();
    assert_eq!((scan.info.width, scan.info.height), (400, 400));
    assert_eq!(scan.info.origin.orientation.w, 1.0, "world-aligned");
    assert!(scan.data.iter().all(|&v| v == -1 || (0..=100).contains(&v)));
    // Centred on the sensor, snapped to the lattice.
    let sensor = truth_path(&d.seq)[7];
    let cx = scan.info.origin.position.x + 200.0 * 0.2;
    let cy = scan.info.origin.position.y + 200.0 * 0.2;
    assert!((cx - sensor[0]).abs() <= 0.2 && (cy - sensor[1]).abs() <= 0.2);
    let nearest = (scan.info.origin.position.x / 0.2).round() * 0.2;
    assert!((scan.info.origin.position.x - nearest).abs() < 1e-6);

    let path: PathMsg =
        ros2::cdr::decode(&on(&output, "/scanmap/trajectory")[2].2, "path").unwrap();
    assert_eq!(path.poses.len(), 30);
    assert!((path.poses[29].pose.position.x - sensor_x(&d.seq, 29)).abs() < 1e-6);
    let stamps: Vec<u64> = on(&output, "/scanmap/grid/scan")
        .iter()
        .map(|m| m.1)
        .collect();
    let clouds: Vec<u64> = on(&output, "/kitti/velodyne_points")
        .iter()
        .map(|m| m.1)
        .collect();
    assert_eq!(stamps, clouds, "each scan's messages carry its time");
}

fn sensor_x(seq: &Path, frame: usize) -> f64 {
    truth_path(seq)[frame][0]
}

#[test]
fn the_picture_folder_holds_a_png_per_grid_and_the_map_for_map_server() {
    let d = drive();
    let count = |prefix: &str| {
        std::fs::read_dir(&d.pngs)
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .starts_with(prefix)
            })
            .count()
    };
    assert_eq!(count("grid_scan_"), 30);
    assert_eq!(count("grid_window_5_"), 26);
    assert_eq!(count("grid_map_"), 3);
    for name in [
        "map.png",
        "map.pgm",
        "map.yaml",
        "map_points_top.png",
        "grid_scan_000000.png",
    ] {
        assert!(d.pngs.join(name).is_file(), "{name}");
    }
    let img = image::open(d.pngs.join("grid_scan_000000.png"))
        .unwrap()
        .to_luma8();
    assert_eq!(img.dimensions(), (400, 400));
    let colours: std::collections::BTreeSet<u8> = img.pixels().map(|p| p.0[0]).collect();
    assert_eq!(
        colours,
        [0u8, 205, 255].into_iter().collect(),
        "occupied, unknown, free"
    );
    let yaml = std::fs::read_to_string(d.pngs.join("map.yaml")).unwrap();
    assert!(
        yaml.contains("image: map.pgm") && yaml.contains("resolution: 0.2"),
        "{yaml}"
    );
    let pgm = std::fs::read(d.pngs.join("map.pgm")).unwrap();
    assert!(pgm.starts_with(b"P5\n"));
}

#[test]
fn the_height_count_method_gives_binary_grids() {
    let d = drive();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("hc.mcap");
    run_ok(&[
        "process",
        s(&d.converted),
        "-o",
        s(&out),
        "--method",
        "height-count",
        "--windows",
        "5",
        "-q",
    ]);
    let output = messages(&out);
    for topic in [
        "/scanmap/grid/scan",
        "/scanmap/grid/window_5",
        "/scanmap/grid/map",
    ] {
        let grids = on(&output, topic);
        assert!(!grids.is_empty(), "{topic}");
        let grid: OccupancyGrid = ros2::cdr::decode(&grids.last().unwrap().2, "grid").unwrap();
        assert!(
            grid.data.iter().all(|&v| v == 0 || v == 100),
            "{topic} is binary"
        );
        assert!(grid.data.contains(&100), "{topic} has occupied cells");
    }
    assert!(
        on(&output, "/scanmap/grid/window_10").is_empty(),
        "only the windows asked for"
    );
}

// ---- Other layouts and bad input ----

#[test]
fn a_log_without_point_clouds_names_the_topics_it_has() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 2, 4, 50);
    let log = dir.path().join("in.mcap");
    run_ok(&["convert", s(&seq), "-o", s(&log), "-q"]);
    let err = run_err(&[
        "process",
        s(&log),
        "-o",
        s(&dir.path().join("o.mcap")),
        "--cloud-topic",
        "/nope",
    ]);
    assert!(
        err.contains("no sensor_msgs/msg/PointCloud2 topic \"/nope\""),
        "{err}"
    );
    assert!(err.contains("/kitti/velodyne_points"), "{err}");
    assert!(!dir.path().join("o.mcap").exists());
}

#[test]
fn clouds_without_a_pose_are_skipped_with_a_warning_and_all_failing_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 3, 4, 50);
    std::fs::remove_file(seq.join("poses.txt")).unwrap();
    let log = dir.path().join("in.mcap");
    run(&["convert", s(&seq), "-o", s(&log), "-q"]);
    let out = dir.path().join("o.mcap");
    let err = run_err(&["process", s(&log), "-o", s(&out), "--poses", "tf"]);
    assert!(err.contains("no pose for frame \"velodyne\""), "{err}");
    assert!(
        err.contains("every cloud on /kitti/velodyne_points failed"),
        "{err}"
    );
    assert!(err.contains("--poses odometry"), "the way out: {err}");
    assert!(!out.exists());
}

#[test]
fn reprocessing_a_processed_log_replaces_its_scanmap_topics() {
    let d = drive();
    let dir = tempfile::tempdir().unwrap();
    let again = dir.path().join("again.mcap");
    let run = run(&[
        "process",
        s(&d.processed),
        "-o",
        s(&again),
        "-q",
        "--windows",
        "5",
    ]);
    assert!(run.status.success());
    assert!(
        String::from_utf8_lossy(&run.stderr).contains("from an earlier scanmap run are not copied")
    );
    let output = messages(&again);
    assert_eq!(on(&output, "/scanmap/grid/scan").len(), 30, "not doubled");
    assert!(on(&output, "/scanmap/grid/window_10").is_empty());
}

#[test]
fn the_real_kitti_excerpt_maps_where_the_height_count_sees_obstacles() {
    let Some(kitti) = kitti_sample() else { return };
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("k.mcap");
    run_ok(&[
        "convert",
        s(&kitti.join("sequences/00")),
        "-o",
        s(&log),
        "-q",
    ]);
    let final_map = |method: &str| {
        let out = dir.path().join(format!("{method}.mcap"));
        let summary: serde_json::Value = serde_json::from_str(&run_ok(&[
            "process",
            s(&log),
            "-o",
            s(&out),
            "--json",
            "--method",
            method,
        ]))
        .unwrap();
        assert_eq!(summary["scans"], 6);
        let output = messages(&out);
        let map: OccupancyGrid =
            ros2::cdr::decode(&on(&output, "/scanmap/grid/map").last().unwrap().2, "map").unwrap();
        let res = map.info.resolution as f64;
        let origin = cell_of(
            map.info.origin.position.x + 1e-6,
            map.info.origin.position.y + 1e-6,
            res,
        );
        let window = GridWindow {
            resolution: res,
            origin,
            width: map.info.width as usize,
            height: map.info.height as usize,
        };
        (window, map.data)
    };
    let (rw, raycast) = final_map("raycast");
    let (hw, height) = final_map("height-count");
    let occupied_in_height = |c: (i64, i64)| {
        (-1..=1).any(|di| {
            (-1..=1).any(|dj| {
                hw.index((c.0 + di, c.1 + dj))
                    .is_some_and(|k| height[k] == 100)
            })
        })
    };
    let occupied: Vec<_> = (0..rw.len())
        .filter(|&k| raycast[k] > 50)
        .map(|k| rw.cell(k))
        .collect();
    let agree =
        occupied.iter().filter(|&&c| occupied_in_height(c)).count() as f64 / occupied.len() as f64;
    let free = raycast.iter().filter(|&&v| (0..50).contains(&v)).count();
    let known = raycast.iter().filter(|&&v| v >= 0).count() as f64 / raycast.len() as f64;
    eprintln!(
        "KITTI: {} occupied, {free} free, {known:.3} known; {agree:.3} of occupied cells agree with the height count",
        occupied.len()
    );
    assert!(occupied.len() > 1000, "{} occupied cells", occupied.len());
    assert!(free > 5 * occupied.len(), "{free} free cells");
    assert!(agree > 0.8, "{agree}");
}

#[test]
fn processing_is_deterministic_and_the_level_changes_only_the_compression() {
    // Scans are registered and observed in parallel; the output must not depend on timing.
    let d = drive();
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| dir.path().join(name);
    let (a, b, level3) = (out("a.mcap"), out("b.mcap"), out("level3.mcap"));
    for path in [&a, &b] {
        run_ok(&["process", s(&d.converted), "-o", s(path), "-q"]);
    }
    run_ok(&[
        "process",
        s(&d.converted),
        "-o",
        s(&level3),
        "-q",
        "--compression-level",
        "3",
    ]);
    let bytes = |p: &Path| std::fs::read(p).unwrap();
    assert!(bytes(&a) == bytes(&b), "two runs wrote different files");
    let msgs = messages(&a);
    assert!(msgs == messages(&level3), "the level changed messages");
    assert!(msgs == messages(&d.processed), "--png-dir changed messages");
    assert!(
        bytes(&level3).len() < bytes(&a).len(),
        "zstd 3 is smaller than the default level 1"
    );
}
