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

/// The numbers of each entry line of `text` (every line up to the last non-blank one), if
/// every such line holds exactly `n` tokens and each is a finite number: what a parser of a
/// KITTI text file with `n` numbers a line must accept, worked out apart from the parsers.
fn entries(text: &str, n: usize) -> Option<Vec<Vec<f64>>> {
    let lines: Vec<&str> = text.lines().collect();
    let last = lines
        .iter()
        .rposition(|l| !l.trim().is_empty())
        .map_or(0, |i| i + 1);
    lines[..last]
        .iter()
        .map(|line| {
            let numbers: Vec<f64> = line
                .split_whitespace()
                .map(|t| t.parse::<f64>().ok().filter(|v| v.is_finite()))
                .collect::<Option<_>>()?;
            (numbers.len() == n).then_some(numbers)
        })
        .collect()
}

/// Text as poses.txt, times.txt and calib.txt: each parser accepts exactly the files whose
/// lines hold the right count of finite numbers (and, for poses, a rotation), and gives back
/// what they hold.
pub fn text_parsers(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.txt");
    match (
        scanmap::kitti::parse::parse_poses(text, path),
        entries(text, 12),
    ) {
        (Ok(poses), Some(lines)) => {
            assert_eq!(poses.len(), lines.len());
            for (pose, line) in poses.iter().zip(&lines) {
                let t = pose.translation.vector;
                assert_eq!([t.x, t.y, t.z], [line[3], line[7], line[11]]);
            }
        }
        (Ok(poses), None) => panic!("{} poses parsed from malformed lines", poses.len()),
        // A well-formed line may still hold no rotation.
        (Err(_), _) => {}
    }
    let times = scanmap::kitti::parse::parse_times(text, path);
    let want = entries(text, 1)
        .map(|lines| lines.into_iter().map(|l| l[0]).collect::<Vec<f64>>())
        .filter(|times| times.iter().all(|&t| t >= 0.0));
    match (times, want) {
        (Ok(times), Some(want)) => assert_eq!(times, want),
        (Err(_), None) => {}
        (times, want) => panic!("times {times:?}, but the lines hold {want:?}"),
    }
    let tr = text
        .lines()
        .find_map(|l| l.trim_start().strip_prefix("Tr:"));
    match (scanmap::kitti::parse::parse_calib(text, path), tr) {
        (Ok(None), None) => {}
        (Ok(Some(_)), Some(fields)) => assert!(entries(fields, 12).is_some_and(|l| l.len() == 1)),
        (Err(_), Some(_)) => {}
        (calib, tr) => panic!("calib {calib:?} from a Tr: line {tr:?}"),
    }
}

/// Decodes `data` as `$type`; if it decodes, encoding the message and decoding that again
/// gives the same bytes: no field is lost or invented on the way. (A macro: the types borrow
/// from the bytes they decode.)
macro_rules! cdr_round_trip {
    ($data:expr, $type:ty) => {
        let name = stringify!($type);
        if let Ok(message) = ros2::cdr::decode::<$type>($data, name) {
            let encoded = ros2::cdr::encode(&message).expect("a decoded message encodes");
            let again: $type =
                ros2::cdr::decode(&encoded, name).expect("an encoded message decodes");
            assert_eq!(
                ros2::cdr::encode(&again).unwrap(),
                encoded,
                "{name}: {message:?}"
            );
        }
    };
}

/// The CDR decoders of the five message types, each round-tripped.
pub fn cdr_decode(data: &[u8]) {
    cdr_round_trip!(data, PointCloud2);
    cdr_round_trip!(data, TFMessage);
    cdr_round_trip!(data, PoseStamped);
    cdr_round_trip!(data, OccupancyGrid);
    cdr_round_trip!(data, ros2::Path);
}

/// A PointCloud2's field layout, then its points.
pub fn pointcloud_layout(data: &[u8]) {
    let Ok(cloud) = ros2::cdr::decode::<PointCloud2>(data, "PointCloud2") else {
        return;
    };
    if let Ok(layout) = Layout::of(&cloud) {
        let points = layout.points(cloud.data);
        assert!(points.len() as u64 <= cloud.width as u64 * cloud.height as u64);
        assert!(points.iter().all(|p| p[..3].iter().all(|c| c.is_finite())));
    }
}

