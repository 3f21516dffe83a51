//! Reading a log alone, for `tools/bench`: every message of each log given, in log-time order,
//! through the reader `process` uses (MCAP, ROS 1 bag or ROS 2 bag), with nothing done to
//! them but counting. Prints a JSON line per log (messages, bytes, seconds).
//!
//! ```sh
//! cargo bench --bench read -- LOG...
//! ```
//!
//! Without arguments (as `cargo test --all-targets` runs it), it writes a small MCAP log and
//! fails unless it reads back every message.

use std::time::Instant;

use scanmap::mcap_io::{LogEvent, LogWriter, WriterParams};
use scanmap::ros2::TFMessage;
use scanmap::source::Source;

/// Messages and bytes of every message of the log at `path`, and the seconds it took.
fn read(path: &std::path::Path) -> (u64, u64, f64) {
    let started = Instant::now();
    let source = Source::open(path, true).expect("a readable log");
    let (mut messages, mut bytes) = (0u64, 0u64);
    source
        .for_each_read_ahead_of(None, 1, |event| {
            if let LogEvent::Message(m) = event {
                messages += 1;
                bytes += m.data.len() as u64;
            }
            Ok(())
        })
        .expect("a sound log");
    (messages, bytes, started.elapsed().as_secs_f64())
}

fn main() {
    let logs: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if logs.is_empty() {
        return check_on_a_small_log();
    }
    for log in logs {
        let (messages, bytes, seconds) = read(log.as_ref());
        println!(
            "{}",
            serde_json::json!({"log": log, "messages": messages, "bytes": bytes, "seconds": seconds})
        );
    }
}

fn check_on_a_small_log() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join("small.mcap");
    let mut log = LogWriter::create(&path, &WriterParams::default()).expect("a log");
    let channel = log.add_channel::<TFMessage>("/tf").expect("a channel");
    for k in 0..100 {
        log.write_message(channel, k * 1_000_000, &TFMessage::default())
            .expect("a message");
    }
    log.finish().expect("a finished log");
    let (messages, _, _) = read(&path);
    assert_eq!(messages, 100);
}
