//! Where outputs go: never over an input (by any path, a symlink, a hard link, into a ROS 2
//! bag's folder), through a symlink to its target, and straight into a device, a FIFO or a
//! socket, in order, without replacing it.

mod common;

use std::io::Read;
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};

use common::*;

/// A small log with TF, in a fresh folder.
fn log() -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let (seq, log) = converted(dir.path(), "log", (4, 8, 200), &[]);
    (dir, seq, log)
}

/// `scanmap ARGS` fails naming `path` and saying why; `input` is left as it was.
fn refused(args: &[&str], path: &Path, why: &str, input: &Path) {
    let before = std::fs::read(input).unwrap();
    let err = run_err(args);
    let name = path.file_name().unwrap().to_str().unwrap();
    assert!(err.contains(name) && err.contains(why), "{args:?}: {err}");
    assert_eq!(
        std::fs::read(input).unwrap(),
        before,
        "{args:?} changed the input"
    );
}

#[test]
fn process_refuses_an_output_that_is_its_input_by_any_path() {
    let (dir, _, log) = log();
    let same = "is the input";
    refused(&["process", s(&log), "-o", s(&log)], &log, same, &log);
    // Another path to the same file.
    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    let other = sub.join("../log.mcap");
    refused(&["process", s(&log), "-o", s(&other)], &log, same, &log);
    // A symlink to it, and a hard link of it.
    let link = dir.path().join("link.mcap");
    std::os::unix::fs::symlink(&log, &link).unwrap();
    refused(&["process", s(&log), "-o", s(&link)], &log, same, &log);
    let hard = dir.path().join("hard.mcap");
    std::fs::hard_link(&log, &hard).unwrap();
    refused(&["process", s(&log), "-o", s(&hard)], &hard, same, &log);
    // Read through the link, written over the file.
    refused(&["process", s(&link), "-o", s(&log)], &log, same, &log);
    // Any output file, not only the log.
    let out = dir.path().join("out.mcap");
    let args = [
        "process",
        s(&log),
        "-o",
        s(&out),
        "--trajectory-out",
        s(&hard),
    ];
    refused(&args, &hard, same, &log);
    assert!(!out.exists());
    // A batch, before any log runs.
    let args = ["process", s(&log), "--out-dir", s(dir.path())];
    refused(&args, &log, same, &log);
}

#[test]
fn process_refuses_an_output_in_a_ros2_bag_folder_it_reads() {
    let (dir, _, log) = log();
    let bag = dir.path().join("bag");
    std::fs::create_dir(&bag).unwrap();
    std::fs::copy(&log, bag.join("bag_0.mcap")).unwrap();
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  \
         relative_file_paths:\n    - bag_0.mcap\n",
    )
    .unwrap();
    let inside = bag.join("out.mcap");
    let why = "is in the input's folder";
    let db = bag.join("bag_0.mcap");
    for input in [bag.clone(), bag.join("metadata.yaml"), db.clone()] {
        refused(&["process", s(&input), "-o", s(&inside)], &inside, why, &db);
        assert!(!inside.exists());
    }
    let pictures = bag.join("png");
    let out = dir.path().join("out.mcap");
    let args = ["process", s(&bag), "-o", s(&out), "--png-dir", s(&pictures)];
    refused(&args, &pictures, why, &db);
    // Beside the bag is fine, and the bag reads as a bag.
    run_ok(&["process", s(&bag), "-o", s(&out), "-q"]);
    assert!(out.is_file());
}

#[test]
fn convert_refuses_an_output_that_is_one_of_its_dataset_files() {
    let (dir, seq, _) = log();
    for file in [seq.join("velodyne/000000.bin"), seq.join("times.txt")] {
        let args = ["convert", s(&seq), "-o", s(&file)];
        refused(&args, &file, "is the input", &file);
    }
    let poses = dir.path().join("poses.txt");
    std::fs::copy(seq.join("poses.txt"), &poses).unwrap();
    let args = ["convert", s(&seq), "--poses", s(&poses), "-o", s(&poses)];
    refused(&args, &poses, "is the input", &poses);
    // A new file in the dataset's folder is fine.
    run_ok(&["convert", s(&seq), "-o", s(&seq.join("seq.mcap")), "-q"]);
}

