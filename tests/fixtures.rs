//! The committed fixtures in `data/` are exactly what `tools/make-fixtures` makes: the
//! generator and the converter are deterministic, and a change to either shows up here.

mod common;

use std::path::Path;

use common::*;

fn data() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/data"))
}

fn assert_same_tree(a: &Path, b: &Path) {
    let mut names: Vec<_> = std::fs::read_dir(a)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    let mut other: Vec<_> = std::fs::read_dir(b)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    other.sort();
    assert_eq!(names, other, "{} vs {}", a.display(), b.display());
    for name in names {
        let (x, y) = (a.join(&name), b.join(&name));
        if x.is_dir() {
            assert_same_tree(&x, &y);
        } else {
            assert!(
                std::fs::read(&x).unwrap() == std::fs::read(&y).unwrap(),
                "{} differs",
                x.display()
            );
        }
    }
}

#[test]
fn the_tiny_sequence_is_what_the_generator_makes() {
    let dir = tempfile::tempdir().unwrap();
    let fresh = dir.path().join("tiny");
    run_ok(&[
        "synth",
        s(&fresh),
        "--scans",
        "3",
        "--beams",
        "8",
        "--azimuth-steps",
        "90",
        "--seed",
        "7",
        "-q",
    ]);
    assert_same_tree(&data().join("tiny"), &fresh);
}

#[test]
fn the_tiny_log_is_what_convert_makes_of_the_tiny_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let fresh = dir.path().join("tiny.mcap");
    run_ok(&["convert", s(&data().join("tiny")), "-o", s(&fresh), "-q"]);
    assert!(std::fs::read(&fresh).unwrap() == std::fs::read(data().join("tiny.mcap")).unwrap());
}
