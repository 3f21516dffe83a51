//! Sliding windows: the evidence of the last N scans combined, on a grid centred on the
//! latest sensor position.

use std::collections::VecDeque;

use super::evidence::{HIT, MISS, ScanEvidence};
use super::{GridWindow, UNKNOWN};
use crate::grid::logodds::LogOdds;

/// The last scans' evidence, for windows of the given sizes.
#[derive(Debug, Clone)]
pub struct EvidenceWindows {
    sizes: Vec<usize>,
    history: VecDeque<ScanEvidence>,
}

impl EvidenceWindows {
    /// Windows of `sizes` scans (each at least 1).
    pub fn new(sizes: &[usize]) -> Self {
        let mut sizes: Vec<usize> = sizes.iter().copied().filter(|&n| n > 0).collect();
        sizes.sort_unstable();
        sizes.dedup();
        EvidenceWindows {
            sizes,
            history: VecDeque::new(),
        }
    }

    /// Adds the newest scan's evidence, forgetting what no window needs.
    pub fn push(&mut self, evidence: ScanEvidence) {
        self.history.push_front(evidence);
        self.history
            .truncate(self.sizes.last().copied().unwrap_or(0));
    }

    /// For each size N with at least N scans seen: N and the log-odds of the last N scans
    /// combined on `window` (hits and misses summed, then clamped).
    pub fn grids(&self, window: &GridWindow, logodds: &LogOdds) -> Vec<(usize, Vec<i8>)> {
        let mut hits = super::zeroed::<u16>(window.len());
        let mut misses = super::zeroed::<u16>(window.len());
        // A cell's value depends only on its two counts, each at most the longest window.
        let side = self.history.len() + 1;
        let mut values = vec![UNKNOWN; side * side];
        for h in 0..side {
            for m in (0..side).filter(|&m| h + m > 0) {
                values[h * side + m] =
                    LogOdds::to_cell(logodds.accumulate(0.0, h as u32, m as u32));
            }
        }
        let mut out = Vec::new();
        for (n, evidence) in self.history.iter().enumerate() {
            add_overlap(evidence, window, &mut hits, &mut misses);
            if self.sizes.contains(&(n + 1)) {
                let cells = hits
                    .iter()
                    .zip(&misses)
                    .map(|(&h, &m)| values[h as usize * side + m as usize])
                    .collect();
                out.push((n + 1, cells));
            }
        }
        out
    }
}

/// Counts `evidence`'s marks into the cells of `window` they overlap.
fn add_overlap(evidence: &ScanEvidence, window: &GridWindow, hits: &mut [u16], misses: &mut [u16]) {
    let src = &evidence.window;
    let i0 = src.origin.0.max(window.origin.0);
    let i1 = (src.origin.0 + src.width as i64).min(window.origin.0 + window.width as i64);
    let j0 = src.origin.1.max(window.origin.1);
    let j1 = (src.origin.1 + src.height as i64).min(window.origin.1 + window.height as i64);
    if i0 >= i1 || j0 >= j1 {
        return;
    }
    let run = (i1 - i0) as usize;
    for j in j0..j1 {
        let s = (j - src.origin.1) as usize * src.width + (i0 - src.origin.0) as usize;
        let d = (j - window.origin.1) as usize * window.width + (i0 - window.origin.0) as usize;
        for ((&m, h), x) in evidence.marks[s..s + run]
            .iter()
            .zip(&mut hits[d..d + run])
            .zip(&mut misses[d..d + run])
        {
            *h += (m == HIT) as u16;
            *x += (m == MISS) as u16;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::logodds::LogOddsParams;

    fn evidence(origin: (i64, i64), mark: u8) -> ScanEvidence {
        let window = GridWindow::spanning(origin, (origin.0 + 3, origin.1 + 3), 0.2);
        ScanEvidence {
            window,
            marks: vec![mark; 16],
        }
    }

    #[test]
    fn a_window_appears_from_its_nth_scan_and_combines_shifted_scans() {
        let lo = LogOdds::from(LogOddsParams::default());
        let mut windows = EvidenceWindows::new(&[2, 3]);
        windows.push(evidence((0, 0), HIT));
        let target = GridWindow::spanning((0, 0), (5, 5), 0.2);
        assert!(windows.grids(&target, &lo).is_empty());
        windows.push(evidence((2, 2), HIT));
        let grids = windows.grids(&target, &lo);
        assert_eq!(grids.len(), 1);
        let (n, cells) = &grids[0];
        assert_eq!(*n, 2);
        assert_eq!(
            cells[target.index((2, 2)).unwrap()],
            LogOdds::to_cell(lo.accumulate(0.0, 2, 0))
        );
        assert_eq!(cells[target.index((0, 0)).unwrap()], 70);
        assert_eq!(cells[target.index((5, 0)).unwrap()], UNKNOWN);
    }
}
