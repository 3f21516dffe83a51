//! LiDAR odometry: each scan's pose from matching it against a local map of the scans before
//! it, so that a log of bare scans can be mapped. The design follows the KISS-ICP paper
//! (Vizzo et al., RA-L 2023); the code is this project's own.
//!
//! A scan goes through, in order:
//! 1. the range filter ([`OdometryParams::min_range`], [`OdometryParams::max_range`]);
//! 2. deskewing, when its points carry their capture times ([`deskew`]);
//! 3. two voxel downsamplings ([`downsample`]): a finer set for the map, a coarser one to match;
//! 4. the prediction: the last motion, scaled to the time since the last scan ([`motion`]);
//! 5. ICP against the local map ([`icp`]), with the threshold adapted to how far predictions
//!    were off;
//! 6. a check of the fit. A bad one is retried from turned guesses; if none is good, the scan
//!    keeps its prediction. Directions the scene does not constrain ([`degeneracy`]) keep the
//!    prediction too;
//! 7. the local map takes the scan in ([`local_map`]) and forgets what is out of range.

pub mod degeneracy;
pub mod deskew;
pub mod downsample;
pub mod icp;
pub mod local_map;
pub mod motion;
mod start;

use std::collections::VecDeque;

use crate::math::{Isometry, UnitQuaternion, Vector3};
use crate::pointcloud::Point;
use icp::{Fit, IcpLimits};
use local_map::LocalMap;
use motion::AdaptiveThreshold;

/// How scans are matched. The defaults suit car-mounted 32- to 128-beam LiDARs and hand-held
/// ones alike; indoors, a smaller [`voxel`](Self::voxel) and [`max_range`](Self::max_range)
/// help.
#[derive(Debug, Clone)]
pub struct OdometryParams {
    /// The local map's voxel size in metres. Scans are thinned to the first point per half a
    /// voxel for the map, and per 1.5 voxels for matching. Default 1.0.
    pub voxel: f64,
    /// Returns farther than this many metres from the sensor are dropped, and the local map
    /// keeps only voxels this close to the sensor. Default 100.
    pub max_range: f64,
    /// Returns closer than this many metres are dropped: the platform and its operator.
    /// Default 0.5.
    pub min_range: f64,
    /// Points a map voxel holds at most; a point closer than `voxel / √max_points_per_voxel`
    /// to one it holds is not added. Default 20.
    pub max_points_per_voxel: usize,
    /// The threshold scale σ, in metres, until a scan has moved: correspondences are accepted
    /// within 3σ and the robust kernel's scale is σ/3. Default 2.0.
    pub initial_threshold: f64,
    /// Scans that moved less than this many metres leave σ as it is. Default 0.1.
    pub min_motion: f64,
    /// ICP iterations at most. Default 500.
    pub max_iterations: usize,
    /// ICP stops once a step's twist is shorter than this. Default 1e-4.
    pub convergence: f64,
    /// A fit is bad when fewer than this share of the matched points found a correspondence.
    /// Default 0.3.
    pub min_matched_share: f64,
    /// A fit is weak when fewer than this share of the matched points lie within half a voxel
    /// of their map point: the turned guesses are then tried too, and the fit with the most
    /// such points kept. Default 0.5.
    pub min_close_share: f64,
    /// A fit is bad when its residual exceeds this many times the median of the last 20 good
    /// fits'. Default 3.
    pub max_residual_ratio: f64,
    /// A scan with fewer points to match than this, after filtering and thinning, is
    /// skipped. Default 30.
    pub min_points: usize,
    /// Turns (yaw, in degrees) tried beside the prediction when its fit is bad. Default ±15°
    /// to ±90° in steps of 15°.
    pub turn_guesses_deg: Vec<f64>,
    /// A direction that fewer than this share of the surfaces under a scan face is not
    /// constrained by it: the estimate keeps the prediction along it. Default 0.01.
    pub degenerate_share: f64,
    /// Whether points are deskewed when the cloud carries per-point times. Default true.
    pub deskew: bool,
}

impl Default for OdometryParams {
    fn default() -> Self {
        OdometryParams {
            voxel: 1.0,
            max_range: 100.0,
            min_range: 0.5,
            max_points_per_voxel: 20,
            initial_threshold: 2.0,
            min_motion: 0.1,
            max_iterations: 500,
            convergence: 1e-4,
            min_matched_share: 0.3,
            min_close_share: 0.5,
            max_residual_ratio: 3.0,
            min_points: 30,
            turn_guesses_deg: [15.0, 30.0, 45.0, 60.0, 75.0, 90.0]
                .iter()
                .flat_map(|d| [*d, -*d])
                .collect(),
            degenerate_share: 0.01,
            deskew: true,
        }
    }
}

