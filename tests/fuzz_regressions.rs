//! Every input the fuzz targets kept (`tools/fuzz/corpus/`) and every one that once crashed
//! one (`tools/fuzz/regressions/`), replayed through the same checks on stable Rust. The
//! checks assert properties, not only the absence of a panic: the parsers accept exactly the
//! well-formed files, decoded messages encode back to bytes that decode to the same message,
//! and `process` either writes a complete log or leaves nothing.

#[path = "../tools/fuzz/fuzz_targets/checks.rs"]
mod checks;

use std::path::Path;

/// A fuzz target's name and its check.
type Target = (&'static str, fn(&[u8]));

const TARGETS: [Target; 7] = [
    ("bin_reader", checks::bin_reader),
    ("text_parsers", checks::text_parsers),
    ("cdr_decode", checks::cdr_decode),
    ("pointcloud_layout", checks::pointcloud_layout),
    ("mcap_ingest", checks::mcap_ingest),
    ("cloud_files", checks::cloud_files),
    ("log_forms", checks::log_forms),
];

fn fuzz_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/fuzz")
}

/// Runs `check` on every file of `dir` (none if it does not exist); returns how many.
fn replay(dir: &Path, check: fn(&[u8])) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut n = 0;
    for entry in entries {
        let path = entry.unwrap().path();
        check(&std::fs::read(&path).unwrap());
        n += 1;
    }
    n
}

#[test]
fn every_targets_corpus_replays_with_its_properties_holding() {
    for (target, check) in TARGETS {
        let n = replay(&fuzz_dir().join("corpus").join(target), check);
        assert!(n > 0, "no corpus for {target} in tools/fuzz/corpus");
    }
}

#[test]
fn past_crashes_replay_cleanly() {
    let regressions = fuzz_dir().join("regressions");
    assert!(
        regressions.join("README.md").is_file(),
        "{} is missing",
        regressions.display()
    );
    for (target, check) in TARGETS {
        replay(&regressions.join(target), check);
    }
}