#[cfg(feature = "rerun")]
#[test]
fn view_refuses_to_save_over_its_input_or_into_a_fifo() {
    let (dir, _, log) = log();
    let hard = dir.path().join("hard.rrd");
    std::fs::hard_link(&log, &hard).unwrap();
    refused(
        &["view", s(&log), "--save", s(&hard)],
        &hard,
        "is the input",
        &log,
    );
    let fifo = fifo(dir.path(), "fifo.rrd");
    let err = run_err(&["view", s(&log), "--save", s(&fifo)]);
    assert!(err.contains("fifo.rrd") && err.contains("a FIFO"), "{err}");
    assert!(is_fifo(&fifo));
}

fn fifo(dir: &Path, name: &str) -> PathBuf {
    let path = dir.join(name);
    let made = std::process::Command::new("mkfifo")
        .arg(&path)
        .status()
        .unwrap();
    assert!(made.success());
    path
}

fn is_fifo(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_fifo())
}

/// Reads `fifo` to its end on another thread: what a reader waiting on it gets.
fn drain(fifo: &Path) -> std::thread::JoinHandle<Vec<u8>> {
    let fifo = fifo.to_path_buf();
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        std::fs::File::open(&fifo)
            .unwrap()
            .read_to_end(&mut bytes)
            .unwrap();
        bytes
    })
}

/// Processes `log` into a FIFO with `args`; returns the bytes its reader got, written to
/// `copy`, after checking the FIFO is still one.
fn processed_through_fifo(log: &Path, dir: &Path, args: &[&str], copy: &Path) {
    let fifo = fifo(dir, "out.mcap");
    let reader = drain(&fifo);
    let mut all = vec!["process", s(log), "-o", s(&fifo), "-q"];
    all.extend(args);
    run_ok(&all);
    std::fs::write(copy, reader.join().unwrap()).unwrap();
    assert!(is_fifo(&fifo), "the FIFO was replaced");
    std::fs::remove_file(&fifo).unwrap();
}

#[test]
fn a_fifo_output_gets_the_whole_log_in_order_and_stays_a_fifo() {
    let (dir, seq, log) = log();
    // Poses from TF: one pass.
    let copy = dir.path().join("copy.mcap");
    processed_through_fifo(&log, dir.path(), &[], &copy);
    let file = dir.path().join("file.mcap");
    run_ok(&["process", s(&log), "-o", s(&file), "-q"]);
    assert_eq!(messages(&copy).len(), messages(&file).len());
    assert_eq!(
        std::fs::read(&copy).unwrap().len(),
        std::fs::read(&file).unwrap().len()
    );
    // Poses from scan matching with loop closure, where two passes may write: the FIFO gets
    // one log, the final one.
    std::fs::rename(seq.join("poses.txt"), dir.path().join("poses.kept")).unwrap();
    let bare = dir.path().join("bare.mcap");
    run_ok(&["convert", s(&seq), "-o", s(&bare), "-q"]);
    processed_through_fifo(&bare, dir.path(), &[], &copy);
    run_ok(&["process", s(&bare), "-o", s(&file), "-q"]);
    assert_eq!(messages(&copy).len(), messages(&file).len());
    let info: serde_json::Value =
        serde_json::from_str(&run_ok(&["info", s(&copy), "--json"])).unwrap();
    assert!(info["channels"].as_array().unwrap().len() > 5, "{info}");
    // A trajectory into a FIFO: a line per scan.
    let fifo = fifo(dir.path(), "trajectory.txt");
    let reader = drain(&fifo);
    let out = dir.path().join("out.mcap");
    run_ok(&[
        "process",
        s(&log),
        "-o",
        s(&out),
        "-q",
        "--trajectory-out",
        s(&fifo),
    ]);
    let text = String::from_utf8(reader.join().unwrap()).unwrap();
    assert_eq!(text.lines().count(), 4, "{text}");
    assert!(is_fifo(&fifo));
}

