//! Logs as crashes and bad disks leave them: cut short (no summary, a chunk cut in the middle),
//! with a damaged chunk, and a `process` killed mid-run. Everything complete before the damage
//! is recovered, the damage is named by byte offset, and no half-written output appears.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::*;

/// A 12-scan log with a chunk per scan (1 MiB chunks), converted once.
fn log() -> &'static (PathBuf, PathBuf) {
    static LOG: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    LOG.get_or_init(|| {
        let dir = fixture_dir("robust-log");
        let seq = dir.join("seq");
        synth(&seq, 12, 32, 2000);
        let log = dir.join("log.mcap");
        run_ok(&[
            "convert",
            s(&seq),
            "-o",
            s(&log),
            "-q",
            "--chunk-size",
            "1048576",
        ]);
        (dir, log)
    })
}

/// The byte offsets of a log's chunk records, in file order.
fn chunk_offsets(log: &Path) -> Vec<u64> {
    let bytes = std::fs::read(log).unwrap();
    let mut offsets = Vec::new();
    let mut pos = 8usize;
    while pos + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        match bytes[pos] {
            0x06 => offsets.push(pos as u64),
            0x0F => break, // data end
            _ => {}
        }
        pos += 9 + len;
    }
    offsets
}

fn clouds_in(log: &Path) -> usize {
    messages(log)
        .iter()
        .filter(|m| m.0 == "/scanmap/points_world")
        .count()
}

#[test]
fn a_log_cut_short_gives_up_every_complete_message_and_says_where_it_ends() {
    let (dir, log) = log();
    let bytes = std::fs::read(log).unwrap();
    let chunks = chunk_offsets(log);
    assert!(chunks.len() >= 10, "{chunks:?}");
    // Cut between chunks, in the middle of a chunk, and inside a record header.
    for (cut, at_least) in [
        (chunks[6] as usize, 5),
        (chunks[6] as usize + 300_000, 5),
        (chunks[9] as usize + 4, 8),
    ] {
        let cut_log = dir.join(format!("cut-{cut}.mcap"));
        std::fs::write(&cut_log, &bytes[..cut]).unwrap();
        let out = dir.join(format!("cut-{cut}-map.mcap"));
        let result = run(&["process", s(&cut_log), "-o", s(&out)]);
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert!(result.status.success(), "{stderr}");
        assert!(stderr.contains("closing magic"), "{stderr}");
        assert!(stderr.contains("cut at byte offset"), "{stderr}");
        let clouds = clouds_in(&out);
        assert!(
            (at_least..12).contains(&clouds),
            "cut at {cut}: {clouds} clouds\n{stderr}"
        );
        // `info` says what the scan found.
        let info = run_ok(&["info", s(&cut_log)]);
        assert!(
            info.contains("recovered") && info.contains("cut at byte offset"),
            "{info}"
        );
    }
}

#[test]
fn a_damaged_chunk_is_skipped_by_offset_and_fatal_with_strict() {
    let (dir, log) = log();
    let mut bytes = std::fs::read(log).unwrap();
    let chunks = chunk_offsets(log);
    let damaged_at = chunks[4];
    bytes[damaged_at as usize + 5000] ^= 0x5a;
    let bad = dir.join("damaged.mcap");
    std::fs::write(&bad, &bytes).unwrap();

    let out = dir.join("damaged-map.mcap");
    let result = run(&["process", s(&bad), "-o", s(&out)]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(result.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("chunk at byte offset {damaged_at}")),
        "{stderr}"
    );
    assert!(stderr.contains("skipped"), "{stderr}");
    assert_eq!(
        clouds_in(&out),
        11,
        "one scan's chunk lost, the rest mapped"
    );
    // The copied chunks are the sound ones: the output reads cleanly.
    assert_eq!(
        messages(&out)
            .iter()
            .filter(|m| m.0 == "/kitti/velodyne_points")
            .count(),
        11
    );

    let strict = dir.join("strict-map.mcap");
    let err = run_err(&["process", s(&bad), "-o", s(&strict), "--strict"]);
    assert!(
        err.contains(&format!("chunk at byte offset {damaged_at}")),
        "{err}"
    );
    assert!(!strict.exists());
}

