//! The `--help` of each command that reads logs names every log form docs/inputs.md lists, so
//! that the next form added to the reader and the doc is not left out of the help.

mod common;

use common::*;

/// The names of the log forms: for each `###` heading under "## Logs" in docs/inputs.md, its
/// text before the first `,`, `:` or `(` ("MCAP", "ROS 1 bag", …) and its backticked terms
/// (`.bag`, `metadata.yaml`, …).
fn log_forms() -> Vec<String> {
    let doc =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/inputs.md")).unwrap();
    let logs = doc.split("\n## Logs").nth(1).expect("a Logs section");
    let logs = logs.split("\n## ").next().unwrap();
    let mut names = Vec::new();
    for heading in logs.lines().filter_map(|l| l.strip_prefix("### ")) {
        if heading == "Limits" {
            continue;
        }
        let lead = heading.split([',', ':', '(']).next().unwrap().trim();
        names.push(lead.to_string());
        names.extend(heading.split('`').skip(1).step_by(2).map(str::to_string));
    }
    names
}

#[test]
fn the_help_of_process_view_and_info_names_every_log_form_the_doc_lists() {
    let forms = log_forms();
    assert!(forms.len() >= 6, "{forms:?}");
    for command in ["process", "view", "info"] {
        let help = run_ok(&[command, "--help"]);
        let help = help.split_whitespace().collect::<Vec<_>>().join(" ");
        for form in &forms {
            assert!(
                help.contains(form.as_str()),
                "{command} --help does not name {form:?}:\n{help}"
            );
        }
        assert!(!help.contains("ROS 2 log"), "{command} --help: {help}");
    }
}