#[test]
fn a_symlinked_output_replaces_its_target_and_the_link_stays() {
    let (dir, _, log) = log();
    let targets = dir.path().join("targets");
    std::fs::create_dir(&targets).unwrap();
    let (trajectory, mcap) = (targets.join("t.txt"), targets.join("o.mcap"));
    std::fs::write(&trajectory, "old").unwrap();
    let (tlink, olink) = (
        dir.path().join("t-link.txt"),
        dir.path().join("o-link.mcap"),
    );
    // One link relative to its folder, one absolute; the MCAP's target does not exist yet.
    std::os::unix::fs::symlink("targets/t.txt", &tlink).unwrap();
    std::os::unix::fs::symlink(&mcap, &olink).unwrap();
    run_ok(&[
        "process",
        s(&log),
        "-o",
        s(&olink),
        "-q",
        "--trajectory-out",
        s(&tlink),
    ]);
    for link in [&tlink, &olink] {
        let kind = std::fs::symlink_metadata(link).unwrap().file_type();
        assert!(kind.is_symlink(), "{} is no longer a link", link.display());
    }
    let text = std::fs::read_to_string(&trajectory).unwrap();
    assert_eq!(text.lines().count(), 4, "{text}");
    assert!(!messages(&mcap).is_empty());
    // Nothing was left beside the links.
    let mut names: Vec<_> = std::fs::read_dir(&targets)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["o.mcap", "t.txt"]);
}

/// A character device node in `dir` with the numbers of `/dev/null` (1 3) or `/dev/full`
/// (1 7); `None` where this user may not make one (only root may).
fn device(dir: &Path, name: &str, minor: u32) -> Option<PathBuf> {
    let path = dir.join(name);
    let made = std::process::Command::new("mknod")
        .arg(&path)
        .args(["c", "1", &minor.to_string()])
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    made.success().then_some(path)
}

fn is_char_device(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_char_device())
}

#[test]
fn a_device_output_is_written_to_and_a_full_one_fails_clearly() {
    let (dir, _, log) = log();
    let root = is_root();
    let Some(null) = device(dir.path(), "null", 3) else {
        assert!(!root, "root could not make a device node");
        eprintln!("skipped: only root can make device nodes (mknod)");
        return;
    };
    let full = device(dir.path(), "full", 7).unwrap();
    // The map file's format is told by its extension.
    let full_ply = device(dir.path(), "full.ply", 7).unwrap();
    let out = dir.path().join("out.mcap");
    run_ok(&["process", s(&log), "-o", s(&null), "-q"]);
    let args = [
        "process",
        s(&log),
        "-o",
        s(&out),
        "-q",
        "--trajectory-out",
        s(&null),
    ];
    run_ok(&args);
    run_ok(&[
        "process",
        s(&log),
        "-o",
        s(&out),
        "-q",
        "--octomap-out",
        s(&null),
    ]);
    assert!(is_char_device(&null), "the device was replaced");
    for args in [
        vec!["process", s(&log), "-o", s(&full), "-q"],
        vec![
            "process",
            s(&log),
            "-o",
            s(&out),
            "--trajectory-out",
            s(&full),
        ],
        vec!["process", s(&log), "-o", s(&out), "--octomap-out", s(&full)],
        vec!["process", s(&log), "-o", s(&out), "--map-out", s(&full_ply)],
    ] {
        let err = run_err(&args);
        assert!(
            err.contains("full") && err.contains("No space left"),
            "{args:?}: {err}"
        );
        assert!(is_char_device(&full), "the device was replaced");
    }
}

/// Whether the tests run as root (who may make device nodes).
fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status").is_ok_and(|status| {
        status
            .lines()
            .find(|l| l.starts_with("Uid:"))
            .is_some_and(|l| l.split_whitespace().nth(1) == Some("0"))
    })
}