#[test]
fn a_killed_process_leaves_nothing_under_the_output_name_and_a_rerun_succeeds() {
    let (dir, log) = log();
    let out = dir.join("killed.mcap");
    let mut child = scanmap()
        .args(["process", s(log), "-o", s(&out), "-q"])
        .spawn()
        .unwrap();
    // Kill it once it has started writing (its temporary file exists).
    let started = std::time::Instant::now();
    let temp_exists = || {
        std::fs::read_dir(dir).unwrap().any(|e| {
            e.unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with(".killed.mcap.")
        })
    };
    while !temp_exists() && started.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGKILL);
    }
    let status = child.wait().unwrap();
    assert!(!status.success());
    assert!(!out.exists(), "a killed run left {}", out.display());
    run_ok(&["process", s(log), "-o", s(&out), "-q"]);
    assert_eq!(clouds_in(&out), 12);
}

mod cases {
    //! The rest of the bad-input list: each a clear message and a nonzero exit, or a warning.

    use std::collections::BTreeMap;

    use scanmap::mcap_io::{LogWriter, WriterParams};
    use scanmap::pointcloud::xyzi_cloud;
    use scanmap::ros2::{
        self, Header, PointCloud2, Quaternion, TFMessage, Time, Transform, TransformStamped,
        Vector3,
    };

    use super::*;

    fn tf_message(w: f64) -> TFMessage {
        TFMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    stamp: Time::from_nanos(0),
                    frame_id: "world".into(),
                },
                child_frame_id: "velodyne".into(),
                transform: Transform {
                    translation: Vector3 {
                        x: 0.0,
                        y: 0.0,
                        z: 1.7,
                    },
                    rotation: Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w,
                    },
                },
            }],
        }
    }

    #[test]
    fn a_log_with_no_messages_names_what_it_has() {
        let dir = tempfile::tempdir().unwrap();
        let empty = dir.path().join("empty.mcap");
        LogWriter::create(&empty, &WriterParams::default())
            .unwrap()
            .finish()
            .unwrap();
        let err = run_err(&["process", s(&empty), "-o", s(&dir.path().join("o.mcap"))]);
        assert!(
            err.contains("empty.mcap") && err.contains("no channels"),
            "{err}"
        );
    }

    #[test]
    fn a_cloud_channel_without_a_schema_is_not_taken_for_a_cloud() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("noschema.mcap");
        let mut writer = LogWriter::create(&log, &WriterParams::default()).unwrap();
        let channel = writer
            .add_raw_channel("/points", 0, "cdr", &BTreeMap::new())
            .unwrap();
        let cloud = xyzi_cloud(&[[1.0, 2.0, 3.0, 0.5]], "velodyne", Time::default());
        writer
            .write(channel, 0, &ros2::cdr::encode(&cloud).unwrap())
            .unwrap();
        writer.finish().unwrap();
        let err = run_err(&["process", s(&log), "-o", s(&dir.path().join("o.mcap"))]);
        assert!(err.contains("/points (no schema)"), "{err}");
    }

    #[test]
    fn a_rotation_that_is_no_quaternion_is_left_out_with_a_warning() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("badquat.mcap");
        let mut writer = LogWriter::create(&log, &WriterParams::default()).unwrap();
        let tf = writer.add_channel::<TFMessage>("/tf_static").unwrap();
        let points = writer.add_channel::<PointCloud2>("/points").unwrap();
        writer.write_message(tf, 0, &tf_message(0.0)).unwrap();
        let cloud = xyzi_cloud(&[[1.0, 2.0, 0.0, 0.5]], "velodyne", Time::default());
        writer.write_message(points, 0, &cloud).unwrap();
        writer.finish().unwrap();
        let out = run(&["process", s(&log), "-o", s(&dir.path().join("o.mcap"))]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains("world -> velodyne") && stderr.contains("norm 0"),
            "{stderr}"
        );
        // Without it the cloud has no pose: every cloud failed, so the run fails.
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        let strict = run_err(&[
            "process",
            s(&log),
            "-o",
            s(&dir.path().join("s.mcap")),
            "--strict",
        ]);
        assert!(
            strict.contains("norm 0") && strict.contains("--strict"),
            "{strict}"
        );
    }

    #[test]
    fn non_finite_points_in_a_bin_are_kept_by_convert_and_dropped_by_process() {
        let dir = tempfile::tempdir().unwrap();
        let seq = dir.path().join("seq");
        synth(&seq, 2, 4, 100);
        let scan = seq.join("velodyne/000001.bin");
        let mut bytes = std::fs::read(&scan).unwrap();
        let finite = bytes.len() / 16 - 2;
        bytes[0..4].copy_from_slice(&f32::NAN.to_le_bytes());
        bytes[20..24].copy_from_slice(&f32::INFINITY.to_le_bytes());
        std::fs::write(&scan, &bytes).unwrap();
        let log = dir.path().join("nan.mcap");
        run_ok(&["convert", s(&seq), "-o", s(&log), "-q"]);
        let clouds: Vec<_> = messages(&log)
            .into_iter()
            .filter(|m| m.0 == "/kitti/velodyne_points")
            .collect();
        let cloud: PointCloud2 = ros2::cdr::decode(&clouds[1].3, "cloud").unwrap();
        assert!(
            cloud.data == &bytes[..],
            "the scan's bytes are kept as they are"
        );
        let out = dir.path().join("map.mcap");
        run_ok(&["process", s(&log), "-o", s(&out), "-q"]);
        let registered: Vec<_> = messages(&out)
            .into_iter()
            .filter(|m| m.0 == "/scanmap/points_world")
            .collect();
        let cloud: PointCloud2 = ros2::cdr::decode(&registered[1].3, "cloud").unwrap();
        assert_eq!(cloud.width as usize, finite);
    }

    #[test]
    fn an_output_that_cannot_be_written_is_an_error_naming_it() {
        let (_, log) = super::log();
        let target = "/proc/scanmap-cannot-write-here.mcap";
        let err = run_err(&["process", s(log), "-o", target]);
        assert!(err.contains(target), "{err}");
        let dir = tempfile::tempdir().unwrap();
        let seq = dir.path().join("seq");
        synth(&seq, 1, 4, 100);
        let err = run_err(&["convert", s(&seq), "-o", target]);
        assert!(err.contains(target), "{err}");
    }
}

