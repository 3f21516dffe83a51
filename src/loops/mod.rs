//! Loop closure: when a drive comes back to a place it has mapped, the revisit is found, and
//! the drift odometry gathered in between is taken out of every pose.
//!
//! As the scans are posed by odometry, in order:
//! 1. the drive is cut into keyframes every few metres, each a thinned local map
//!    ([`keyframes`]);
//! 2. each new keyframe looks for the places it may be revisiting: earlier keyframes far
//!    enough back along the path, and near enough by odometry that the drift since could
//!    explain the gap. The drift bound ([`LoopParams::drift_floor`] plus
//!    [`LoopParams::drift_rate`] of the path between them) is what rules out a place that
//!    only looks the same: a street whose blocks repeat is never searched 60 m back after 60 m
//!    of driving;
//! 3. the nearest candidates are registered onto the new keyframe's local map by ICP from the
//!    pose odometry implies ([`verify`]), and accepted if they overlap, fit tightly, constrain
//!    every direction and make a correction within the drift bound;
//! 4. at the end, a pose graph of the keyframes, with the odometry between them and the
//!    accepted revisits, is solved ([`graph`]); revisits that disagree with the rest are
//!    switched off;
//! 5. every scan's correction is blended from the keyframes around it ([`correct`]).
//!
//! A drive that never comes back gets no closure, and its poses are odometry's, unchanged.

pub mod correct;
pub mod g2o;
pub mod graph;
pub mod keyframes;
pub mod verify;

use nalgebra::{Matrix6, Vector6};

use crate::math::{Isometry, Vector3};
use graph::{Edge, PoseGraph, SolveParams};
use keyframes::{Keyframe, KeyframeParams, Segmenter, Store, Stored};
use verify::{CandidateMap, VerifyParams};

/// How revisits are found and closed.
#[derive(Debug, Clone)]
pub struct LoopParams {
    /// Keyframes.
    pub keyframes: KeyframeParams,
    /// Verification.
    pub verify: VerifyParams,
    /// A place counts as revisited only this many metres of driving after it. Default 50.
    pub min_loop: f64,
    /// Keyframes are compared when odometry puts them at most this many metres apart, plus
    /// the drift bound. Default 10.
    pub search_radius: f64,
    /// A revisit is accepted only between keyframes that the registration puts at most this
    /// many metres apart: places, not views of each other from afar. Default 5.
    pub max_separation: f64,
    /// The drift bound's share of the path between two places. Default 0.03 (3%).
    pub drift_rate: f64,
    /// The drift bound's floor, metres. Default 1.
    pub drift_floor: f64,
    /// Candidates registered per keyframe at most, nearest first. Default 2.
    pub max_candidates: usize,
    /// Odometry's standard deviations per square root of metre driven: translation (m) and
    /// rotation (rad). Default 0.01 and 0.0005.
    pub odometry_sigma: (f64, f64),
    /// A verified revisit's standard deviations: translation (m) and rotation (rad). Default
    /// 0.02 and 0.001.
    pub closure_sigma: (f64, f64),
    /// The solver.
    pub solve: SolveParams,
}

impl Default for LoopParams {
    fn default() -> Self {
        LoopParams {
            keyframes: KeyframeParams::default(),
            verify: VerifyParams::default(),
            min_loop: 50.0,
            search_radius: 10.0,
            max_separation: 5.0,
            drift_rate: 0.03,
            drift_floor: 1.0,
            max_candidates: 2,
            odometry_sigma: (0.01, 0.0005),
            closure_sigma: (0.02, 0.001),
            solve: SolveParams::default(),
        }
    }
}

impl LoopParams {
    /// How far odometry may have drifted over `path` metres.
    pub fn drift_bound(&self, path: f64) -> f64 {
        self.drift_floor + self.drift_rate * path.max(0.0)
    }

    /// The information of odometry over `path` metres: its variance grows with the path.
    pub fn odometry_information(&self, path: f64) -> Matrix6<f64> {
        let (t, r) = self.odometry_sigma;
        let l = path.max(0.0);
        information(t * t * l + 1e-6, r * r * l + 1e-8)
    }

    /// The information of a verified revisit.
    pub fn closure_information(&self) -> Matrix6<f64> {
        let (t, r) = self.closure_sigma;
        information(t * t, r * r)
    }
}

/// A diagonal information of translation and rotation variances.
fn information(var_t: f64, var_r: f64) -> Matrix6<f64> {
    let (a, b) = (1.0 / var_t, 1.0 / var_r);
    Matrix6::from_diagonal(&Vector6::new(a, a, a, b, b, b))
}

