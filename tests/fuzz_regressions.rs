//! Every input the fuzz targets kept (`tools/fuzz/corpus/`) and every one that once crashed
//! one (`tools/fuzz/regressions/`), replayed through the same checks on stable Rust.

#[path = "../tools/fuzz/fuzz_targets/checks.rs"]
mod checks;

use std::path::Path;

fn replay(target: &str, check: fn(&[u8])) -> usize {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/fuzz");
    let mut n = 0;
    for kind in ["corpus", "regressions"] {
        let Ok(entries) = std::fs::read_dir(root.join(kind).join(target)) else {
            continue;
        };
        for entry in entries {
            let path = entry.unwrap().path();
            check(&std::fs::read(&path).unwrap());
            n += 1;
        }
    }
    n
}

#[test]
fn the_fuzz_corpora_and_past_crashes_replay_cleanly() {
    let mut total = 0;
    for (target, check) in [
        ("bin_reader", checks::bin_reader as fn(&[u8])),
        ("text_parsers", checks::text_parsers),
        ("cdr_decode", checks::cdr_decode),
        ("pointcloud_layout", checks::pointcloud_layout),
        ("mcap_ingest", checks::mcap_ingest),
    ] {
        total += replay(target, check);
    }
    assert!(total > 0, "no corpus in tools/fuzz");
}
