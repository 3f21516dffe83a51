//! Poses from scan matching ([`crate::odometry`]), and, with `--poses tf-init`, TF's motion
//! between scans as the guess it refines.

use std::time::Instant;

use super::prepare::Pending;
use super::tf_poses::TfPoses;
use crate::loops::{LoopCloser, LoopParams};
use crate::math::Isometry;
use crate::odometry::{Estimate, Odometry, OdometryParams, Skipped, Status};

/// The world frame of poses from odometry alone, after REP 105.
pub const ODOMETRY_FRAME: &str = "odom";

/// The world frame of poses from odometry corrected by loop closure, after REP 105: it
/// coincides with [`ODOMETRY_FRAME`] at the first scan.
pub const MAP_FRAME: &str = "map";

/// Scans of the start that a trial run of odometry registers before the real one begins:
/// the motion it settles on is what the real run's second scan is predicted from. From no motion at all,
/// the first fits fall short, and where the scene leaves the drive's direction loosely held
/// (a street of look-alike blocks) the prediction keeps the shortfall for many scans.
pub(super) const LOOKAHEAD: usize = 3;

/// Poses from odometry.
pub(super) struct OdometryPoses {
    odometry: Odometry,
    /// Whether the trial run over the start ran.
    looked_ahead: bool,
    /// Threads of the matching's own: on the shared pool, its work would queue behind the
    /// scans being registered and ray cast there, and each scan's pose is what every later
    /// scan waits for.
    pool: rayon::ThreadPool,
    /// The world frame: `--world-frame`, else [`ODOMETRY_FRAME`], or [`MAP_FRAME`] with loop
    /// closure (or TF's, with tf-init).
    pub world: String,
    /// With loop closure of odometry's own frame: [`ODOMETRY_FRAME`], below the world frame.
    pub odom_frame: Option<String>,
    /// Loop closure, fed every scan posed.
    pub loops: Option<LoopCloser>,
    /// With tf-init: TF, for the first pose and the motion guesses.
    pub tf: Option<TfPoses>,
    /// TF's pose of the last scan, with tf-init.
    last_tf: Option<Isometry>,
    /// The last scan's stamp and pose, for the twist.
    last: Option<(u64, Isometry)>,
    /// Scans that kept their prediction.
    pub predicted: usize,
    /// Scans with a direction the scene did not constrain.
    pub degenerate: usize,
    /// Seconds spent matching.
    pub seconds: f64,
}

/// A scan posed by odometry, with what its Odometry message needs.
#[derive(Debug, Clone)]
pub(super) struct Matched {
    pub estimate: Estimate,
    /// Linear (m/s) and angular (rad/s) velocity in the sensor frame, from the last scan.
    pub velocity: Option<([f64; 3], [f64; 3])>,
    /// A warning for the user, when the fit was bad or degenerate.
    pub warning: Option<String>,
}

