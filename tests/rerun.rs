//! Rerun recordings from `scanmap view` and `process --rerun`, read back with Rerun's own CLI
//! (`rerun rrd verify` and `rerun rrd print`, from `rerun-sdk`): which entities hold which
//! archetypes, and how many rows each has on the timeline.
#![cfg(feature = "rerun")]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::*;

/// Enough for every window, two map publications besides the last, and a voxel increment
/// left behind (at scan 20) besides the rest.
const SCANS: usize = 25;

/// A generated drive, converted and processed once for the tests here.
struct Drive {
    dir: PathBuf,
    converted: PathBuf,
    processed: PathBuf,
    /// The recording `process --rerun save:…` wrote while processing.
    during: PathBuf,
}

fn drive() -> &'static Drive {
    static DRIVE: OnceLock<Drive> = OnceLock::new();
    DRIVE.get_or_init(|| {
        let dir = fixture_dir("rerun-drive");
        let seq = dir.join("seq");
        synth(&seq, SCANS, 16, 500);
        let converted = dir.join("in.mcap");
        run_ok(&["convert", s(&seq), "-o", s(&converted), "-q"]);
        let processed = dir.join("out.mcap");
        let during = dir.join("during.rrd");
        let target = format!("save:{}", during.display());
        let rerun = ["--rerun", target.as_str()];
        let mut args = vec![
            "process",
            s(&converted),
            "-o",
            s(&processed),
            "-q",
            "--map-3d",
        ];
        args.extend(rerun);
        run_ok(&args);
        Drive {
            dir,
            converted,
            processed,
            during,
        }
    })
}

/// Rows per "entity Archetype:component" of a recording as Rerun reads it, after checking
/// its timelines and its blueprint (a 3D view, a 2D view and a text view in two containers).
fn rows(rrd: &Path) -> Option<BTreeMap<String, u64>> {
    let python = python()?;
    let json = rrd_rows(&python, rrd);
    let table = |key: &str| -> BTreeMap<String, u64> {
        json[key]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.as_u64().unwrap()))
            .collect()
    };
    let timelines: Vec<&str> = json["timelines"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap())
        .collect();
    assert!(
        timelines.contains(&"scan") && timelines.contains(&"time"),
        "{timelines:?}"
    );
    let blueprint = table("blueprint");
    let total = |suffix: &str| -> u64 {
        blueprint
            .iter()
            .filter(|(k, _)| k.ends_with(suffix))
            .map(|(_, n)| n)
            .sum()
    };
    assert_eq!(total("ViewBlueprint:class_identifier"), 3, "{blueprint:#?}");
    assert_eq!(
        total("ContainerBlueprint:container_kind"),
        2,
        "{blueprint:#?}"
    );
    Some(table("rows"))
}

fn count(rows: &BTreeMap<String, u64>, key: &str) -> u64 {
    rows.get(key).copied().unwrap_or(0)
}

/// What a processed drive of `SCANS` scans must show.
fn assert_processed_scene(rows: &BTreeMap<String, u64>) {
    let n = SCANS as u64;
    for (key, want) in [
        ("world/scan Points3D:positions", n),
        ("world/scan Points3D:colors", n),
        ("world/sensor Transform3D:translation", n),
        ("world/sensor Transform3D:quaternion", n),
        ("world/trajectory/recent LineStrips3D:strips", n),
        ("world/grid/scan GridMap:data", n),
        ("world/grid/window_5 GridMap:data", n - 4),
        ("world/grid/window_10 GridMap:data", n - 9),
        ("world/grid/window_15 GridMap:data", n - 14),
        // The map at scans 10 and 20 and after the last; the image of it with each.
        ("world/grid/map GridMap:data", 3),
        ("map Image:buffer", 3),
        // The 3D map's occupied voxels with each map (--map-3d).
        ("world/voxels Points3D:positions", 3),
        // Static: the frames, and KITTI's camera fixed below the sensor.
        ("calibration TextDocument:text", 1),
        ("world/sensor/camera_0 Transform3D:translation", 1),
    ] {
        assert_eq!(count(rows, key), want, "{key}; rows: {rows:#?}");
    }
    // The path: a stretch every ten scans (from the first pose) and one at the end.
    let stretches = rows
        .keys()
        .filter(|k| k.starts_with("world/trajectory/0") && k.ends_with("LineStrips3D:strips"))
        .count();
    assert_eq!(stretches, 4, "{rows:#?}");
    // The voxel map: its increments, each an entity of its own.
    let increments = rows
        .keys()
        .filter(|k| k.starts_with("world/map_points/") && k.ends_with("Points3D:positions"))
        .count();
    assert!(increments >= 2, "{rows:#?}");
}

