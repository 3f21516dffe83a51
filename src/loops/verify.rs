//! Geometric verification of a revisit: the query keyframe's local map registered onto the
//! candidate's, from the pose odometry implies, by the same ICP odometry uses. A candidate
//! passes if the two maps overlap, the fit is tight and constrains every direction, and the
//! correction it makes is one the drift since the candidate can explain.

use super::keyframes::Keyframe;
use crate::math::{Isometry, Point3, Vector3};
use crate::odometry::degeneracy;
use crate::odometry::downsample::first_per_voxel;
use crate::odometry::icp::{self, IcpLimits};
use crate::odometry::local_map::LocalMap;
use crate::odometry::motion::reach;

/// How candidates are verified.
#[derive(Debug, Clone, Copy)]
pub struct VerifyParams {
    /// Voxel of the candidate's map in ICP, metres. Default 1.
    pub voxel: f64,
    /// The query's points are thinned to one per voxel of this many metres. Default 1.5.
    pub source_voxel: f64,
    /// Share of the query's points that must lie within [`close`](Self::close) of the
    /// candidate's map after the fit. Default 0.5.
    pub min_overlap: f64,
    /// A point lies on the other map when within this many metres. Default 0.3.
    pub close: f64,
    /// The fit's RMS residual at most, metres. Default 0.2.
    pub max_rms: f64,
    /// A direction fewer than this share of the surfaces face leaves the fit free. Default
    /// 0.01 (as odometry's).
    pub degenerate_share: f64,
}

impl Default for VerifyParams {
    fn default() -> Self {
        VerifyParams {
            voxel: 1.0,
            source_voxel: 1.5,
            min_overlap: 0.5,
            close: 0.3,
            max_rms: 0.2,
            degenerate_share: 0.01,
        }
    }
}

/// A verified revisit: the query's pose in the candidate's frame.
#[derive(Debug, Clone)]
pub struct Verified {
    /// `candidate_from_query`.
    pub candidate_from_query: Isometry,
    /// Share of the query's points on the candidate's map.
    pub overlap: f64,
    /// RMS residual, metres.
    pub rms: f64,
}

/// Why a candidate failed.
#[derive(Debug, Clone, PartialEq)]
pub enum Rejected {
    /// Too few of the query's points lie on the candidate's map.
    Overlap(f64),
    /// The fit's residual is too large.
    Residual(f64),
    /// The scene leaves a direction free.
    Degenerate,
    /// The correction is more than the drift can explain: metres, and the bound.
    Gate(f64, f64),
    /// Too few points to register.
    Empty,
    /// The two places are this many metres apart: too far to be one place.
    Apart(f64),
}

impl Rejected {
    /// The kind of failure, as `--json` counts it.
    pub fn kind(&self) -> &'static str {
        match self {
            Rejected::Overlap(_) => "overlap",
            Rejected::Residual(_) => "residual",
            Rejected::Degenerate => "degenerate",
            Rejected::Gate(..) => "drift_bound",
            Rejected::Empty => "too_few_points",
            Rejected::Apart(_) => "apart",
        }
    }
}

impl std::fmt::Display for Rejected {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejected::Overlap(o) => write!(f, "overlap {o:.2}"),
            Rejected::Residual(r) => write!(f, "residual {r:.3} m"),
            Rejected::Degenerate => write!(f, "a direction is unconstrained"),
            Rejected::Gate(c, g) => {
                write!(f, "correction {c:.2} m beyond the drift bound {g:.2} m")
            }
            Rejected::Empty => write!(f, "too few points"),
            Rejected::Apart(d) => write!(f, "the places are {d:.1} m apart"),
        }
    }
}

/// A candidate's map, built once and tried against several queries.
pub struct CandidateMap {
    map: LocalMap,
}

impl CandidateMap {
    /// The ICP map of `candidate`'s points, in its frame.
    pub fn new(candidate: &Keyframe, params: &VerifyParams) -> Self {
        let mut map = LocalMap::new(params.voxel, 20);
        map.add(candidate.points());
        CandidateMap { map }
    }
}

/// Registers `query` onto `candidate` from `guess` (`candidate_from_query` by odometry), and
/// judges the fit; `bound` is how far (as [`reach`] at 20 m) the correction may move the query.
pub fn verify(
    query: &Keyframe,
    candidate: &CandidateMap,
    guess: &Isometry,
    bound: f64,
    params: &VerifyParams,
) -> Result<Verified, Rejected> {
    let points: Vec<Vector3<f64>> = query.points().collect();
    let source = first_per_voxel(&points, params.source_voxel);
    if source.len() < 100 || candidate.map.is_empty() {
        return Err(Rejected::Empty);
    }
    // Wide first, as odometry does before its threshold has adapted; then tight.
    let wide = IcpLimits {
        threshold: 3.0,
        kernel: 1.0,
        max_iterations: 100,
        convergence: 1e-4,
        close: params.close,
    };
    let coarse = icp::align(&source, &candidate.map, guess, &wide);
    let tight = IcpLimits {
        threshold: params.voxel,
        kernel: params.voxel / 9.0,
        ..wide
    };
    // The tight fit takes every point of the query's local map: its residuals are what the
    // revisit's accuracy rests on.
    let fit = icp::align(&points, &candidate.map, &coarse.pose, &tight);
    let overlap = fit.close as f64 / points.len() as f64;
    if overlap < params.min_overlap {
        return Err(Rejected::Overlap(overlap));
    }
    if !(fit.rms <= params.max_rms) {
        return Err(Rejected::Residual(fit.rms));
    }
    let world: Vec<_> = source
        .iter()
        .map(|q| (fit.pose * Point3::from(*q)).coords)
        .collect();
    let free = degeneracy::facing(&candidate.map, &world)
        .map(|f| degeneracy::free_axes(&f, params.degenerate_share));
    if free.is_none_or(|axes| !axes.is_empty()) {
        return Err(Rejected::Degenerate);
    }
    let correction = reach(&(guess.inverse() * fit.pose), 20.0);
    if correction > bound {
        return Err(Rejected::Gate(correction, bound));
    }
    Ok(Verified {
        candidate_from_query: fit.pose,
        overlap,
        rms: fit.rms,
    })
}
