//! ICP against the local map: Gauss-Newton on SE(3), with a Geman-McClure weight on each
//! residual and correspondences (nearest map points) accepted within a threshold.
//!
//! A residual is the offset to the nearest map point; where that point's voxel is planar, only
//! its part along the plane's normal counts (point-to-plane). Plain point-to-point has flat
//! ground pull the estimate towards standing still: the rings a spinning LiDAR draws on the
//! ground move with it, and each scan's rings match the last scan's best where they lie on
//! top of each other.

use nalgebra::{Matrix3, Matrix6, Vector6};
use rayon::prelude::*;

use super::local_map::LocalMap;
use super::motion::exp;
use crate::math::{Isometry, Vector3};

/// How one alignment is run.
#[derive(Debug, Clone, Copy)]
pub struct IcpLimits {
    /// A correspondence is accepted if its map point is closer than this, in metres.
    pub threshold: f64,
    /// The Geman-McClure kernel's scale `k`: a residual `r` weighs `k² / (k + r²)²`.
    pub kernel: f64,
    /// Gauss-Newton steps at most.
    pub max_iterations: usize,
    /// The fit has converged once a step moves less than this (its twist's norm).
    pub convergence: f64,
    /// A matched point is close when its nearest map point is within this, metres.
    pub close: f64,
}

/// What an alignment found.
#[derive(Debug, Clone)]
pub struct Fit {
    /// `world_from_sensor`.
    pub pose: Isometry,
    /// Source points with a correspondence at the last step.
    pub matched: usize,
    /// Of those, the ones within [`IcpLimits::close`] of their map point.
    pub close: usize,
    /// Root mean square of the matched residuals at the last step, in metres.
    pub rms: f64,
    /// Gauss-Newton steps taken.
    pub iterations: usize,
    /// Whether a step fell under the convergence limit.
    pub converged: bool,
    /// The pose's covariance as least squares gives it: the residuals' variance times the
    /// inverse of the normal equations (translation then rotation, perturbations in the world
    /// frame), if they are solvable.
    pub covariance: Option<Matrix6<f64>>,
}

/// One Gauss-Newton step's sums.
#[derive(Debug, Clone, Copy)]
struct Sums {
    h: Matrix6<f64>,
    g: Vector6<f64>,
    squares: f64,
    weights: f64,
    matched: usize,
    close: usize,
}

impl Sums {
    fn zero() -> Self {
        Sums {
            h: Matrix6::zeros(),
            g: Vector6::zeros(),
            squares: 0.0,
            weights: 0.0,
            matched: 0,
            close: 0,
        }
    }

    fn add(mut self, other: Sums) -> Sums {
        self.h += other.h;
        self.g += other.g;
        self.squares += other.squares;
        self.weights += other.weights;
        self.matched += other.matched;
        self.close += other.close;
        self
    }
}

/// Source points a task takes at once.
const CHUNK: usize = 512;

/// Aligns sensor-frame `source` points to `map`, starting from `initial`.
pub fn align(
    source: &[Vector3<f64>],
    map: &LocalMap,
    initial: &Isometry,
    limits: &IcpLimits,
) -> Fit {
    let mut pose = *initial;
    // The pose two steps back.
    let mut before = [*initial; 2];
    let mut last = Sums::zero();
    let mut iterations = 0;
    let mut converged = false;
    while iterations < limits.max_iterations {
        iterations += 1;
        last = step_sums(source, map, &pose, limits);
        if last.matched < 6 {
            break;
        }
        let Some(twist) = solve(&last) else { break };
        pose = exp(&twist) * pose;
        if twist.norm() < limits.convergence {
            converged = true;
            break;
        }
        // Going back and forth between two sets of pairs, each step undoing the last: more
        // steps would only alternate between the same two poses.
        if iterations > 2 && apart(&before[0], &pose) < limits.convergence {
            break;
        }
        before = [before[1], pose];
    }
    let rms = if last.matched > 0 {
        (last.squares / last.matched as f64).sqrt()
    } else {
        f64::INFINITY
    };
    // H holds the weights: scaled back by their mean, it is the plain normal equations.
    let covariance = (last.matched > 6)
        .then(|| last.h.try_inverse())
        .flatten()
        .map(|inverse| inverse * (rms * rms * last.weights / last.matched as f64))
        .filter(|c| c.iter().all(|v| v.is_finite()));
    Fit {
        pose,
        matched: last.matched,
        close: last.close,
        rms,
        iterations,
        converged,
        covariance,
    }
}

