//! `process`, `view` and `info` on every log form: ROS 1 bags (uncompressed, bz2, lz4), ROS 1
//! MCAP, ROS 2 bags of one `.db3`, split `.db3` and split `.mcap` files, all written by the
//! Python `rosbags` and `mcap` packages from one ROS 2 MCAP log. Each gives the grids of that
//! log, and every message of each output decodes with mcap-ros1-support or mcap-ros2-support;
//! a ROS 2 bag's offered QoS profiles are kept in its channels' metadata.
//! Then bags that are cut short, damaged or malformed.

mod common;

use std::path::{Path, PathBuf};

use common::*;

/// The forms `write_bags.py` writes, and the profile `process` keeps for each.
const FORMS: [(&str, &str); 8] = [
    ("ros1.bag", "ros1"),
    ("ros1_bz2.bag", "ros1"),
    ("ros1_lz4.bag", "ros1"),
    ("ros1.mcap", "ros1"),
    ("ros2_db3", "ros2"),
    ("ros2_db3/ros2_db3_0.db3", "ros2"),
    ("ros2_split_db3/metadata.yaml", "ros2"),
    ("ros2_split_mcap", "ros2"),
];

/// A synthetic drive as a ROS 2 MCAP log, and the same messages in every other form, under
/// `dir/forms`.
fn forms(python: &Path, dir: &Path) -> PathBuf {
    let (_, log) = converted(dir, "kitti", (6, 16, 600), &[]);
    run_python(python, "write_bags.py", &[s(&log), s(&dir.join("forms"))]);
    log
}

/// `log` processed with TF's poses, into `out`; returns what `grid_cells.py` decodes of it.
fn processed(python: &Path, log: &Path, out: &Path) -> serde_json::Value {
    run_ok(&["process", s(log), "-o", s(out), "-q", "--poses", "tf"]);
    serde_json::from_str(&run_python(python, "grid_cells.py", &[s(out)])).unwrap()
}

fn info(log: &Path) -> serde_json::Value {
    serde_json::from_str(&run_ok(&["info", s(log), "--json"])).unwrap()
}

#[test]
fn every_log_form_gives_the_grids_of_the_same_messages_in_ros2_mcap() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let log = forms(&python, dir.path());
    let expected = processed(&python, &log, &dir.path().join("ros2.out.mcap"));
    let grids = expected["grids"].as_array().unwrap();
    assert_eq!(
        grids
            .iter()
            .filter(|g| g[0] == "/scanmap/grid/scan")
            .count(),
        6
    );
    let input = info(&log);
    for (form, profile) in FORMS {
        let path = dir.path().join("forms").join(form);
        let theirs = info(&path);
        assert_eq!(theirs["profile"], profile, "{form}");
        assert_eq!(theirs["messages"], input["messages"], "{form}");
        assert_eq!(theirs["start_ns"], input["start_ns"], "{form}");
        assert_eq!(theirs["end_ns"], input["end_ns"], "{form}");

        let out = dir
            .path()
            .join(format!("{}.out.mcap", form.replace('/', "_")));
        let got = processed(&python, &path, &out);
        assert_eq!(got["grids"], expected["grids"], "{form}");
        // Every message decoded: the input's, copied, and scanmap's.
        let written = info(&out);
        assert_eq!(written["profile"], profile, "{form}");
        let decoded: u64 = got["decoded"]
            .as_object()
            .unwrap()
            .values()
            .map(|n| n.as_u64().unwrap())
            .sum();
        assert_eq!(decoded, written["messages"].as_u64().unwrap(), "{form}");
        assert_eq!(
            written["messages"],
            info(&dir.path().join("ros2.out.mcap"))["messages"],
            "{form}"
        );
        if form.starts_with("ros2_") {
            let bag = dir
                .path()
                .join("forms")
                .join(form.split('/').next().unwrap());
            let stored: serde_json::Value =
                serde_json::from_str(&run_python(&python, "bag_qos.py", &[s(&bag)])).unwrap();
            let stored = stored.as_object().unwrap();
            let kinds: std::collections::BTreeSet<&str> =
                stored.values().map(|q| q.as_str().unwrap()).collect();
            assert_eq!(kinds.len(), 2, "{form}: /tf_static's QoS and the others'");
            for (topic, qos) in stored {
                assert_eq!(&got["qos"][topic], qos, "{form}: {topic}'s offered QoS");
            }
        }
    }
}