/// An accepted revisit.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Closure {
    /// The two mapped scans (0-based), the earlier first.
    pub scans: [usize; 2],
    /// How far apart odometry had put them against the registration: the correction it
    /// makes at the later scan, metres.
    pub correction_m: f64,
    /// Metres driven between them.
    pub path_m: f64,
    /// Share of the later local map on the earlier one.
    pub overlap: f64,
    /// The registration's RMS residual, metres.
    pub rms_m: f64,
    /// `earlier_from_later`.
    #[serde(skip)]
    pub earlier_from_later: Isometry,
    /// The two keyframes.
    #[serde(skip)]
    keyframes: [usize; 2],
}

/// What loop closure did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LoopSummary {
    /// Keyframes cut.
    #[serde(rename = "loop_keyframes")]
    pub keyframes: usize,
    /// Bytes their local maps hold (in a temporary file).
    #[serde(rename = "loop_keyframe_bytes")]
    pub keyframe_bytes: usize,
    /// Candidates registered.
    #[serde(rename = "loop_candidates")]
    pub candidates: usize,
    /// Candidates that failed verification, or that the pose graph switched off.
    #[serde(rename = "loop_rejected")]
    pub rejected: usize,
    /// The rejected candidates by why: `overlap`, `residual`, `degenerate`, `drift_bound`,
    /// `apart`, `too_few_points`, or `inconsistent` (switched off by the pose graph).
    #[serde(rename = "loop_rejected_by")]
    pub rejected_by: std::collections::BTreeMap<&'static str, usize>,
    /// The accepted revisits, in the order they were found.
    pub loop_closures: Vec<Closure>,
    /// Seconds spent finding and closing revisits.
    #[serde(rename = "loop_seconds")]
    pub seconds: f64,
}

/// The result: a correction per mapped scan (`map_from_odom`), if any revisit was closed.
#[derive(Debug, Clone)]
pub struct Corrected {
    /// `map_from_odom` at each mapped scan.
    pub map_from_odom: Vec<Isometry>,
}

/// Finds and closes revisits as the scans come.
#[derive(Debug)]
pub struct LoopCloser {
    params: LoopParams,
    segmenter: Segmenter,
    keyframes: Vec<Stored>,
    store: Store,
    /// Per mapped scan: its odometry pose and the path to it.
    scans: Vec<(Isometry, f64)>,
    summary: LoopSummary,
}

