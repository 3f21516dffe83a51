//! The voxel map on a thread of its own. It needs no other stage's state, so it takes each
//! scan's points while this thread maps the grids; it only makes this thread wait when its
//! evicted voxels are due to be written. It receives the scans in order, as before, so its
//! output does not depend on timing.

use std::sync::mpsc::{Receiver, SyncSender, channel, sync_channel};
use std::thread::JoinHandle;

use crate::pointcloud::Point;
use crate::voxel::VoxelMap;

enum Job {
    /// A scan's world-frame points within `range` of `(x, y)`.
    Add {
        points: Vec<Point>,
        x: f64,
        y: f64,
        range: f64,
    },
    /// [`VoxelMap::evict_behind`].
    Evict {
        x: f64,
        y: f64,
        radius: f64,
        stale: u32,
    },
    /// [`VoxelMap::points`].
    Rest,
}

/// Jobs the map may have waiting.
const QUEUE: usize = 4;

/// A [`VoxelMap`] on its own thread.
pub(crate) struct VoxelWorker {
    jobs: Option<SyncSender<Job>>,
    results: Receiver<Vec<Point>>,
    spent: Receiver<Vec<Point>>,
    thread: Option<JoinHandle<()>>,
}

/// The voxel thread stopped (it panicked).
#[derive(Debug)]
pub(crate) struct Stopped;

impl VoxelWorker {
    /// Starts a map of `size`-metre voxels.
    pub(crate) fn new(size: f64) -> Self {
        // Bounded: a map slower than the scans holds the main thread back instead of queueing
        // their points without limit (`--map-every` can be large).
        let (jobs, inbox) = sync_channel::<Job>(QUEUE);
        let (results, outbox) = channel();
        let (spent, returned) = channel();
        let thread = std::thread::Builder::new()
            .name("voxels".into())
            .spawn(move || {
                let mut map = VoxelMap::new(size);
                for job in inbox {
                    let sent = match job {
                        Job::Add {
                            points,
                            x,
                            y,
                            range,
                        } => {
                            map.add_near(&points, x, y, range);
                            spent.send(points)
                        }
                        Job::Evict {
                            x,
                            y,
                            radius,
                            stale,
                        } => results.send(map.evict_behind(x, y, radius, stale)),
                        Job::Rest => results.send(map.points()),
                    };
                    if sent.is_err() {
                        return;
                    }
                }
            })
            .ok();
        VoxelWorker {
            jobs: Some(jobs),
            results: outbox,
            spent: returned,
            thread,
        }
    }

    fn send(&self, job: Job) -> Result<(), Stopped> {
        match (&self.jobs, &self.thread) {
            (Some(jobs), Some(_)) => jobs.send(job).map_err(|_| Stopped),
            _ => Err(Stopped),
        }
    }

    /// Adds a scan's points within `range` (horizontally) of `(x, y)`; returns at once unless
    /// the map is [`QUEUE`] jobs behind.
    pub(crate) fn add_near(
        &self,
        points: Vec<Point>,
        x: f64,
        y: f64,
        range: f64,
    ) -> Result<(), Stopped> {
        self.send(Job::Add {
            points,
            x,
            y,
            range,
        })
    }

    /// [`VoxelMap::evict_behind`], once the scans sent before are in.
    pub(crate) fn evict_behind(
        &self,
        x: f64,
        y: f64,
        radius: f64,
        stale: u32,
    ) -> Result<Vec<Point>, Stopped> {
        self.send(Job::Evict {
            x,
            y,
            radius,
            stale,
        })?;
        self.results.recv().map_err(|_| Stopped)
    }

    /// Asks for [`VoxelMap::points`] once the scans sent before are in; [`Self::points`]
    /// collects them, so that this thread can work in between.
    pub(crate) fn request_points(&self) -> Result<(), Stopped> {
        self.send(Job::Rest)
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
    fn the_worker_gives_what_the_map_gives() {
        let scans: Vec<Vec<Point>> = (0..5)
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
        let mut map = VoxelMap::new(0.5);
        let worker = VoxelWorker::new(0.5);
        let (mut direct, mut threaded) = (Vec::new(), Vec::new());
        for (s, points) in scans.iter().enumerate() {
            map.add_near(points, 10.0 * s as f64, 0.0, 30.0);
            worker
                .add_near(points.clone(), 10.0 * s as f64, 0.0, 30.0)
                .unwrap();
            direct.push(map.evict_behind(10.0 * s as f64, 0.0, 20.0, 1));
            threaded.push(worker.evict_behind(10.0 * s as f64, 0.0, 20.0, 1).unwrap());
        }
        assert!(
            direct.iter().any(|e| !e.is_empty()),
            "something was evicted"
        );
        assert_eq!(direct, threaded);
        worker.request_points().unwrap();
        assert_eq!(map.points(), worker.points().unwrap());
    }
}