#[test]
fn view_shows_every_scan_of_a_bag_and_of_a_ros2_bag() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    forms(&python, dir.path());
    for form in ["ros1_lz4.bag", "ros2_split_db3"] {
        let rrd = dir.path().join(format!("{form}.rrd"));
        let path = dir.path().join("forms").join(form);
        let out = run_ok(&["view", s(&path), "--save", s(&rrd), "--json"]);
        let summary: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(summary["scans"], 6, "{form}: {summary}");
        assert_eq!(summary["warnings"], serde_json::json!([]), "{form}");
        assert_rrd_verifies(&python, &rrd);
    }
}

#[test]
fn a_batch_of_log_forms_writes_each_as_mcap_named_after_it() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    forms(&python, dir.path());
    let out = dir.path().join("out");
    let f = |form: &str| dir.path().join("forms").join(form);
    run_ok(&[
        "process",
        s(&f("ros1_lz4.bag")),
        s(&f("ros2_db3")),
        s(&f("ros2_split_db3/metadata.yaml")),
        s(&f("ros2_db3/ros2_db3_0.db3")),
        "--out-dir",
        s(&out),
        "--poses",
        "tf",
        "-q",
    ]);
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "ros1_lz4.mcap",
            "ros2_db3.mcap",
            "ros2_db3_0.mcap",
            "ros2_split_db3.mcap"
        ]
    );
    assert_eq!(info(&out.join("ros1_lz4.mcap"))["profile"], "ros1");
}

#[test]
fn a_bag_cut_short_is_processed_up_to_the_cut_with_a_warning() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    forms(&python, dir.path());
    let whole = dir.path().join("forms/ros1.bag");
    let expected = processed(&python, &whole, &dir.path().join("whole.mcap"));
    let bytes = std::fs::read(&whole).unwrap();
    let cut = dir.path().join("cut.bag");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let out = dir.path().join("cut.mcap");
    let output = scanmap()
        .args(["process", s(&cut), "-o", s(&out), "--poses", "tf"])
        .output()
        .unwrap();
    assert!(output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("cut.bag"), "{stderr}");
    assert!(stderr.contains("reading its chunks one by one"), "{stderr}");
    assert!(stderr.contains("the file is cut at byte"), "{stderr}");
    let got: serde_json::Value =
        serde_json::from_str(&run_python(&python, "grid_cells.py", &[s(&out)])).unwrap();
    let scans = |v: &serde_json::Value| -> Vec<serde_json::Value> {
        let grids = v["grids"].as_array().unwrap();
        grids
            .iter()
            .filter(|g| g[0] == "/scanmap/grid/scan")
            .cloned()
            .collect()
    };
    let (got, expected) = (scans(&got), scans(&expected));
    // The scans before the cut, each with the grid it has in the whole bag.
    assert!((1..expected.len()).contains(&got.len()), "{}", got.len());
    assert_eq!(got[..], expected[..got.len()]);
}

/// A field of a bag record header.
fn field(name: &str, value: &[u8]) -> Vec<u8> {
    let mut out = ((name.len() + 1 + value.len()) as u32)
        .to_le_bytes()
        .to_vec();
    out.extend_from_slice(name.as_bytes());
    out.push(b'=');
    out.extend_from_slice(value);
    out
}