#[test]
fn process_logs_the_scene_to_rerun_as_it_maps() {
    let d = drive();
    let Some(rows) = rows(&d.during) else { return };
    assert_processed_scene(&rows);
}

#[test]
fn view_of_a_processed_log_shows_what_process_logged() {
    let d = drive();
    let rrd = d.dir.join("view.rrd");
    let out = run_ok(&["view", s(&d.processed), "--save", s(&rrd)]);
    assert!(out.contains(&format!("logged {SCANS} scans")), "{out}");
    assert!(out.contains(&format!("rerun {}", rrd.display())), "{out}");
    let Some(view) = rows(&rrd) else { return };
    assert_processed_scene(&view);
    let during = rows(&d.during).unwrap();
    // One logging path: the same rows either way.
    assert_eq!(view, during);
}

#[test]
fn view_of_a_converted_log_shows_scans_poses_and_the_path_but_no_grids() {
    let d = drive();
    let rrd = d.dir.join("converted.rrd");
    let out = run_ok(&["view", s(&d.converted), "--save", s(&rrd)]);
    assert!(out.contains("no grids in a converted log"), "{out}");
    let Some(rows) = rows(&rrd) else { return };
    let n = SCANS as u64;
    assert_eq!(count(&rows, "world/scan Points3D:positions"), n);
    assert_eq!(count(&rows, "world/sensor Transform3D:translation"), n);
    assert!(
        !rows.keys().any(|k| k.starts_with("world/grid")),
        "{rows:#?}"
    );
}

#[test]
fn max_points_decimates_the_display_only() {
    let d = drive();
    let rrd = d.dir.join("decimated.rrd");
    let json = run_ok(&[
        "view",
        s(&d.processed),
        "--save",
        s(&rrd),
        "--max-points",
        "1000",
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_str(&json).unwrap();
    let points = summary["points"].as_u64().unwrap();
    assert!(
        points <= 1000 * SCANS as u64 && points > 900 * SCANS as u64,
        "{summary}"
    );
    let full = run_ok(&["view", s(&d.processed), "--save", s(&rrd), "--json"]);
    let full: serde_json::Value = serde_json::from_str(&full).unwrap();
    assert!(full["points"].as_u64().unwrap() > 5 * points, "{full}");
}

#[test]
fn the_3d_voxels_are_sized_to_the_voxel_and_can_be_left_out() {
    let d = drive();
    let Some(python) = python() else { return };
    let rrd = d.dir.join("voxels.rrd");
    run_ok(&["view", s(&d.processed), "--save", s(&rrd)]);
    assert_rrd_verifies(&python, &rrd);
    let voxels = run_python(&python, "rrd_voxels.py", &[s(&rrd), s(&rerun_cli(&python))]);
    let voxels: serde_json::Value = serde_json::from_str(&voxels).unwrap();
    // Each map's voxels (scans 10 and 20, and the last), as wide as a 0.2 m voxel.
    assert_eq!(voxels, serde_json::json!({"rows": 3, "radii": [0.1]}));
    let without = d.dir.join("no-voxels.rrd");
    run_ok(&[
        "view",
        s(&d.processed),
        "--save",
        s(&without),
        "--no-voxels",
    ]);
    let Some(rows) = rows(&without) else { return };
    assert!(
        !rows.keys().any(|k| k.starts_with("world/voxels")),
        "{rows:#?}"
    );
    assert_eq!(count(&rows, "world/scan Points3D:positions"), SCANS as u64);
}

#[test]
fn a_bad_log_or_target_is_an_error_and_leaves_no_recording() {
    let d = drive();
    let rrd = d.dir.join("never.rrd");
    let not_mcap = d.dir.join("not.mcap");
    std::fs::write(&not_mcap, b"hello").unwrap();
    let err = run_err(&["view", s(&not_mcap), "--save", s(&rrd)]);
    assert!(err.contains("not an MCAP file"), "{err}");
    let err = run_err(&[
        "process",
        s(&d.converted),
        "-o",
        s(&d.dir.join("x.mcap")),
        "--rerun",
        "upload:somewhere",
    ]);
    assert!(
        err.contains("--rerun") && err.contains("save:OUT.rrd"),
        "{err}"
    );
    assert!(!rrd.exists());
    let leftovers: Vec<_> = std::fs::read_dir(&d.dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".never.rrd"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}
