//! `scanmap process A B … --out-dir DIR --jobs N`: a batch in parallel, each file's outcome
//! reported, one bad file not stopping the others.

mod common;

use common::*;

#[test]
fn a_batch_processes_every_good_log_reports_the_bad_one_and_fails() {
    let dir = tempfile::tempdir().unwrap();
    let mut logs = Vec::new();
    for (name, scans) in [("a", 4), ("b", 6)] {
        let seq = dir.path().join(format!("seq-{name}"));
        synth(&seq, scans, 8, 300);
        let log = dir.path().join(format!("{name}.mcap"));
        run_ok(&["convert", s(&seq), "-o", s(&log), "-q"]);
        logs.push(log);
    }
    let bad = dir.path().join("broken.mcap");
    std::fs::write(&bad, b"not a log").unwrap();
    let out = dir.path().join("out");
    let args = [
        "process",
        s(&logs[0]),
        s(&bad),
        s(&logs[1]),
        "--out-dir",
        s(&out),
        "--jobs",
        "2",
    ];
    let result = run(&args);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&result.stdout),
        String::from_utf8_lossy(&result.stderr),
    );
    assert_eq!(result.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("FAILED")
            && stderr.contains("broken.mcap")
            && stderr.contains("not an MCAP"),
        "{stderr}"
    );
    assert!(
        stdout.contains("2 of 3 logs processed") && stdout.contains("1 failed"),
        "{stdout}"
    );
    for (name, scans) in [("a", 4usize), ("b", 6)] {
        let processed = out.join(format!("{name}.mcap"));
        let clouds = messages(&processed)
            .iter()
            .filter(|m| m.0 == "/scanmap/points_world")
            .count();
        assert_eq!(clouds, scans, "{name}");
    }
    assert!(!out.join("broken.mcap").exists());

    // One at a time gives the same files.
    let serial = dir.path().join("serial");
    run_ok(&[
        "process",
        s(&logs[0]),
        s(&logs[1]),
        "--out-dir",
        s(&serial),
        "--jobs",
        "1",
        "-q",
    ]);
    for name in ["a.mcap", "b.mcap"] {
        assert!(
            std::fs::read(out.join(name)).unwrap() == std::fs::read(serial.join(name)).unwrap(),
            "{name} differs between --jobs 2 and --jobs 1"
        );
    }

    // The JSON report has one entry per input, in order.
    let json = run(&[
        "process",
        s(&logs[0]),
        s(&bad),
        "--out-dir",
        s(&dir.path().join("json")),
        "--json",
    ]);
    let report: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    let oks: Vec<bool> = report
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["ok"].as_bool().unwrap())
        .collect();
    assert_eq!(oks, [true, false]);
    assert!(report[1]["error"].as_str().unwrap().contains("not an MCAP"));
}

#[test]
fn a_batch_refuses_clashing_names_and_outputs_over_inputs_before_starting() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let seq = dir.path().join("seq");
    synth(&seq, 2, 4, 100);
    for d in [&a, &b] {
        run_ok(&["convert", s(&seq), "-o", s(&d.join("x.mcap")), "-q"]);
    }
    let out = dir.path().join("out");
    let err = run_err(&[
        "process",
        s(&a.join("x.mcap")),
        s(&b.join("x.mcap")),
        "--out-dir",
        s(&out),
    ]);
    assert!(err.contains("would both be written to"), "{err}");
    let err = run_err(&["process", s(&a.join("x.mcap")), "--out-dir", s(&a)]);
    assert!(err.contains("would replace it"), "{err}");
    let err = run_err(&[
        "process",
        s(&a.join("x.mcap")),
        s(&b.join("x.mcap")),
        "-o",
        "y.mcap",
    ]);
    assert!(err.contains("--out-dir"), "{err}");
}