impl OdometryPoses {
    /// Odometry in `world` (else [`ODOMETRY_FRAME`], or [`MAP_FRAME`] with `loops`); with `tf`,
    /// refining TF's motion.
    pub fn new(
        params: OdometryParams,
        world: Option<String>,
        tf: Option<TfPoses>,
        loops: Option<LoopParams>,
    ) -> Self {
        let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
        let closing = loops.is_some() && tf.is_none();
        let world =
            world.unwrap_or_else(|| if closing { MAP_FRAME } else { ODOMETRY_FRAME }.to_string());
        let odom_frame = (closing && world != ODOMETRY_FRAME).then(|| ODOMETRY_FRAME.to_string());
        OdometryPoses {
            odometry: Odometry::new(params),
            looked_ahead: false,
            pool: rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|i| format!("odometry-{i}"))
                .build()
                .expect("threads can be started"),
            world,
            odom_frame,
            loops: loops.map(LoopCloser::new),
            tf,
            last_tf: None,
            last: None,
            predicted: 0,
            degenerate: 0,
            seconds: 0.0,
        }
    }

    /// Whether scans are deskewed where they carry per-point times.
    pub fn deskews(&self) -> bool {
        self.odometry.params().deskew
    }

    /// How many clouds should wait before the first is posed, for the trial run at the start
    /// ([`LOOKAHEAD`] after the first); 0 once it ran, or with TF's motion as the guess.
    pub fn lookahead(&self) -> usize {
        if self.looked_ahead || self.tf.is_some() {
            0
        } else {
            LOOKAHEAD
        }
    }

    /// The trial run over the first clouds, waiting in order: registered on copies of their
    /// points, by an odometry of its own, thrown away but for its last motion. Scans deskewed
    /// by their point times get none: the first of them is deskewed again once the second is
    /// matched, and from a seeded motion that went wrong on a drive turning 6° a sweep (a known
    /// limit, docs/odometry.md).
    pub fn look_ahead<'c>(&mut self, clouds: impl Iterator<Item = &'c Pending> + Clone) {
        self.looked_ahead = true;
        if self.deskews() && clouds.clone().any(|c| !c.times.is_empty()) {
            return;
        }
        let started = Instant::now();
        let mut trial = Odometry::new(self.odometry.params().clone());
        let (mut points, mut times) = (Vec::new(), Vec::new());
        for cloud in clouds.take(LOOKAHEAD + 1) {
            points.clone_from(&cloud.points);
            times.clone_from(&cloud.times);
            let stamp_ns = cloud.stamp.to_nanos();
            let start = Isometry::identity();
            // A cloud odometry skips is skipped here as well; the next one goes on.
            let _ = self
                .pool
                .install(|| trial.register(&mut points, &times, stamp_ns, &start, None));
        }
        if let Some((motion, dt)) = trial.last_motion() {
            self.odometry.seed_motion(motion, dt);
        }
        self.seconds += started.elapsed().as_secs_f64();
    }

    /// Poses `cloud` (its points in the sensor frame): the scan matched to the map so far.
    pub fn pose(&mut self, cloud: &mut Pending) -> Result<Matched, Skipped> {
        let started = Instant::now();
        let stamp_ns = cloud.stamp.to_nanos();
        let from_tf = self.tf.as_ref().and_then(|tf| {
            let world = tf.world_name();
            tf.pose(world, &cloud.frame, stamp_ns).ok()
        });
        let start = from_tf.unwrap_or_else(Isometry::identity);
        let guess = match (self.last_tf, from_tf) {
            (Some(last), Some(now)) => Some(last.inverse() * now),
            _ => None,
        };
        let odometry = &mut self.odometry;
        let result = self.pool.install(|| {
            odometry.register(
                &mut cloud.points,
                &cloud.times,
                stamp_ns,
                &start,
                guess.as_ref(),
            )
        });
        self.seconds += started.elapsed().as_secs_f64();
        let mut estimate = result?;
        // What the map took of the scan; kept no further than loop closure.
        let map_points = std::mem::take(&mut estimate.map_points);
        if let Some(loops) = &mut self.loops {
            self.pool.install(|| loops.add(&estimate.pose, &map_points));
        }
        self.last_tf = from_tf;
        let at = format!("scan at {:.6} s", stamp_ns as f64 / 1e9);
        let mut warning = None;
        if let Status::Predicted(why) = &estimate.status {
            self.predicted += 1;
            warning = Some(format!(
                "{at}: scan matching failed ({why}); kept the predicted pose"
            ));
        } else if !estimate.degenerate.is_empty() {
            self.degenerate += 1;
            let axes: Vec<String> = estimate
                .degenerate
                .iter()
                .map(|a| {
                    // The axis either way round: the way its largest part is positive.
                    let a = if a.amax() == -a.min() { -a } else { *a };
                    let round = |v: f64| (v * 100.0).round() / 100.0 + 0.0;
                    format!("({:.2}, {:.2}, {:.2})", round(a.x), round(a.y), round(a.z))
                })
                .collect();
            warning = Some(format!(
                "{at}: the scene does not constrain the motion along {}; kept the prediction there",
                axes.join(" and ")
            ));
        }
        let velocity = self.last.and_then(|(last_stamp, last_pose)| {
            let dt = stamp_ns.saturating_sub(last_stamp) as f64 * 1e-9;
            (dt > 0.0).then(|| {
                let delta = last_pose.inverse() * estimate.pose;
                let v = delta.translation.vector / dt;
                let w = delta.rotation.scaled_axis() / dt;
                ([v.x, v.y, v.z], [w.x, w.y, w.z])
            })
        });
        self.last = Some((stamp_ns, estimate.pose));
        Ok(Matched {
            estimate,
            velocity,
            warning,
        })
    }
}