/// Why a fit was judged bad.
#[derive(Debug, Clone, PartialEq)]
pub enum BadFit {
    /// Too few points found a correspondence.
    FewMatches {
        /// Points matched.
        matched: usize,
        /// Points tried.
        of: usize,
    },
    /// ICP did not converge.
    NoConvergence {
        /// Iterations run.
        iterations: usize,
    },
    /// The residual is far above the recent ones.
    Residual {
        /// This fit's RMS residual, metres.
        rms: f64,
        /// The recent fits' median, metres.
        usual: f64,
    },
}

impl std::fmt::Display for BadFit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BadFit::FewMatches { matched, of } => {
                write!(f, "only {matched} of {of} points matched the map")
            }
            BadFit::NoConvergence { iterations } => {
                write!(f, "no convergence in {iterations} iterations")
            }
            BadFit::Residual { rms, usual } => {
                write!(f, "residual {:.3} m against the usual {:.3} m", rms, usual)
            }
        }
    }
}

/// How a scan's pose was found.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// The first scan: it starts the map at the given pose.
    First,
    /// Matched from the prediction.
    Matched,
    /// The prediction's fit was bad; a guess turned by this many degrees fitted.
    Turned(f64),
    /// No fit was good: the pose is the prediction.
    Predicted(BadFit),
}

/// A scan's estimate.
#[derive(Debug, Clone)]
pub struct Estimate {
    /// `world_from_sensor` at the scan's stamp.
    pub pose: Isometry,
    /// How it was found.
    pub status: Status,
    /// Unit directions along which the scene did not constrain the fit, and the prediction
    /// was kept.
    pub degenerate: Vec<Vector3<f64>>,
    /// Points matched against the map, after filtering and thinning.
    pub source_points: usize,
    /// The fit's RMS residual in metres (0 for the first scan and predictions).
    pub rms: f64,
    /// ICP iterations run for the scan, every guess tried counted.
    pub iterations: usize,
    /// The correspondence threshold used, metres.
    pub threshold: f64,
    /// The fit's covariance, row-major, x y z then rotations about X Y Z (the ROS order), in
    /// the world frame; `None` for the first scan and predictions.
    pub covariance: Option<[f64; 36]>,
    /// The motion and its seconds the scan's points were deskewed by, in place, if they were:
    /// [`deskew::deskew`] by it turns the points as they came into those registered.
    pub deskewed_by: Option<(Isometry, f64)>,
    /// The scan's points as the map took them in (range-filtered, deskewed, thinned to the
    /// first per half voxel), in the sensor frame: what loop closure keeps of it.
    pub map_points: Vec<Vector3<f64>>,
}

/// Why a scan was not used.
#[derive(Debug, Clone, PartialEq)]
pub enum Skipped {
    /// Too few points after filtering and thinning.
    TooFewPoints {
        /// Points left.
        kept: usize,
        /// Points needed.
        needed: usize,
    },
}

impl std::fmt::Display for Skipped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Skipped::TooFewPoints { kept, needed } => write!(
                f,
                "{kept} points left after the range filter and thinning, fewer than {needed}"
            ),
        }
    }
}

/// Sensor-frame points in f64.
type Points = Vec<Vector3<f64>>;

/// The fits the residual check compares against.
const RECENT: usize = 20;

/// How many times a deskewed scan is deskewed again by its own estimate and matched again.
const DESKEW_PASSES: usize = 2;

/// The odometry's state: the local map, the last pose and motion, and the threshold.
#[derive(Debug, Clone)]
pub struct Odometry {
    params: OdometryParams,
    map: LocalMap,
    threshold: AdaptiveThreshold,
    /// The last scan's stamp (ns) and pose.
    last: Option<(u64, Isometry)>,
    /// The motion from the scan before the last to the last, and the seconds it took.
    motion: Option<(Isometry, f64)>,
    /// The motion was seeded, not measured: the second scan's prediction error is not counted.
    seeded: bool,
    recent_rms: VecDeque<f64>,
    /// The first scan's points and times as they came, until the motion that deskews it is
    /// known (at the second scan).
    first_raw: Option<(Vec<Point>, Vec<f32>)>,
    thinning: downsample::Thinning,
    raw: Vec<Point>,
}

