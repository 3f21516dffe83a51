//! What each fuzz target does with an input: shared by the targets here and by the main
//! crate's `tests/fuzz_regressions.rs`, which replays the corpus and past crashes on stable.
#![allow(dead_code)]

use std::path::Path;

use scanmap::pointcloud::Layout;
use scanmap::ros2::{self, OccupancyGrid, PointCloud2, PoseStamped, TFMessage};

/// A `.bin` scan's bytes: size check and point decoding.
pub fn bin_reader(data: &[u8]) {
    let path = Path::new("fuzz.bin");
    if scanmap::kitti::parse::check_scan(data, path).is_ok() {
        let n = scanmap::kitti::parse::scan_points(data).count();
        assert_eq!(n, data.len() / 16);
    }
}

/// Text as poses.txt, times.txt and calib.txt.
pub fn text_parsers(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.txt");
    let _ = scanmap::kitti::parse::parse_poses(text, path);
    let _ = scanmap::kitti::parse::parse_times(text, path);
    let _ = scanmap::kitti::parse::parse_calib(text, path);
}

/// The CDR decoders of the five message types.
pub fn cdr_decode(data: &[u8]) {
    let _ = ros2::cdr::decode::<PointCloud2>(data, "PointCloud2");
    let _ = ros2::cdr::decode::<TFMessage>(data, "TFMessage");
    let _ = ros2::cdr::decode::<PoseStamped>(data, "PoseStamped");
    let _ = ros2::cdr::decode::<OccupancyGrid>(data, "OccupancyGrid");
    let _ = ros2::cdr::decode::<ros2::Path>(data, "Path");
}

/// A PointCloud2's field layout, then its points.
pub fn pointcloud_layout(data: &[u8]) {
    let Ok(cloud) = ros2::cdr::decode::<PointCloud2>(data, "PointCloud2") else {
        return;
    };
    if let Ok(layout) = Layout::of(&cloud) {
        let points = layout.points(cloud.data);
        assert!(points.len() as u64 <= cloud.width as u64 * cloud.height as u64);
    }
}

/// Bytes as an MCAP log to `process`: it fails cleanly or writes a log.
pub fn mcap_ingest(data: &[u8]) {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.mcap");
    std::fs::write(&input, data).unwrap();
    let params = scanmap::process::ProcessParams {
        mapper: scanmap::process::MapperParams {
            extent: 8.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let output = dir.path().join("out.mcap");
    let _ = scanmap::process::process(&input, &output, &params, &mut |_| {});
}
