//! Helpers shared by the integration tests: the binary, synthetic sequences, the shared KITTI
//! excerpt and the third-party Python readers.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fresh, empty folder for a fixture that a test binary builds once and keeps in a static.
///
/// A `TempDir` in a static is never dropped, so it would leave its files in `/tmp` after every
/// run. This folder lives under Cargo's per-target scratch space instead, at a fixed path that
/// the next run empties first: at most one copy exists, and `cargo clean` removes it.
pub fn fixture_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The `scanmap` binary under test.
pub fn scanmap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scanmap"))
}

/// Runs `scanmap ARGS…` and returns its output.
pub fn run(args: &[&str]) -> Output {
    scanmap().args(args).output().expect("scanmap runs")
}

/// Runs `scanmap ARGS…`, which must succeed; returns stdout.
pub fn run_ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "scanmap {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Runs `scanmap ARGS…`, which must fail with a non-zero status; returns stderr.
pub fn run_err(args: &[&str]) -> String {
    let out = run(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        !out.status.success(),
        "scanmap {args:?} succeeded; stderr:\n{stderr}"
    );
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

/// A small synthetic sequence in `dir`: `scans` scans of `beams` × `steps` rays.
pub fn synth(dir: &Path, scans: usize, beams: usize, steps: usize) {
    run_ok(&[
        "synth",
        dir.to_str().unwrap(),
        "--scans",
        &scans.to_string(),
        "--beams",
        &beams.to_string(),
        "--azimuth-steps",
        &steps.to_string(),
        "--quiet",
    ]);
}

/// A synthetic sequence in `dir/seq` (see [`synth`]) converted to `dir/NAME.mcap` with
/// `convert -q` and `args`; returns both.
pub fn converted(
    dir: &Path,
    name: &str,
    shape: (usize, usize, usize),
    args: &[&str],
) -> (PathBuf, PathBuf) {
    let seq = dir.join("seq");
    synth(&seq, shape.0, shape.1, shape.2);
    let log = dir.join(format!("{name}.mcap"));
    let mut all = vec!["convert", s(&seq), "-o", s(&log), "-q"];
    all.extend(args);
    run_ok(&all);
    (seq, log)
}

/// Path as `&str`.
pub fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// The shared real KITTI excerpt (sequence 00, frames 0–5), if this machine has it (see
/// [`skip`]).
pub fn kitti_sample() -> Option<PathBuf> {
    let dir = std::env::var_os("SCANMAP_KITTI_SAMPLE")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/kitti-00-sample")
        });
    if dir.join("sequences/00/velodyne").is_dir() {
        Some(dir)
    } else {
        skip(format!(
            "no KITTI excerpt at {} (set SCANMAP_KITTI_SAMPLE)",
            dir.display()
        ))
    }
}

/// A test that cannot run here: skipped with a message on a developer's machine, a failure
/// under CI (`CI` set), where everything a test needs is installed.
pub fn skip<T>(message: String) -> Option<T> {
    if std::env::var_os("CI").is_some() {
        panic!("{message} (CI is set, so this fails instead of skipping)");
    }
    eprintln!("skipped: {message}");
    None
}

/// The shared ROS 2 reference folder, if this machine has it.
pub fn shared_ros2() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/ros2");
    if dir.is_dir() {
        Some(dir)
    } else {
        skip(format!("no {}", dir.display()))
    }
}

/// The Python with the third-party readers (`mcap`, `mcap-ros2-support`, `rerun-sdk`):
/// `$SCANMAP_PYTHON`, else the repo's `.venv`. Missing, the test is skipped, except under CI
/// (see [`skip`]): CI installs them with `tools/test`.
pub fn python() -> Option<PathBuf> {
    let candidate = std::env::var_os("SCANMAP_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"));
    let usable = Command::new(&candidate)
        .args(["-c", "import mcap, mcap_ros2, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if usable {
        return Some(candidate);
    }
    skip(format!(
        "no Python with mcap, mcap-ros2-support and numpy at {} (run tools/test, or set SCANMAP_PYTHON)",
        candidate.display()
    ))
}

/// The `rerun` CLI beside [`python`].
pub fn rerun_cli(python: &Path) -> PathBuf {
    python.with_file_name("rerun")
}

/// Runs the `rerun` CLI beside [`python`] with `args`; it must succeed (`what` names the
/// run in the failure).
pub fn run_rerun(python: &Path, args: &[&str], what: &str) {
    let run = std::process::Command::new(rerun_cli(python))
        .args(args)
        .env("RERUN_ANALYTICS", "0")
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// Asserts that `rerun rrd verify` finds the recording at `rrd` sound.
pub fn assert_rrd_verifies(python: &Path, rrd: &Path) {
    run_rerun(
        python,
        &["rrd", "verify", s(rrd)],
        &rrd.display().to_string(),
    );
}

/// Runs a script of `tests/python/` with `python`; it must succeed. Returns stdout.
pub fn run_python(python: &Path, script: &str, args: &[&str]) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/python")
        .join(script);
    let out = Command::new(python)
        .arg(&path)
        .args(args)
        .env("RERUN_ANALYTICS", "0")
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{script} {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// What `rrd_rows.py` reads of the recording at `rrd` with the `rerun` CLI beside `python`:
/// its rows per "entity Archetype:component", static rows, blueprint and timelines.
pub fn rrd_rows(python: &Path, rrd: &Path) -> serde_json::Value {
    let rerun = rerun_cli(python);
    let out = run_python(python, "rrd_rows.py", &[s(rrd), s(&rerun)]);
    serde_json::from_str(&out).unwrap()
}

/// A message of a log: topic, log time, publish time, bytes.
pub type LogMessage = (String, u64, u64, Vec<u8>);

/// Every message of a log, in file order.
pub fn messages(log: &Path) -> Vec<LogMessage> {
    let bytes = std::fs::read(log).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (
                m.channel.topic.clone(),
                m.log_time,
                m.publish_time,
                m.data.into_owned(),
            )
        })
        .collect()
}