impl Odometry {
    /// A fresh odometry.
    pub fn new(params: OdometryParams) -> Self {
        Odometry {
            map: LocalMap::new(params.voxel, params.max_points_per_voxel),
            threshold: AdaptiveThreshold::new(
                params.initial_threshold,
                params.min_motion,
                params.max_range,
            ),
            params,
            last: None,
            motion: None,
            seeded: false,
            recent_rms: VecDeque::with_capacity(RECENT),
            first_raw: None,
            thinning: downsample::Thinning::default(),
            raw: Vec::new(),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &OdometryParams {
        &self.params
    }

    /// Poses one scan of sensor-frame `points` taken at `stamp_ns`, and adds it to the map.
    ///
    /// `times`, if not empty, holds each point's capture time in seconds after the stamp: the
    /// points are then deskewed in place (with [`OdometryParams::deskew`]), into the sensor
    /// frame at the stamp, by the predicted motion. `guess`, when given, is the motion since
    /// the last scan another source (TF) measured: it replaces the constant-velocity
    /// prediction. The first scan is posed at `start`.
    pub fn register(
        &mut self,
        points: &mut [Point],
        times: &[f32],
        stamp_ns: u64,
        start: &Isometry,
        guess: Option<&Isometry>,
    ) -> Result<Estimate, Skipped> {
        let predicted = self.predicted_motion(stamp_ns, guess);
        let deskewing = self.params.deskew && !times.is_empty() && times.len() == points.len();
        let mut deskewed_by = None;
        let raw = match predicted {
            Some((motion, dt)) if deskewing && dt > 0.0 => {
                deskewed_by = Some((motion, dt));
                // The points as they came, in a buffer kept between scans.
                let mut raw = std::mem::take(&mut self.raw);
                raw.clear();
                raw.extend_from_slice(points);
                deskew::deskew(points, times, &motion, dt);
                Some((raw, dt))
            }
            _ => None,
        };
        let (mut frame, mut source) = self.thin(points)?;
        let Some((_, last_pose)) = self.last else {
            let estimate = Estimate {
                pose: *start,
                status: Status::First,
                degenerate: Vec::new(),
                source_points: source.len(),
                rms: 0.0,
                iterations: 0,
                threshold: 3.0 * self.threshold.sigma(),
                covariance: None,
                deskewed_by: None,
                map_points: Vec::new(),
            };
            if deskewing {
                self.first_raw = Some((points.to_vec(), times.to_vec()));
            }
            self.take(stamp_ns, *start, &frame);
            return Ok(Estimate {
                map_points: frame,
                ..estimate
            });
        };
        let delta = predicted.map_or_else(Isometry::identity, |(d, _)| d);
        let prediction = last_pose * delta;
        // Predictions better than the map's own spacing (TF's, with tf-init) would shrink the
        // threshold below the distance between neighbouring map points.
        let sigma = self.threshold.sigma().max(self.params.voxel / 6.0);
        let limits = IcpLimits {
            threshold: 3.0 * sigma,
            kernel: sigma / 3.0,
            max_iterations: self.params.max_iterations,
            convergence: self.params.convergence,
            close: 0.5 * self.params.voxel,
        };
        let mut iterations = 0;
        let (mut fit, status) = self.fit(&source, &last_pose, &delta, &limits, &mut iterations);
        // While σ is the initial guess (no prediction judged yet), the wide threshold pairs
        // points with far neighbours and the fit lands off by centimetres; converged from it,
        // it is refined with pairs within a voxel, as the passes below are.
        let limits = if self.threshold.is_initial() {
            let tight = IcpLimits {
                threshold: self.params.voxel,
                kernel: self.params.voxel / 9.0,
                ..limits
            };
            if let Some(wide) = &fit {
                let again = icp::align(&source, &self.map, &wide.pose, &tight);
                iterations += again.iterations;
                if self.judge(&again, source.len()).is_none() {
                    fit = Some(again);
                }
            }
            tight
        } else {
            limits
        };
        // Deskewed by the predicted motion, the scan is bent by the prediction's error, and
        // the next scan's prediction is this scan's estimate: fed back, the errors alternate
        // and grow. Deskewed again by the motion just estimated, and matched again, the error
        // shrinks instead. At the second scan the first, which went into the map as it came,
        // goes in again deskewed by the same motion.
        let first_raw = self.first_raw.take();
        if let (Some((raw, dt)), Some(first)) = (&raw, fit.as_ref().map(|f| f.pose)) {
            let mut pose = first;
            for _ in 0..DESKEW_PASSES {
                let motion = last_pose.inverse() * pose;
                if let Some((first_points, first_times)) = &first_raw {
                    let mut first = first_points.clone();
                    deskew::deskew(&mut first, first_times, &motion, *dt);
                    if let Ok((first_frame, _)) = self.thin(&first) {
                        self.map =
                            LocalMap::new(self.params.voxel, self.params.max_points_per_voxel);
                        self.add_to_map(&last_pose, &first_frame);
                    }
                }
                points.copy_from_slice(raw);
                deskew::deskew(points, times, &motion, *dt);
                deskewed_by = Some((motion, *dt));
                (frame, source) = self.thin(points)?;
                let again = icp::align(&source, &self.map, &pose, &limits);
                iterations += again.iterations;
                if self.judge(&again, source.len()).is_some() {
                    break;
                }
                pose = again.pose;
                fit = Some(again);
            }
        }
        let covariance = fit
            .as_ref()
            .and_then(|f| f.covariance)
            .map(|c| std::array::from_fn(|i| c[(i / 6, i % 6)]));
        let rms = fit.as_ref().map_or(0.0, |f| f.rms);
        let (pose, degenerate) = match &fit {
            Some(fit) => self.keep_prediction_where_free(fit, &source, &prediction),
            None => (prediction, Vec::new()),
        };
        if fit.is_some() {
            self.recent_rms.push_back(rms);
            if self.recent_rms.len() > RECENT {
                self.recent_rms.pop_front();
            }
        }
        let moved = last_pose.inverse() * pose;
        // Before the first motion is known the prediction is no motion at all, not the
        // model's: its error says nothing of the model's errors.
        if (self.motion.is_some() && !std::mem::take(&mut self.seeded)) || guess.is_some() {
            self.threshold.update(&prediction, &pose, &moved);
        }
        if let Some((_, dt)) = predicted.filter(|(_, dt)| *dt > 0.0) {
            self.motion = Some((moved, dt));
        }
        self.take(stamp_ns, pose, &frame);
        if let Some((raw, _)) = raw {
            self.raw = raw;
        }
        Ok(Estimate {
            pose,
            status,
            degenerate,
            source_points: source.len(),
            rms,
            iterations,
            threshold: limits.threshold,
            covariance,
            deskewed_by,
            map_points: frame,
        })
    }

    /// The range filter and the two thinnings: the points for the map and those to match.
    fn thin(&mut self, points: &[Point]) -> Result<(Points, Points), Skipped> {
        let p = &self.params;
        let (min2, max2) = (p.min_range * p.min_range, p.max_range * p.max_range);
        let (map_voxel, match_voxel, needed) = (0.5 * p.voxel, 1.5 * p.voxel, p.min_points);
        let kept = points
            .iter()
            .map(|q| Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64))
            .filter(|q| {
                let r2 = q.norm_squared();
                r2.is_finite() && r2 >= min2 && r2 <= max2
            });
        let reach = self.params.max_range;
        let frame = self.thinning.first_per_voxel(kept, map_voxel, reach);
        let source = self
            .thinning
            .first_per_voxel(frame.iter().copied(), match_voxel, reach);
        if source.len() < needed {
            return Err(Skipped::TooFewPoints {
                kept: source.len(),
                needed,
            });
        }
        Ok((frame, source))
    }

    /// The fit from the prediction, or if it is bad from a turned guess; `None` with why, if
    /// none is good.
    fn fit(
        &self,
        source: &[Vector3<f64>],
        last_pose: &Isometry,
        delta: &Isometry,
        limits: &IcpLimits,
        iterations: &mut usize,
    ) -> (Option<Fit>, Status) {
        let fit = icp::align(source, &self.map, &(last_pose * delta), limits);
        *iterations += fit.iterations;
        let bad = self.judge(&fit, source.len());
        let weak = (fit.close as f64) < self.params.min_close_share * source.len() as f64;
        if bad.is_none() && !weak {
            return (Some(fit), Status::Matched);
        }
        let turned = self
            .turned(source, last_pose, delta, limits, iterations)
            .filter(|(_, t)| bad.is_some() || t.close > fit.close);
        match (turned, bad) {
            (Some((degrees, turned)), _) => (Some(turned), Status::Turned(degrees)),
            (None, None) => (Some(fit), Status::Matched),
            (None, Some(bad)) => (None, Status::Predicted(bad)),
        }
    }

    /// `fit`'s pose, with its translation along the directions the scene does not constrain
    /// put back to the prediction's; and those directions.
    fn keep_prediction_where_free(
        &self,
        fit: &Fit,
        source: &[Vector3<f64>],
        prediction: &Isometry,
    ) -> (Isometry, Vec<Vector3<f64>>) {
        let mut pose = fit.pose;
        let world: Vec<_> = source
            .iter()
            .map(|q| (pose * nalgebra::Point3::from(*q)).coords)
            .collect();
        let Some(facing) = degeneracy::facing(&self.map, &world) else {
            return (pose, Vec::new());
        };
        let free = degeneracy::free_axes(&facing, self.params.degenerate_share);
        for axis in &free {
            let off = pose.translation.vector - prediction.translation.vector;
            pose.translation.vector -= axis * axis.dot(&off);
        }
        (pose, free)
    }

    /// The motion predicted from the last scan to one at `stamp_ns`, and the seconds between
    /// them: `guess` if given, else the last motion scaled to the time since; `None` before
    /// the first scan, and an identity motion before the second.
    fn predicted_motion(&self, stamp_ns: u64, guess: Option<&Isometry>) -> Option<(Isometry, f64)> {
        let (last_stamp, _) = self.last?;
        let dt = stamp_ns.saturating_sub(last_stamp) as f64 * 1e-9;
        let delta = match (guess, self.motion) {
            (Some(guess), _) => *guess,
            (None, Some((motion, motion_dt))) => motion::scaled(&motion, motion_dt, dt),
            (None, None) => Isometry::identity(),
        };
        Some((delta, dt))
    }

    /// What is wrong with `fit` of `of` points, if anything.
    fn judge(&self, fit: &Fit, of: usize) -> Option<BadFit> {
        let p = &self.params;
        if (fit.matched as f64) < p.min_matched_share * of as f64 {
            return Some(BadFit::FewMatches {
                matched: fit.matched,
                of,
            });
        }
        // A fit that ends going back and forth by more than the convergence limit is still
        // good if it lies close to the map.
        let close = fit.close as f64 >= p.min_close_share * of as f64;
        if !fit.converged && !close {
            return Some(BadFit::NoConvergence {
                iterations: fit.iterations,
            });
        }
        let usual = motion::median(&self.recent_rms)?;
        (fit.rms > p.max_residual_ratio * usual && fit.rms > 0.05).then_some(BadFit::Residual {
            rms: fit.rms,
            usual,
        })
    }

    /// The best good fit from the prediction turned by each of the turn guesses, by close
    /// points and then residual.
    fn turned(
        &self,
        source: &[Vector3<f64>],
        last_pose: &Isometry,
        delta: &Isometry,
        limits: &IcpLimits,
        iterations: &mut usize,
    ) -> Option<(f64, Fit)> {
        // Matched within the initial threshold: the guesses may be far from the truth.
        let wide = IcpLimits {
            threshold: limits.threshold.max(3.0 * self.params.initial_threshold),
            kernel: limits.kernel.max(self.params.initial_threshold / 3.0),
            ..*limits
        };
        let mut best: Option<(f64, Fit)> = None;
        for &degrees in &self.params.turn_guesses_deg {
            let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), degrees.to_radians());
            let guess = last_pose * Isometry::from_parts(delta.translation, turn * delta.rotation);
            let coarse = icp::align(source, &self.map, &guess, &wide);
            let fit = icp::align(source, &self.map, &coarse.pose, limits);
            *iterations += coarse.iterations + fit.iterations;
            if self.judge(&fit, source.len()).is_some() {
                continue;
            }
            let better = best
                .as_ref()
                .is_none_or(|(_, b)| (fit.close, -fit.rms) > (b.close, -b.rms));
            if better {
                best = Some((degrees, fit));
            }
        }
        best
    }

    fn take(&mut self, stamp_ns: u64, pose: Isometry, frame: &[Vector3<f64>]) {
        self.add_to_map(&pose, frame);
        self.map
            .keep_within(&pose.translation.vector, self.params.max_range);
        self.last = Some((stamp_ns, pose));
    }

    fn add_to_map(&mut self, pose: &Isometry, frame: &[Vector3<f64>]) {
        let world = frame
            .iter()
            .map(|q| (pose * nalgebra::Point3::from(*q)).coords);
        self.map.add(world);
    }
}