/// Bytes as an MCAP log to `process`: it fails and leaves no output, or writes a complete log
/// that the `mcap` crate reads back, holding every message it says it copied and added.
pub fn mcap_ingest(data: &[u8]) {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.mcap");
    std::fs::write(&input, data).unwrap();
    process_writes_all_or_nothing(&input);
}

/// `process` on `input` fails and leaves no output, or writes a complete log that the `mcap`
/// crate reads back, holding every message it says it copied and added.
fn process_writes_all_or_nothing(input: &Path) {
    let params = scanmap::process::ProcessParams {
        mapper: scanmap::process::MapperParams {
            extent: 8.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let output = input.with_file_name("out.mcap");
    match scanmap::process::process(input, &output, &params, &mut |_| {}) {
        Ok(summary) => {
            let bytes = std::fs::read(&output).expect("the output exists");
            let mut messages = 0u64;
            for message in mcap::MessageStream::new(&bytes).expect("the output is MCAP") {
                message.expect("every message of the output reads");
                messages += 1;
            }
            assert_eq!(messages, summary.copied + summary.added);
        }
        Err(_) => assert!(!output.exists(), "a failed run left {}", output.display()),
    }
}

/// A scan file, its first byte choosing the reader: 0 PCD, 1 PLY, else ROS 1 PointCloud2 and
/// TFMessage. A cloud read holds exactly its points, and its fields lie within a point.
pub fn cloud_files(data: &[u8]) {
    let Some((&kind, file)) = data.split_first() else {
        return;
    };
    let read = match kind {
        0 => scanmap::cloud_file::pcd::read(file, Path::new("fuzz.pcd")),
        1 => scanmap::cloud_file::ply::read(file, Path::new("fuzz.ply")),
        _ => {
            if let Ok(cloud) = scanmap::ros1::decode::<PointCloud2>(file, "PointCloud2")
                && let Ok(layout) = Layout::of(&cloud)
            {
                let points = layout.points(cloud.data);
                assert!(points.len() as u64 <= cloud.width as u64 * cloud.height as u64);
            }
            let _ = scanmap::ros1::decode::<TFMessage>(file, "TFMessage");
            return;
        }
    };
    let Ok(cloud) = read else { return };
    assert_eq!(
        cloud.data.len(),
        cloud.point_step * cloud.width * cloud.height
    );
    for field in &cloud.fields {
        let size = ros2::datatype::size(field.datatype).expect("a known datatype");
        assert!(field.offset as usize + size * field.count as usize <= cloud.point_step);
    }
    let message = cloud.message(ros2::Header::default());
    if let Ok(layout) = Layout::of(&message) {
        let points = layout.points(message.data);
        assert!(points.len() <= cloud.width * cloud.height);
    }
}

/// A log in another form than MCAP, its first byte choosing: 0 a ROS 1 bag, 1 a ROS 2 bag's
/// `metadata.yaml`, else a `.db3` file. A log that opens is read whole, each message on a
/// channel of its summary, and `process` either writes a complete log or leaves nothing.
pub fn log_forms(data: &[u8]) {
    let Some((&kind, file)) = data.split_first() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let input = match kind {
        0 => dir.path().join("in.bag"),
        1 => {
            let _ = scanmap::ros2_bag::metadata::Metadata::parse(&String::from_utf8_lossy(file));
            return;
        }
        _ => dir.path().join("in.db3"),
    };
    std::fs::write(&input, file).unwrap();
    if let Ok(source) = scanmap::source::Source::open(&input, false) {
        let summary = source.summary();
        source
            .for_each(|event| {
                if let scanmap::mcap_io::LogEvent::Message(m) = event {
                    assert!(summary.channels.contains_key(&m.channel.id));
                }
                Ok(())
            })
            .ok();
    }
    process_writes_all_or_nothing(&input);
}
