//! The pose graph: a node per keyframe, an edge per odometry step between consecutive nodes
//! and per verified revisit, solved by Levenberg-Marquardt on SE(3) with the first node
//! fixed. Every edge is quadratic; a revisit that disagrees with the rest after a solve (its
//! whitened squared residual over a limit) is switched off, the worst first, and the graph
//! solved again, so that one false closure cannot bend the map.
//!
//! A residual is `log(Z⁻¹ · Xᵢ⁻¹ · Xⱼ)` (translation, then rotation vector) for an edge `Z`
//! from node `i` to node `j`; nodes move by `X ← X · exp(δ)`. The normal equations are dense:
//! a graph has a node every few metres, a few hundred for kilometres of driving.

use nalgebra::{DMatrix, DVector, Matrix6, Vector6};

use crate::math::{Isometry, Translation3, UnitQuaternion, Vector3};

/// An edge: `from_i_to_j`, measured, with its information (translation then rotation).
#[derive(Debug, Clone)]
pub struct Edge {
    /// The node it starts at.
    pub i: usize,
    /// The node it ends at.
    pub j: usize,
    /// `node_i_from_node_j` as measured.
    pub measured: Isometry,
    /// The inverse of its covariance.
    pub information: Matrix6<f64>,
    /// Whether it is a revisit, which may be switched off, rather than odometry.
    pub revisit: bool,
}

/// Nodes and edges.
#[derive(Debug, Clone, Default)]
pub struct PoseGraph {
    /// `map_from_node`, the first fixed.
    pub nodes: Vec<Isometry>,
    /// Odometry and revisits.
    pub edges: Vec<Edge>,
}

/// How the graph is solved.
#[derive(Debug, Clone, Copy)]
pub struct SolveParams {
    /// Iterations at most. Default 30.
    pub max_iterations: usize,
    /// Done once a step's largest entry is under this. Default 1e-7.
    pub convergence: f64,
    /// A revisit whose whitened squared residual exceeds this after a solve disagrees with
    /// the rest. Default 50.
    pub max_chi2: f64,
}

impl Default for SolveParams {
    fn default() -> Self {
        SolveParams {
            max_iterations: 30,
            convergence: 1e-7,
            max_chi2: 50.0,
        }
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solved {
    /// Iterations run.
    pub iterations: usize,
    /// Whether the step fell under the limit.
    pub converged: bool,
    /// The cost before and after.
    pub cost: (f64, f64),
}

/// `[translation; rotation vector]` of `iso`.
pub fn log(iso: &Isometry) -> Vector6<f64> {
    let t = iso.translation.vector;
    let r = iso.rotation.scaled_axis();
    Vector6::new(t.x, t.y, t.z, r.x, r.y, r.z)
}

/// The rigid motion of `[translation; rotation vector]`.
pub fn exp(v: &Vector6<f64>) -> Isometry {
    Isometry::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(v[3], v[4], v[5])),
    )
}

impl Edge {
    /// The residual of the edge with the nodes at `xi` and `xj`.
    fn residual(&self, xi: &Isometry, xj: &Isometry) -> Vector6<f64> {
        log(&(self.measured.inverse() * xi.inverse() * xj))
    }
}

impl PoseGraph {
    /// The total cost: the sum of the edges' whitened squared residuals.
    pub fn cost(&self) -> f64 {
        self.chi2().iter().sum()
    }

    /// Each edge's whitened squared residual at the current nodes.
    pub fn chi2(&self) -> Vec<f64> {
        self.edges
            .iter()
            .map(|e| {
                let r = e.residual(&self.nodes[e.i], &self.nodes[e.j]);
                (r.transpose() * e.information * r)[0]
            })
            .collect()
    }

    /// Solves the graph, switching off the revisits that disagree with the rest one at a time
    /// (the worst first) and solving again: how the last solve ended, and the edges switched
    /// off, by index.
    pub fn solve_consistent(&mut self, params: &SolveParams) -> (Solved, Vec<usize>) {
        let start = self.nodes.clone();
        let mut off = Vec::new();
        loop {
            let solved = self.solve(params);
            let chi2 = self.chi2();
            let worst = (0..self.edges.len())
                .filter(|&k| self.edges[k].revisit && chi2[k] > params.max_chi2)
                .max_by(|&a, &b| chi2[a].total_cmp(&chi2[b]));
            let Some(worst) = worst else {
                return (solved, off);
            };
            off.push(worst);
            self.edges[worst].information = Matrix6::zeros();
            self.nodes = start.clone();
        }
    }

    /// Solves the graph in place by Levenberg-Marquardt. Leaves the nodes as they were if a
    /// step produces anything non-finite.
    pub fn solve(&mut self, params: &SolveParams) -> Solved {
        let n = self.nodes.len();
        let start = self.cost();
        if n < 2 {
            return Solved {
                iterations: 0,
                converged: true,
                cost: (start, start),
            };
        }
        let mut cost = start;
        let mut lambda = 1e-4;
        let mut converged = false;
        let mut iterations = 0;
        while iterations < params.max_iterations {
            iterations += 1;
            let (h, g) = self.normal_equations();
            let mut damped = h.clone();
            for k in 0..damped.nrows() {
                damped[(k, k)] += lambda * h[(k, k)].max(1e-9);
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&(-&g));
            if !step.iter().all(|v| v.is_finite()) {
                break;
            }
            let before = self.nodes.clone();
            for k in 1..n {
                let d = Vector6::from_fn(|r, _| step[6 * (k - 1) + r]);
                self.nodes[k] *= exp(&d);
            }
            let after = self.cost();
            if after.is_finite() && after <= cost {
                cost = after;
                lambda = (lambda / 10.0).max(1e-9);
                if step.amax() < params.convergence {
                    converged = true;
                    break;
                }
            } else {
                self.nodes = before;
                lambda *= 10.0;
                if lambda > 1e8 {
                    break;
                }
            }
        }
        Solved {
            iterations,
            converged,
            cost: (start, cost),
        }
    }

