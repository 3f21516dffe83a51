//! `process --map-3d`: the 3D occupancy map against the generator's geometry and against
//! OctoMap's own tree of the same returns (pyoctomap), its `.bt` file, its
//! `octomap_msgs/Octomap` messages decoded by mcap-ros2-support and mcap-ros1-support, the
//! 2D map as its slice, and the errors of bad flags.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::*;

/// Scans of the drive the map is scored on.
const SCANS: usize = 4;

/// A short synthetic drive, converted with its true poses, processed with the 3D map.
struct Drive {
    seq: PathBuf,
    processed: PathBuf,
    bt: PathBuf,
    summary: serde_json::Value,
}

fn drive() -> &'static Drive {
    static DRIVE: OnceLock<Drive> = OnceLock::new();
    DRIVE.get_or_init(|| {
        let dir = fixture_dir("map3d-drive");
        let (seq, log) = converted(&dir, "in", (SCANS, 32, 1000), &[]);
        let processed = dir.join("out.mcap");
        let bt = dir.join("map.bt");
        let out = run_ok(&[
            "process",
            s(&log),
            "-o",
            s(&processed),
            "--poses",
            "tf",
            "--octomap-out",
            s(&bt),
            "--map-every",
            "2",
            "--json",
        ]);
        Drive {
            seq,
            processed,
            bt,
            summary: serde_json::from_str(&out).unwrap(),
        }
    })
}

/// The tree's stream: a `.bt` file after its `data` line.
fn stream_of(bt: &Path) -> Vec<u8> {
    let bytes = std::fs::read(bt).unwrap();
    let at = bytes.windows(5).position(|w| w == b"data\n").unwrap() + 5;
    bytes[at..].to_vec()
}

#[test]
fn the_3d_map_matches_the_scene_at_least_as_well_as_octomaps_own_tree() {
    let Some(python) = python() else { return };
    let d = drive();
    let scans = SCANS.to_string();
    let out = run_python(
        &python,
        "map3d_quality.py",
        &[s(&d.seq), s(&d.bt), "--scans", &scans, "--octomap"],
    );
    let q: serde_json::Value = serde_json::from_str(&out).unwrap();
    let (ours, theirs) = (&q["ours"], &q["octomap"]);
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
    assert!(f(ours, "occupied") > 10_000.0, "{q}");
    assert!(f(ours, "precision") >= 0.95, "{q}");
    assert!(f(ours, "precision") >= f(theirs, "precision"), "{q}");
    assert!(f(ours, "recall") >= 0.95, "{q}");
    assert!(f(ours, "recall") >= f(theirs, "recall"), "{q}");
    assert!(f(ours, "free_inside") <= 0.01, "{q}");
    // The same sensor model over the same rays: the two trees agree voxel for voxel, but for
    // rays that graze a voxel's corner.
    assert!(f(&q, "agreement") >= 0.99, "{q}");
    let summary = &d.summary["map3d"];
    assert_eq!(
        summary["occupied"].as_f64().unwrap(),
        f(ours, "occupied"),
        "{summary}"
    );
    assert_eq!(
        summary["free"].as_f64().unwrap(),
        f(ours, "free"),
        "{summary}"
    );
}

#[test]
fn the_octomap_topic_decodes_with_mcap_ros2_support_and_ends_with_the_bt_files_tree() {
    let Some(python) = python() else { return };
    let d = drive();
    let out = run_python(&python, "octomap_messages.py", &[s(&d.processed), "ros2"]);
    let messages: Vec<serde_json::Value> = serde_json::from_str(&out).unwrap();
    // At the map's cadence (scans 2 and 4), the last after the last scan.
    assert_eq!(messages.len(), 2, "{messages:?}");
    for m in &messages {
        assert_eq!(m["schema"], "octomap_msgs/msg/Octomap");
        assert_eq!(m["frame"], "world");
        assert_eq!(m["binary"], true);
        assert_eq!(m["id"], "OcTree");
        assert_eq!(m["resolution"], 0.2);
    }
    // Two different trees, in time order (a later tree can be smaller: more of it prunes).
    assert!(messages[0]["log_time"].as_u64() < messages[1]["log_time"].as_u64());
    assert_ne!(messages[0]["crc"], messages[1]["crc"]);
    let stream = stream_of(&d.bt);
    let last = &messages[1];
    assert_eq!(last["bytes"].as_u64().unwrap(), stream.len() as u64);
    assert_eq!(
        last["crc"].as_u64().unwrap(),
        crc32fast::hash(&stream) as u64
    );
    // The file is the tree pyoctomap reads back.
    let tree = scanmap::octomap::read_bt(&d.bt).unwrap();
    let read: serde_json::Value = serde_json::from_str(&run_python(
        &python,
        "octomap_trees.py",
        &["read", s(&d.bt)],
    ))
    .unwrap();
    assert_eq!(read["nodes"].as_u64().unwrap() as usize, tree.node_count());
}

