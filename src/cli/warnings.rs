//! Warnings as the command line prints them. A log whose clouds all miss a pose gives one
//! warning a cloud, thousands on a long drive: each kind of warning (its text without its
//! numbers) is printed the first few times, then counted, and the count is told at the end.
//! `--json` lists every warning.

use std::collections::HashMap;

/// How many warnings of one kind are printed.
pub const SHOWN: usize = 5;

/// What has been printed so far, by kind.
#[derive(Debug, Default)]
pub struct Warnings {
    seen: HashMap<String, usize>,
    hidden: usize,
}

impl Warnings {
    /// The lines to print for `warning` (with `label` before each): none once its kind has
    /// been printed [`SHOWN`] times.
    pub fn lines(&mut self, label: &str, warning: &str) -> Vec<String> {
        let kind: String = warning.chars().filter(|c| !c.is_ascii_digit()).collect();
        let seen = self.seen.entry(kind).or_insert(0);
        *seen += 1;
        match *seen {
            n if n < SHOWN => vec![format!("{label}warning: {warning}")],
            SHOWN => vec![
                format!("{label}warning: {warning}"),
                format!("{label}warning: (more warnings like this one are counted, not shown)"),
            ],
            _ => {
                self.hidden += 1;
                Vec::new()
            }
        }
    }

    /// The line telling how many were not printed, if any were not; `listed` if the run
    /// succeeded, so that its `--json` summary has them.
    pub fn finish(&self, label: &str, listed: bool) -> Option<String> {
        let json = if listed {
            " (--json lists them all)"
        } else {
            ""
        };
        (self.hidden > 0)
            .then(|| format!("{label}warning: {} more were not shown{json}", self.hidden))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_is_shown_a_few_times_then_counted() {
        let mut w = Warnings::default();
        let mut printed = Vec::new();
        for k in 0..12 {
            let skipped = format!("/points at log time {k}00: skipped: no pose at 0.{k} s");
            printed.extend(w.lines("a.mcap: ", &skipped));
            if k == 7 {
                printed.extend(w.lines("a.mcap: ", "chunk at byte offset 12: damaged"));
            }
        }
        assert_eq!(printed.len(), SHOWN + 1 + 1, "{printed:#?}");
        assert!(printed[0].starts_with("a.mcap: warning: /points at log time 000: skipped"));
        assert!(printed[SHOWN].contains("counted, not shown"));
        assert_eq!(
            printed[SHOWN + 1],
            "a.mcap: warning: chunk at byte offset 12: damaged"
        );
        assert_eq!(
            w.finish("a.mcap: ", true).as_deref(),
            Some("a.mcap: warning: 7 more were not shown (--json lists them all)")
        );
        assert_eq!(
            w.finish("", false).as_deref(),
            Some("warning: 7 more were not shown")
        );
        assert_eq!(Warnings::default().finish("", true), None);
    }
}