/// A bag record: its header fields and data.
fn record(fields: &[Vec<u8>], data: &[u8]) -> Vec<u8> {
    let header = fields.concat();
    let mut out = (header.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(&header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out
}

/// A bag of one chunk (`compression`, its records `records` stored as `stored`) with one
/// message of connection 0, and an index holding `connection` if given.
fn bag(compression: &str, stored: &[u8], size: usize, connection: bool) -> Vec<u8> {
    let time = [1u32.to_le_bytes(), 0u32.to_le_bytes()].concat();
    let mut out = b"#ROSBAG V2.0\n".to_vec();
    let header_at = out.len();
    let chunk_at = header_at + 4096;
    let chunk = record(
        &[
            field("op", &[0x05]),
            field("compression", compression.as_bytes()),
            field("size", &(size as u32).to_le_bytes()),
        ],
        stored,
    );
    let index_pos = chunk_at + chunk.len();
    let mut bag_header = record(
        &[
            field("op", &[0x03]),
            field("index_pos", &(index_pos as u64).to_le_bytes()),
            field("conn_count", &1u32.to_le_bytes()),
            field("chunk_count", &1u32.to_le_bytes()),
        ],
        &[],
    );
    bag_header.resize(4096, b' ');
    out.extend_from_slice(&bag_header);
    out.extend_from_slice(&chunk);
    if connection {
        let definition = [
            field("topic", b"/chatter"),
            field("type", b"std_msgs/String"),
            field("md5sum", b"992ce8a1687cec8c8bd883ec73ca41d1"),
            field("message_definition", b"string data\n"),
        ]
        .concat();
        out.extend_from_slice(&record(
            &[
                field("op", &[0x07]),
                field("conn", &0u32.to_le_bytes()),
                field("topic", b"/chatter"),
            ],
            &definition,
        ));
    }
    let counts = [0u32.to_le_bytes(), 1u32.to_le_bytes()].concat();
    out.extend_from_slice(&record(
        &[
            field("op", &[0x06]),
            field("ver", &1u32.to_le_bytes()),
            field("chunk_pos", &(chunk_at as u64).to_le_bytes()),
            field("start_time", &time),
            field("end_time", &time),
            field("count", &1u32.to_le_bytes()),
        ],
        &counts,
    ));
    out
}

/// The records of the one chunk of [`bag`]: a message of connection 0 saying "hi".
fn chunk_records() -> Vec<u8> {
    let time = [1u32.to_le_bytes(), 0u32.to_le_bytes()].concat();
    let data = [2u32.to_le_bytes().to_vec(), b"hi".to_vec()].concat();
    record(
        &[
            field("op", &[0x02]),
            field("conn", &0u32.to_le_bytes()),
            field("time", &time),
        ],
        &data,
    )
}

#[test]
fn a_bag_written_by_hand_reads_as_rosbag_wrote_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("chatter.bag");
    let records = chunk_records();
    std::fs::write(&path, bag("none", &records, records.len(), true)).unwrap();
    let info = info(&path);
    assert_eq!(info["messages"], 1, "{info}");
    assert_eq!(info["start_ns"], 1_000_000_000u64);
    let channel = &info["channels"][0];
    assert_eq!(channel["topic"], "/chatter");
    assert_eq!(channel["schema"], "std_msgs/String");
    assert_eq!(channel["schema_encoding"], "ros1msg");
}

#[test]
fn a_db3_from_before_foxy_without_qos_profiles_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let db3 = dir.path().join("eloquent.db3");
    // Eloquent's tables; a std_msgs/msg/String "hi" in CDR.
    let db = rusqlite::Connection::open(&db3).unwrap();
    db.execute_batch(
        "CREATE TABLE topics (id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, \
         serialization_format TEXT NOT NULL);
         CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, \
         timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         INSERT INTO topics VALUES (1, '/chatter', 'std_msgs/msg/String', 'cdr');",
    )
    .unwrap();
    let cdr: &[u8] = b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00";
    db.execute("INSERT INTO messages VALUES (1, 1, 42, ?1)", [cdr])
        .unwrap();
    drop(db);
    let info = info(&db3);
    assert_eq!(info["messages"], 1);
    assert_eq!(info["channels"][0]["topic"], "/chatter");
    assert_eq!(info["channels"][0]["messages"], 1);
}

