//! Chunks loaded ahead of the reader, in the order it will want them: on threads of their own
//! taking turns, each holding its next chunk ready, or on the reader's thread when asked for.

use std::sync::mpsc::{Receiver, sync_channel};
use std::thread::Scope;

/// `load(0)`, `load(1)`, … `load(count - 1)`, given in that order by [`next`](Self::next).
pub(super) struct InOrder<'scope, T> {
    /// Thread `k % turns.len()` loads item `k`.
    turns: Vec<Receiver<T>>,
    load: &'scope (dyn Fn(usize) -> T + Sync),
    next: usize,
    count: usize,
}

impl<'scope, T: Send + 'scope> InOrder<'scope, T> {
    /// Starts loading on `readers` threads of `scope` (none: each item is loaded by `next`).
    /// Each thread holds one loaded item until it is taken.
    pub fn start<'env>(
        scope: &'scope Scope<'scope, 'env>,
        count: usize,
        readers: usize,
        load: &'scope (dyn Fn(usize) -> T + Sync),
    ) -> Self {
        let readers = readers.min(count);
        let turns = (0..readers)
            .map(|first| {
                let (sender, turn) = sync_channel(0);
                scope.spawn(move || {
                    for k in (first..count).step_by(readers) {
                        if sender.send(load(k)).is_err() {
                            return; // the reader stopped
                        }
                    }
                });
                turn
            })
            .collect();
        InOrder {
            turns,
            load,
            next: 0,
            count,
        }
    }

    /// The next item, or `None` after the last.
    pub fn next(&mut self) -> Option<T> {
        if self.next == self.count {
            return None;
        }
        let k = self.next;
        self.next += 1;
        if self.turns.is_empty() {
            return Some((self.load)(k));
        }
        // A thread that hung up has panicked, which the scope passes on when it ends.
        self.turns[k % self.turns.len()].recv().ok()
    }
}

#[cfg(test)]
mod tests {
    use super::InOrder;

    #[test]
    fn items_come_in_order_with_any_number_of_readers() {
        let load = |k: usize| {
            // Later items are quicker, so that the threads finish out of turn.
            std::thread::sleep(std::time::Duration::from_millis((10 - k as u64 % 10) * 2));
            k * k
        };
        for readers in [0, 1, 2, 3, 40] {
            let got: Vec<usize> = std::thread::scope(|scope| {
                let mut items = InOrder::start(scope, 25, readers, &load);
                std::iter::from_fn(|| items.next()).collect()
            });
            let want: Vec<usize> = (0..25).map(|k| k * k).collect();
            assert_eq!(got, want, "{readers} readers");
        }
    }

    #[test]
    fn a_reader_that_stops_early_lets_the_threads_go() {
        let load = |k: usize| k;
        let first = std::thread::scope(|scope| {
            let mut items = InOrder::start(scope, 1000, 2, &load);
            items.next()
        });
        assert_eq!(first, Some(0));
    }
}
