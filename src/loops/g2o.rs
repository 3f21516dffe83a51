//! The pose graph as g2o text, which g2o, GTSAM (`readG2o`) and KISS-SLAM's users read:
//! `VERTEX_SE3:QUAT id x y z qx qy qz qw` per node, then `EDGE_SE3:QUAT i j x y z qx qy qz qw`
//! and the 21 upper-triangular entries of the 6×6 information (translation first) per edge.

use std::io::Write;

use super::graph::PoseGraph;
use crate::math::{Isometry, Quaternion, Translation3, UnitQuaternion};

/// Writes `graph` as g2o text.
pub fn write(out: &mut dyn Write, graph: &PoseGraph) -> std::io::Result<()> {
    for (id, node) in graph.nodes.iter().enumerate() {
        writeln!(out, "VERTEX_SE3:QUAT {id} {}", pose_text(node))?;
    }
    for e in &graph.edges {
        write!(
            out,
            "EDGE_SE3:QUAT {} {} {}",
            e.i,
            e.j,
            pose_text(&e.measured)
        )?;
        for row in 0..6 {
            for col in row..6 {
                write!(out, " {:e}", e.information[(row, col)])?;
            }
        }
        writeln!(out)?;
    }
    writeln!(out, "FIX 0")
}

fn pose_text(pose: &Isometry) -> String {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    format!(
        "{:.9} {:.9} {:.9} {:.12} {:.12} {:.12} {:.12}",
        t.x, t.y, t.z, q.i, q.j, q.k, q.w
    )
}

/// The vertices of g2o text, `(id, pose)` in the order they come; line-numbered errors for
/// a vertex line that is not 8 numbers.
pub fn read_vertices(text: &str) -> Result<Vec<(usize, Isometry)>, (usize, String)> {
    records(text, "VERTEX_SE3:QUAT", 8)?
        .into_iter()
        .map(|(n, v)| Ok((index(n, v[0])?, pose(&v[1..8]))))
        .collect()
}

/// The edges of g2o text, `(i, j, measured)` in the order they come; line-numbered errors for
/// an edge line that is not 30 numbers.
pub fn read_edges(text: &str) -> Result<Vec<(usize, usize, Isometry)>, (usize, String)> {
    records(text, "EDGE_SE3:QUAT", 30)?
        .into_iter()
        .map(|(n, v)| Ok((index(n, v[0])?, index(n, v[1])?, pose(&v[2..9]))))
        .collect()
}

/// The numbers of each line that starts with `tag`, with its line number; there must be
/// `count`.
fn records(text: &str, tag: &str, count: usize) -> Result<Vec<(usize, Vec<f64>)>, (usize, String)> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() != Some(tag) {
            continue;
        }
        let values: Vec<f64> = words
            .map(|w| w.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| (n + 1, format!("{e}")))?;
        if values.len() != count {
            return Err((
                n + 1,
                format!("{} numbers after {tag}, not {count}", values.len()),
            ));
        }
        out.push((n + 1, values));
    }
    Ok(out)
}

fn index(line: usize, v: f64) -> Result<usize, (usize, String)> {
    if v >= 0.0 && v.fract() == 0.0 && v < 1e15 {
        Ok(v as usize)
    } else {
        Err((line, format!("{v} is not a vertex id")))
    }
}

/// `x y z qx qy qz qw`.
fn pose(v: &[f64]) -> Isometry {
    let rotation = UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5]));
    Isometry::from_parts(Translation3::new(v[0], v[1], v[2]), rotation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loops::graph::Edge;
    use crate::math::Vector3;
    use nalgebra::Matrix6;

    #[test]
    fn vertices_read_back_as_written() {
        let a = Isometry::from_parts(
            Translation3::new(1.5, -2.0, 0.25),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.7),
        );
        let graph = PoseGraph {
            nodes: vec![Isometry::identity(), a],
            edges: vec![Edge {
                i: 0,
                j: 1,
                measured: a,
                information: Matrix6::identity() * 4.0,
                revisit: false,
            }],
        };
        let mut text = Vec::new();
        write(&mut text, &graph).unwrap();
        let text = String::from_utf8(text).unwrap();
        let edge = text.lines().find(|l| l.starts_with("EDGE")).unwrap();
        assert_eq!(edge.split_whitespace().count(), 3 + 7 + 21);
        let back = read_vertices(&text).unwrap();
        assert_eq!(back.len(), 2);
        assert!((back[1].1.to_homogeneous() - a.to_homogeneous()).amax() < 1e-9);
        let edges = read_edges(&text).unwrap();
        assert_eq!((edges[0].0, edges[0].1), (0, 1));
        assert!((edges[0].2.to_homogeneous() - a.to_homogeneous()).amax() < 1e-9);
        assert_eq!(read_edges("EDGE_SE3:QUAT 0 1 2").unwrap_err().0, 1);
    }
}
