//! The voxel map on a thread of its own. It needs no other stage's state, so the thread pool
//! hands it each scan's points as soon as it has registered them, and it evicts what is left
//! behind every `every` scans by itself; the main thread only waits when an eviction's voxels
//! are due to be written and the map has not got that far. It takes the scans in order,
//! whatever order they arrive in, so its output does not depend on timing.

use std::collections::BTreeMap;
use std::sync::mpsc::{Receiver, Sender, SyncSender, channel, sync_channel};
use std::thread::JoinHandle;

use crate::pointcloud::Point;
use crate::voxel::VoxelMap;

enum Job {
    /// Scan `scan` (counted from 1)'s world-frame points, taken from `(x, y)`.
    Add {
        scan: usize,
        points: Vec<Point>,
        x: f64,
        y: f64,
    },
    /// [`VoxelMap::points`], once scans `1..=after` are in (and before any later one).
    Rest { after: usize },
}

/// Jobs the map may have waiting.
const QUEUE: usize = 4;

/// How the voxel cloud is made: returns within `range` (horizontally) of the sensor enter it;
/// after every `every`-th scan, the voxels more than `range` from it and not seen in the last
/// `every` scans are evicted.
#[derive(Debug, Clone, Copy)]
pub(crate) struct VoxelParams {
    pub(crate) size: f64,
    pub(crate) range: f64,
    pub(crate) every: usize,
}

impl VoxelParams {
    /// Whether the map evicts after its `scan`-th scan (counted from 1).
    pub(crate) fn evicts_after(&self, scan: usize) -> bool {
        scan.is_multiple_of(self.every.max(1))
    }
}

/// A [`VoxelMap`] on its own thread.
pub(crate) struct VoxelWorker {
    params: VoxelParams,
    jobs: Option<SyncSender<Job>>,
    results: Receiver<Vec<Point>>,
    spent: Receiver<Vec<Point>>,
    thread: Option<JoinHandle<()>>,
}

/// Hands scans to a [`VoxelWorker`] from any thread.
#[derive(Clone)]
pub(crate) struct VoxelFeed {
    jobs: Option<SyncSender<Job>>,
}

/// The voxel thread stopped (it panicked).
#[derive(Debug)]
pub(crate) struct Stopped;

/// The map's side: takes the scans in order, evicts after every `every`-th, and answers.
fn serve(
    params: VoxelParams,
    inbox: Receiver<Job>,
    results: Sender<Vec<Point>>,
    spent: Sender<Vec<Point>>,
) {
    let mut map = VoxelMap::new(params.size);
    let mut early = BTreeMap::new();
    let mut next = 1;
    let mut rest_after = None;
    for job in inbox {
        match job {
            Job::Add { scan, points, x, y } => {
                early.insert(scan, (points, x, y));
            }
            Job::Rest { after } => rest_after = Some(after),
        }
        loop {
            if rest_after.is_some_and(|after| next > after) {
                rest_after = None;
                if results.send(map.points()).is_err() {
                    return;
                }
            }
            let Some((points, x, y)) = early.remove(&next) else {
                break;
            };
            map.add_near(&points, x, y, params.range);
            let _ = spent.send(points);
            if params.evicts_after(next) {
                let behind = map.evict_behind(x, y, params.range, params.every as u32);
                if results.send(behind).is_err() {
                    return;
                }
            }
            next += 1;
        }
    }
}

impl VoxelWorker {
    /// Starts a map.
    pub(crate) fn new(params: VoxelParams) -> Self {
        // Bounded: a map slower than the scans holds the pool back instead of queueing their
        // points without limit (`--map-every` can be large).
        let (jobs, inbox) = sync_channel::<Job>(QUEUE);
        let (results, outbox) = channel();
        let (spent, returned) = channel();
        let thread = std::thread::Builder::new()
            .name("voxels".into())
            .spawn(move || serve(params, inbox, results, spent))
            .ok();
        VoxelWorker {
            params,
            jobs: thread.is_some().then_some(jobs),
            results: outbox,
            spent: returned,
            thread,
        }
    }