#[test]
fn reading_ahead_gives_the_same_events_as_reading_in_turn_damage_and_all() {
    use scanmap::mcap_io::{LogEvent, LogReader};
    let (dir, log) = log();
    let mut bytes = std::fs::read(log).unwrap();
    let chunks = chunk_offsets(log);
    bytes[chunks[7] as usize + 5000] ^= 0x5a;
    let bad = dir.join("damaged-read-ahead.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let reader = LogReader::open(&bad).unwrap();
    let events = |readers: usize| {
        let mut seen = Vec::new();
        let mut record = |event: LogEvent<'_>| {
            seen.push(match event {
                LogEvent::Chunk(chunk) => format!("chunk {}", chunk.index.chunk_start_offset),
                LogEvent::Damaged(fault) => format!("damaged {fault}"),
                LogEvent::Message(m) => format!(
                    "{} {} {} {}",
                    m.channel.topic,
                    m.log_time,
                    m.data.len(),
                    crc32fast::hash(m.data)
                ),
            });
            Ok(())
        };
        if readers > 0 {
            reader.for_each_read_ahead(readers, &mut record).unwrap();
        } else {
            reader.for_each(&mut record).unwrap();
        }
        seen
    };
    let in_turn = events(0);
    assert_eq!(
        in_turn.iter().filter(|e| e.starts_with("damaged")).count(),
        1
    );
    assert!(in_turn.len() > 40, "{}", in_turn.len());
    // One reader ahead (`process`) and two taking turns (`view`).
    for readers in [1, 2] {
        assert_eq!(in_turn, events(readers), "{readers} readers");
    }
}