/// How far apart two poses are, as the norm of the twist from one to the other.
fn apart(a: &Isometry, b: &Isometry) -> f64 {
    let d = a.inverse() * b;
    (d.translation.vector.norm_squared() + d.rotation.scaled_axis().norm_squared()).sqrt()
}

/// The weighted normal equations of one step at `pose`.
fn step_sums(source: &[Vector3<f64>], map: &LocalMap, pose: &Isometry, limits: &IcpLimits) -> Sums {
    let k = limits.kernel;
    let close2 = limits.close * limits.close;
    source
        .par_chunks(CHUNK)
        .map(|chunk| {
            let mut s = Sums::zero();
            for p in chunk {
                let q = pose.transform_vector(p) + pose.translation.vector;
                let Some(near) = map.nearest(&q, limits.threshold) else {
                    continue;
                };
                let offset = q - near.point;
                // d(exp(ξ)·q)/dξ = [I | −[q]×]
                let mut j = nalgebra::Matrix3x6::zeros();
                j.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&Matrix3::identity());
                j.fixed_view_mut::<3, 3>(0, 3)
                    .copy_from(&(-q.cross_matrix()));
                let r2 = match near.normal {
                    Some(n) => {
                        let r = n.dot(&offset);
                        let jn = n.transpose() * j;
                        let w = weight(k, r * r);
                        s.h += w * jn.transpose() * jn;
                        s.g += w * jn.transpose() * r;
                        s.weights += w;
                        r * r
                    }
                    None => {
                        let w = weight(k, near.distance2);
                        s.h += w * j.transpose() * j;
                        s.g += w * j.transpose() * offset;
                        s.weights += w;
                        near.distance2
                    }
                };
                s.squares += r2;
                s.matched += 1;
                s.close += usize::from(near.distance2 < close2);
            }
            s
        })
        .reduce(Sums::zero, Sums::add)
}

/// The Geman-McClure weight of a squared residual `r2` for kernel scale `k`.
fn weight(k: f64, r2: f64) -> f64 {
    k * k / ((k + r2) * (k + r2))
}

/// The Gauss-Newton step `−H⁻¹g`, if H is solvable.
fn solve(s: &Sums) -> Option<Vector6<f64>> {
    let step = s.h.cholesky()?.solve(&(-s.g));
    step.iter().all(|v| v.is_finite()).then_some(step)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::UnitQuaternion;

    /// Points on three walls and a floor: every direction constrained.
    fn room() -> Vec<Vector3<f64>> {
        let mut points = Vec::new();
        for i in 0..40 {
            for j in 0..20 {
                let (a, b) = (i as f64 * 0.25 - 5.0, j as f64 * 0.25);
                points.push(Vector3::new(a, 6.0, b));
                points.push(Vector3::new(a, -6.0, b));
                points.push(Vector3::new(8.0, a, b));
                points.push(Vector3::new(a, a.sin() * 3.0 + b - 2.0, -1.7));
            }
        }
        points
    }

    fn limits(threshold: f64) -> IcpLimits {
        IcpLimits {
            threshold,
            kernel: threshold / 9.0,
            max_iterations: 100,
            convergence: 1e-6,
            close: 0.5,
        }
    }

    #[test]
    fn a_small_offset_is_recovered() {
        let points = room();
        let mut map = LocalMap::new(1.0, 20);
        map.add(points.iter().copied());
        let truth = Isometry::from_parts(
            nalgebra::Translation3::new(0.3, -0.2, 0.05),
            UnitQuaternion::from_euler_angles(0.01, -0.005, 0.04),
        );
        // The scan the sensor sees at `truth`: map points in its frame.
        let source: Vec<_> = points
            .iter()
            .map(|p| truth.inverse_transform_vector(&(p - truth.translation.vector)))
            .collect();
        let fit = align(&source, &map, &Isometry::identity(), &limits(1.5));
        assert!(fit.converged, "{fit:?}");
        let error = fit.pose.inverse() * truth;
        assert!(error.translation.vector.norm() < 1e-3, "{error:?}");
        assert!(error.rotation.angle() < 1e-4, "{error:?}");
        assert!(fit.rms < 1e-3);
    }
}