#[test]
fn bad_bags_and_ros2_bags_fail_naming_the_file_and_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let records = chunk_records();
    let sound = bag("none", &records, records.len(), true);
    let mut v12 = sound.clone();
    v12[..13].copy_from_slice(b"#ROSBAG V1.2\n");
    let no_db3 = dir.path().join("no_db3");
    std::fs::create_dir(&no_db3).unwrap();
    std::fs::write(
        no_db3.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n  relative_file_paths: [gone_0.db3]\n",
    )
    .unwrap();
    let no_table = dir.path().join("no_table.db3");
    rusqlite::Connection::open(&no_table)
        .unwrap()
        .execute_batch("CREATE TABLE topics (id INTEGER PRIMARY KEY, name TEXT, type TEXT, serialization_format TEXT);")
        .unwrap();
    let cases: [(&str, Vec<u8>, &str); 3] = [
        ("v12.bag", v12, "not \"#ROSBAG V2.0\""),
        (
            "no_connection.bag",
            bag("none", &records, records.len(), false),
            "connection 0, which the index does not define",
        ),
        (
            "not_a_bag.bag",
            b"#ROSBAG V2.0\n\x05\x00".to_vec(),
            "the bag header record at byte 13",
        ),
    ];
    let mut inputs: Vec<(PathBuf, &str)> = Vec::new();
    for (name, bytes, why) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        inputs.push((path, why));
    }
    inputs.push((no_db3.clone(), "gone_0.db3, which is not there"));
    inputs.push((no_table.clone(), "no table \"messages\""));
    for (path, why) in inputs {
        let out = dir.path().join("out.mcap");
        let err = run_err(&["process", s(&path), "-o", s(&out)]);
        let name = path.file_name().unwrap().to_str().unwrap();
        assert!(err.contains(name), "{name}: {err}");
        assert!(err.contains(why), "{name}: {err}");
        assert!(!out.exists(), "{name}");
        let err = run_err(&["info", s(&path)]);
        assert!(err.contains(why), "{name}: {err}");
    }
}

#[test]
fn a_damaged_chunk_is_skipped_with_a_warning_or_fails_under_strict() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    forms(&python, dir.path());
    let mut bytes = std::fs::read(dir.path().join("forms/ros1_bz2.bag")).unwrap();
    // Garble the middle of the second chunk's bz2 data.
    let marker = b"compression=bz2";
    let chunks: Vec<usize> = (0..bytes.len() - marker.len())
        .filter(|&k| &bytes[k..k + marker.len()] == marker)
        .collect();
    assert!(chunks.len() >= 3, "{}", chunks.len());
    let at = chunks[1] + 200;
    for b in &mut bytes[at..at + 64] {
        *b ^= 0x5a;
    }
    let path = dir.path().join("damaged.bag");
    std::fs::write(&path, &bytes).unwrap();
    let out = dir.path().join("out.mcap");
    let output = scanmap()
        .args([
            "process",
            s(&path),
            "-o",
            s(&out),
            "--poses",
            "tf",
            "--json",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(
        stderr.contains("damaged.bag: chunk at byte offset"),
        "{stderr}"
    );
    assert!(stderr.contains("does not decompress"), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let mapped = summary["scans"].as_u64().unwrap();
    assert!((1..6).contains(&mapped), "{summary}");
    std::fs::remove_file(&out).unwrap();
    let err = run_err(&["process", s(&path), "-o", s(&out), "--strict"]);
    assert!(err.contains("does not decompress"), "{err}");
    assert!(!out.exists());
}