impl LoopCloser {
    /// A loop closer of `params`.
    pub fn new(params: LoopParams) -> Self {
        LoopCloser {
            segmenter: Segmenter::new(params.keyframes),
            params,
            keyframes: Vec::new(),
            store: Store::default(),
            scans: Vec::new(),
            summary: LoopSummary::default(),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &LoopParams {
        &self.params
    }

    /// Takes in the next mapped scan, `odom_from_sensor` by odometry, with its sensor-frame
    /// points as odometry's map took them in (thinned, deskewed): whether it closed a loop.
    pub fn add(&mut self, odom_from_sensor: &Isometry, points: &[Vector3<f64>]) -> bool {
        let started = std::time::Instant::now();
        let scan = self.scans.len();
        let keyframe = self.segmenter.add(scan, odom_from_sensor, points);
        self.scans.push((*odom_from_sensor, self.segmenter.path()));
        let Some(keyframe) = keyframe else {
            return false;
        };
        let closed = self.search(&keyframe);
        self.summary.keyframe_bytes += keyframe.bytes();
        let stored = self.store.put(keyframe);
        self.keyframes.push(stored);
        self.summary.keyframes = self.keyframes.len();
        self.summary.seconds += started.elapsed().as_secs_f64();
        closed
    }

    /// Whether any revisit was accepted so far.
    pub fn closed(&self) -> bool {
        !self.summary.loop_closures.is_empty()
    }

    /// Looks for the places `query` revisits, and registers the nearest.
    fn search(&mut self, query: &Keyframe) -> bool {
        let p = &self.params;
        let here = query.odom_from_sensor.translation.vector;
        let mut near: Vec<(f64, usize)> = self
            .keyframes
            .iter()
            .enumerate()
            .filter(|(_, k)| query.path - k.path >= p.min_loop)
            .filter_map(|(at, k)| {
                let d = (k.odom_from_sensor.translation.vector - here).norm();
                (d <= p.search_radius + p.drift_bound(query.path - k.path)).then_some((d, at))
            })
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &(_, at) in near.iter().take(p.max_candidates) {
            let candidate = &self.store.get(&self.keyframes[at]);
            let guess = candidate.odom_from_sensor.inverse() * query.odom_from_sensor;
            let path = query.path - candidate.path;
            let map = CandidateMap::new(candidate, &p.verify);
            self.summary.candidates += 1;
            let verified = verify::verify(query, &map, &guess, p.drift_bound(path), &p.verify)
                .and_then(|found| {
                    let apart = found.candidate_from_query.translation.vector.norm();
                    if apart > p.max_separation {
                        Err(verify::Rejected::Apart(apart))
                    } else {
                        Ok(found)
                    }
                });
            match verified {
                Ok(found) => {
                    let correction = guess.inverse() * found.candidate_from_query;
                    self.summary.loop_closures.push(Closure {
                        scans: [candidate.scan, query.scan],
                        correction_m: correction.translation.vector.norm(),
                        path_m: path,
                        overlap: found.overlap,
                        rms_m: found.rms,
                        earlier_from_later: found.candidate_from_query,
                        keyframes: [at, self.keyframes.len()],
                    });
                    return true;
                }
                Err(why) => {
                    self.summary.rejected += 1;
                    *self.summary.rejected_by.entry(why.kind()).or_default() += 1;
                }
            }
        }
        false
    }

    /// The pose graph of every scan, as the odometry gives it: a node per mapped scan,
    /// odometry edges between consecutive scans, and the accepted revisits.
    fn scan_graph(&self) -> PoseGraph {
        let every: Vec<usize> = (0..self.scans.len()).collect();
        self.graph_at(&every, |c| c.scans)
    }

    /// The graph of nodes at the scans `at` (in order), odometry edges between consecutive
    /// ones, and the accepted revisits between the nodes `ends` gives each.
    fn graph_at(&self, at: &[usize], ends: impl Fn(&Closure) -> [usize; 2]) -> PoseGraph {
        let nodes: Vec<Isometry> = at.iter().map(|&s| self.scans[s].0).collect();
        let mut edges: Vec<Edge> = at
            .windows(2)
            .enumerate()
            .map(|(k, w)| Edge {
                i: k,
                j: k + 1,
                measured: nodes[k].inverse() * nodes[k + 1],
                information: self
                    .params
                    .odometry_information(self.scans[w[1]].1 - self.scans[w[0]].1),
                revisit: false,
            })
            .collect();
        edges.extend(self.summary.loop_closures.iter().map(|c| {
            let [i, j] = ends(c);
            Edge {
                i,
                j,
                measured: c.earlier_from_later,
                information: self.params.closure_information(),
                revisit: true,
            }
        }));
        PoseGraph { nodes, edges }
    }

    /// Solves the graph of the keyframes (and the last scan): the corrections, if any revisit
    /// was closed and the graph converged; with a warning if it did not.
    pub fn finish(mut self) -> (Option<Corrected>, LoopSummary, PoseGraph, Option<String>) {
        let started = std::time::Instant::now();
        let mut warning = None;
        let corrected = if self.closed() {
            match self.solve() {
                // Every revisit may have been switched off: the poses are odometry's.
                Ok(c) => self.closed().then_some(c),
                Err(why) => {
                    warning = Some(why);
                    None
                }
            }
        } else {
            None
        };
        self.summary.seconds += started.elapsed().as_secs_f64();
        let mut graph = self.scan_graph();
        if let Some(c) = &corrected {
            for (node, correction) in graph.nodes.iter_mut().zip(&c.map_from_odom) {
                *node = correction * *node;
            }
        }
        (corrected, self.summary, graph, warning)
    }

    /// The keyframe graph solved, and the corrections it gives every scan; why not, if it
    /// did not converge.
    fn solve(&mut self) -> Result<Corrected, String> {
        let mut at: Vec<usize> = self.keyframes.iter().map(|k| k.scan).collect();
        let last = self.scans.len() - 1;
        if at.last() != Some(&last) {
            at.push(last);
        }
        let first_closure = at.len().saturating_sub(1);
        let mut graph = self.graph_at(&at, |c| c.keyframes);
        let (solved, off) = graph.solve_consistent(&self.params.solve);
        let finite = graph
            .nodes
            .iter()
            .all(|n| n.to_homogeneous().iter().all(|v| v.is_finite()));
        if !solved.converged || !finite {
            return Err(format!(
                "the pose graph did not converge in {} iterations; the poses are odometry's",
                solved.iterations
            ));
        }
        let mut off: Vec<usize> = off.into_iter().map(|e| e - first_closure).collect();
        off.sort_unstable();
        for k in off.into_iter().rev() {
            self.summary.loop_closures.remove(k);
            self.summary.rejected += 1;
            *self.summary.rejected_by.entry("inconsistent").or_default() += 1;
        }
        let corrections: Vec<(usize, Isometry)> = at
            .iter()
            .zip(&graph.nodes)
            .map(|(&s, solved)| (s, solved * self.scans[s].0.inverse()))
            .collect();
        let paths: Vec<f64> = self.scans.iter().map(|(_, p)| *p).collect();
        Ok(Corrected {
            map_from_odom: correct::per_scan(&corrections, &paths),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Point3, Translation3, UnitQuaternion};

    /// A walled yard, 40 m square, with pillars here and there and a floor.
    fn yard() -> Vec<Vector3<f64>> {
        let mut points = Vec::new();
        let mut k = 0.0;
        while k <= 40.0 {
            for z in (0..12).map(|h| h as f64 * 0.25) {
                for (x, y) in [
                    (k - 20.0, -20.0),
                    (k - 20.0, 20.0),
                    (-20.0, k - 20.0),
                    (20.0, k - 20.0),
                ] {
                    points.push(Vector3::new(x, y, z));
                }
            }
            let mut j = 0.0;
            while j <= 40.0 {
                points.push(Vector3::new(k - 20.0, j - 20.0, -1.7));
                j += 0.25;
            }
            k += 0.25;
        }
        for (i, (cx, cy)) in [
            (-14.0, 3.0),
            (-5.0, -16.0),
            (6.0, 12.0),
            (15.0, -7.0),
            (1.0, 1.0),
            (-9.0, 13.0),
        ]
        .iter()
        .enumerate()
        {
            let side = 1.0 + 0.3 * i as f64;
            let mut t = 0.0;
            while t <= side {
                for z in (0..12).map(|h| h as f64 * 0.25) {
                    points.push(Vector3::new(cx + t, *cy, z));
                    points.push(Vector3::new(cx + t, cy + side, z));
                    points.push(Vector3::new(*cx, cy + t, z));
                    points.push(Vector3::new(cx + side, cy + t, z));
                }
                t += 0.2;
            }
        }
        points
    }

    /// Laps of a circle of radius 10 m in the yard, a scan every metre: the true poses, and
    /// odometry's, which turns 0.2% too far.
    fn circle(laps: f64) -> (Vec<Isometry>, Vec<Isometry>) {
        let steps = (laps * std::f64::consts::TAU * 10.0) as usize;
        let at = |k: usize, bias: f64| {
            let a = k as f64 / 10.0 * (1.0 + bias);
            Isometry::from_parts(
                Translation3::new(10.0 * a.cos(), 10.0 * a.sin(), 0.0),
                UnitQuaternion::from_axis_angle(
                    &Vector3::z_axis(),
                    a + std::f64::consts::FRAC_PI_2,
                ),
            )
        };
        (
            (0..steps).map(|k| at(k, 0.0)).collect(),
            (0..steps).map(|k| at(k, 0.002)).collect(),
        )
    }

    fn run(params: LoopParams) -> (LoopCloser, Vec<Isometry>, Vec<Isometry>) {
        let world = yard();
        let (truth, odometry) = circle(1.3);
        let mut closer = LoopCloser::new(params);
        for (true_pose, odom) in truth.iter().zip(&odometry) {
            let inverse = true_pose.inverse();
            let points: Vec<Vector3<f64>> = world
                .iter()
                .map(|w| (inverse * Point3::from(*w)).coords)
                .collect();
            closer.add(odom, &points);
        }
        (closer, truth, odometry)
    }

    fn worst(truth: &[Isometry], poses: &[Isometry]) -> f64 {
        truth
            .iter()
            .zip(poses)
            .map(|(t, p)| (t.translation.vector - p.translation.vector).norm())
            .fold(0.0, f64::max)
    }

    #[test]
    fn laps_of_a_yard_close_and_the_corrections_take_out_the_drift() {
        let (closer, truth, odometry) = run(LoopParams::default());
        assert!(closer.closed());
        let (corrected, summary, graph, warning) = closer.finish();
        assert!(warning.is_none(), "{warning:?}");
        let corrected = corrected.expect("corrections");
        let poses: Vec<Isometry> = corrected
            .map_from_odom
            .iter()
            .zip(&odometry)
            .map(|(c, o)| c * o)
            .collect();
        let (before, after) = (worst(&truth, &odometry), worst(&truth, &poses));
        assert!(
            after < 0.5 * before,
            "{after} m off after, {before} m before"
        );
        assert!(
            summary
                .loop_closures
                .iter()
                .all(|c| c.scans[1] - c.scans[0] >= 50)
        );
        assert_eq!(graph.nodes.len(), truth.len());
    }

    #[test]
    fn a_graph_that_does_not_converge_keeps_odometry_with_a_warning() {
        let mut params = LoopParams::default();
        params.solve.max_iterations = 0;
        let (closer, _, _) = run(params);
        assert!(closer.closed());
        let (corrected, _, _, warning) = closer.finish();
        assert!(corrected.is_none());
        assert!(warning.unwrap().contains("did not converge"));
    }

    #[test]
    fn a_drift_bound_too_tight_for_the_correction_rejects_every_candidate() {
        let params = LoopParams {
            drift_floor: 0.0,
            drift_rate: 0.0001,
            ..LoopParams::default()
        };
        let (closer, _, _) = run(params);
        assert!(!closer.closed());
        let (corrected, summary, _, _) = closer.finish();
        assert!(corrected.is_none());
        assert!(summary.candidates > 0 && summary.rejected == summary.candidates);
    }
}