    /// `H = Σ Jᵀ W J` and `g = Σ Jᵀ W r` over the free nodes (all but the first), with the
    /// Jacobians by central differences and `W` the information.
    fn normal_equations(&self) -> (DMatrix<f64>, DVector<f64>) {
        let dim = 6 * (self.nodes.len() - 1);
        let mut h = DMatrix::zeros(dim, dim);
        let mut g = DVector::zeros(dim);
        const EPS: f64 = 1e-6;
        for e in &self.edges {
            let (xi, xj) = (&self.nodes[e.i], &self.nodes[e.j]);
            let r = e.residual(xi, xj);
            let weight = e.information;
            let jacobian = |moved: usize| {
                Matrix6::from_fn(|row, col| {
                    let mut d = Vector6::zeros();
                    d[col] = EPS;
                    let (plus, minus) = if moved == e.i {
                        (
                            e.residual(&(xi * exp(&d)), xj),
                            e.residual(&(xi * exp(&-d)), xj),
                        )
                    } else {
                        (
                            e.residual(xi, &(xj * exp(&d))),
                            e.residual(xi, &(xj * exp(&-d))),
                        )
                    };
                    (plus[row] - minus[row]) / (2.0 * EPS)
                })
            };
            let blocks: Vec<(usize, Matrix6<f64>)> = [e.i, e.j]
                .into_iter()
                .filter(|&k| k > 0)
                .map(|k| (k, jacobian(k)))
                .collect();
            for (a, ja) in &blocks {
                let ga = ja.transpose() * weight * r;
                let at = 6 * (a - 1);
                for row in 0..6 {
                    g[at + row] += ga[row];
                }
                for (b, jb) in &blocks {
                    let hab = ja.transpose() * weight * jb;
                    let bt = 6 * (b - 1);
                    for row in 0..6 {
                        for col in 0..6 {
                            h[(at + row, bt + col)] += hab[(row, col)];
                        }
                    }
                }
            }
        }
        (h, g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, y: f64, yaw: f64) -> Isometry {
        Isometry::from_parts(
            Translation3::new(x, y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }

    fn information(sigma_t: f64, sigma_r: f64) -> Matrix6<f64> {
        let d = Vector6::new(
            sigma_t.powi(-2),
            sigma_t.powi(-2),
            sigma_t.powi(-2),
            sigma_r.powi(-2),
            sigma_r.powi(-2),
            sigma_r.powi(-2),
        );
        Matrix6::from_diagonal(&d)
    }

    /// A square of side 10 driven in steps of 1 m, odometry turning 1% too little at each
    /// corner, closed by one edge from the last node back to the first.
    fn square(closure: Option<Isometry>) -> (PoseGraph, Vec<Isometry>) {
        let mut truth = vec![Isometry::identity()];
        let mut steps = Vec::new();
        for k in 0..40 {
            let turn = if k % 10 == 9 {
                std::f64::consts::FRAC_PI_2
            } else {
                0.0
            };
            steps.push(pose(1.0, 0.0, turn));
            truth.push(truth[k] * pose(1.0, 0.0, turn));
        }
        let mut nodes = vec![Isometry::identity()];
        let mut edges = Vec::new();
        for (k, step) in steps.iter().enumerate() {
            let measured = step * pose(0.0, 0.0, -0.01 * step.rotation.angle());
            nodes.push(nodes[k] * measured);
            edges.push(Edge {
                i: k,
                j: k + 1,
                measured,
                information: information(0.01, 0.001),
                revisit: false,
            });
        }
        if let Some(measured) = closure {
            edges.push(Edge {
                i: 40,
                j: 0,
                measured,
                information: information(0.01, 0.001),
                revisit: true,
            });
        }
        (PoseGraph { nodes, edges }, truth)
    }

    #[test]
    fn a_true_closure_pulls_a_drifting_square_back_onto_itself() {
        let (mut graph, truth) = square(Some(Isometry::identity()));
        let before = (graph.nodes[40].translation.vector - truth[40].translation.vector).norm();
        let (solved, off) = graph.solve_consistent(&SolveParams::default());
        assert!(solved.converged && off.is_empty(), "{solved:?}, {off:?}");
        let worst = graph
            .nodes
            .iter()
            .zip(&truth)
            .map(|(n, t)| (n.translation.vector - t.translation.vector).norm())
            .fold(0.0, f64::max);
        assert!(before > 0.3, "{before}");
        assert!(
            worst < 0.25 * before,
            "worst {worst} m after, {before} m before"
        );
    }

    #[test]
    fn a_false_closure_gives_way_to_the_odometry() {
        let (mut graph, _) = square(Some(pose(8.0, 3.0, 1.0)));
        let (odometry, _) = square(None);
        let (_, off) = graph.solve_consistent(&SolveParams::default());
        assert_eq!(off, [40]);
        let moved = graph
            .nodes
            .iter()
            .zip(&odometry.nodes)
            .map(|(a, b)| (a.translation.vector - b.translation.vector).norm())
            .fold(0.0, f64::max);
        assert!(moved < 1e-9, "a false closure moved a node by {moved} m");
    }

    #[test]
    fn exp_inverts_log() {
        let iso = pose(1.0, -2.0, 0.7);
        assert!((exp(&log(&iso)).to_homogeneous() - iso.to_homogeneous()).amax() < 1e-12);
    }
}