#[test]
fn a_ros1_log_gets_a_ros1_octomap_that_mcap_ros1_support_decodes() {
    let Some(python) = python() else { return };
    let log = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/ouster-ros1-mcap/os1-64-ros1.mcap");
    if !log.is_file() {
        skip::<()>(format!("no {}", log.display()));
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (out, bt) = (dir.path().join("out.mcap"), dir.path().join("map.bt"));
    run_ok(&[
        "process",
        s(&log),
        "-o",
        s(&out),
        "-q",
        "--octomap-out",
        s(&bt),
    ]);
    let decoded = run_python(&python, "octomap_messages.py", &[s(&out), "ros1"]);
    let messages: Vec<serde_json::Value> = serde_json::from_str(&decoded).unwrap();
    let last = messages.last().expect("an octomap message");
    assert_eq!(last["schema"], "octomap_msgs/Octomap");
    assert_eq!(last["frame"], "os1_sensor");
    let stream = stream_of(&bt);
    assert!(stream.len() > 1000);
    assert_eq!(
        last["crc"].as_u64().unwrap(),
        crc32fast::hash(&stream) as u64
    );
}

#[test]
fn bad_3d_flags_are_errors_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let (_, log) = converted(dir.path(), "in", (2, 8, 200), &[]);
    let out = dir.path().join("out.mcap");
    let process = |extra: &[&str]| {
        let mut args = vec!["process", s(&log), "-o", s(&out)];
        args.extend_from_slice(extra);
        run_err(&args)
    };
    let missing = dir.path().join("no/such/map.bt");
    let err = process(&["--octomap-out", s(&missing)]);
    assert!(
        err.contains(s(&missing)) && err.contains("does not exist"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
    for bad in ["0", "-0.2", "1e9", "NaN", "0.001"] {
        let flag = format!("--voxel-3d={bad}");
        let err = process(&[&flag]);
        assert!(
            err.contains("--voxel-3d must be between 0.01 and 10 metres"),
            "{bad}: {err}"
        );
    }
    // A map that cannot take the place of what is there: the same, and no half-written file.
    let taken = dir.path().join("taken.bt");
    std::fs::create_dir(&taken).unwrap();
    let err = process(&["--octomap-out", s(&taken)]);
    assert!(
        err.contains(s(&taken)) && err.contains("is a folder"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
    assert!(std::fs::read_dir(dir.path()).unwrap().all(|e| {
        let name = e.unwrap().file_name();
        !name.to_string_lossy().ends_with(".partial")
    }));
}

#[test]
fn the_2d_map_is_the_3d_maps_slice_in_its_height_band() {
    let Some(python) = python() else { return };
    let d = drive();
    let out = run_python(&python, "map_slice.py", &[s(&d.processed), s(&d.bt)]);
    let q: serde_json::Value = serde_json::from_str(&out).unwrap();
    let f = |k: &str| q[k].as_f64().unwrap();
    assert!(f("map_2d") > 500.0, "{q}");
    // The same poses and the same band (0.3–2 m above the ground): each map's occupied cells
    // are where the other has one, within a cell, but for voxels a shallow ray cleared.
    assert!(f("map_2d_in_slice") >= 0.93, "{q}");
    assert!(f("slice_in_map_2d") >= 0.93, "{q}");
}