    /// A handle that adds scans from another thread.
    pub(crate) fn feed(&self) -> VoxelFeed {
        VoxelFeed {
            jobs: self.jobs.clone(),
        }
    }

    /// Whether the map evicts after its `scan`-th scan: [`Self::evicted`] then has voxels.
    pub(crate) fn evicts_after(&self, scan: usize) -> bool {
        self.params.evicts_after(scan)
    }

    /// The voxels evicted after the next `every`-th scan, once the map has taken it in.
    pub(crate) fn evicted(&self) -> Result<Vec<Point>, Stopped> {
        self.results.recv().map_err(|_| Stopped)
    }

    /// Asks for [`VoxelMap::points`] as they are once scans `1..=after` are in, whether or
    /// not they have been sent yet; [`Self::points`] collects them, after the evictions up to
    /// scan `after`, so that this thread can work in between.
    pub(crate) fn request_points(&self, after: usize) -> Result<(), Stopped> {
        match &self.jobs {
            Some(jobs) => jobs.send(Job::Rest { after }).map_err(|_| Stopped),
            None => Err(Stopped),
        }
    }

    /// The points asked for by [`Self::request_points`].
    pub(crate) fn points(&self) -> Result<Vec<Point>, Stopped> {
        self.results.recv().map_err(|_| Stopped)
    }

    /// A point buffer the map is done with, if one is back.
    pub(crate) fn spent(&self) -> Option<Vec<Point>> {
        self.spent.try_recv().ok()
    }
}

impl VoxelFeed {
    /// Adds scan `scan` (counted from 1: every scan once, in any order)'s points, taken from
    /// `(x, y)`; returns at once unless the map is [`QUEUE`] jobs behind. A map that stopped
    /// drops them: the main thread learns it when it next asks for voxels.
    pub(crate) fn add(&self, scan: usize, points: Vec<Point>, x: f64, y: f64) {
        if let Some(jobs) = &self.jobs {
            let _ = jobs.send(Job::Add { scan, points, x, y });
        }
    }
}

impl Drop for VoxelWorker {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_worker_gives_what_the_map_gives_whatever_order_the_scans_come_in() {
        let scans: Vec<Vec<Point>> = (0..12)
            .map(|s| {
                (0..200)
                    .map(|i| {
                        [
                            (i + 37 * s) as f32 * 0.37,
                            (i % 13) as f32,
                            0.1 * s as f32,
                            1.0,
                        ]
                    })
                    .collect()
            })
            .collect();
        let at = |s: usize| 10.0 * s as f64;
        let params = VoxelParams {
            size: 0.5,
            range: 20.0,
            every: 3,
        };
        let mut map = VoxelMap::new(0.5);
        let mut direct = Vec::new();
        for (s, points) in scans.iter().enumerate() {
            map.add_near(points, at(s), 0.0, 20.0);
            if (s + 1) % 3 == 0 {
                direct.push(map.evict_behind(at(s), 0.0, 20.0, 3));
            }
        }
        assert!(
            direct.iter().filter(|e| !e.is_empty()).count() > 1,
            "something was evicted"
        );

        let worker = VoxelWorker::new(params);
        // Asked for before any scan is in: answered once all are.
        worker.request_points(scans.len()).unwrap();
        // Each scan from a thread of its own, the later ones started first.
        std::thread::scope(|scope| {
            for s in (0..scans.len()).rev() {
                let (feed, points) = (worker.feed(), scans[s].clone());
                scope.spawn(move || feed.add(s + 1, points, at(s), 0.0));
            }
        });
        let threaded: Vec<_> = (0..direct.len())
            .map(|_| worker.evicted().unwrap())
            .collect();
        assert_eq!(direct, threaded);
        assert_eq!(map.points(), worker.points().unwrap());
    }
}
