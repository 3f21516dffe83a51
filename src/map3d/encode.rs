//! The map's max-likelihood tree written straight from its bricks as OctoMap's binary stream,
//! pruned as OctoMap prunes, without building the tree: the bricks are taken in the tree's
//! depth-first order (their keys' Morton order), each a subtree three levels deep, into one
//! buffer: a node's two bytes are kept before its children's and filled in once they are
//! known.

use super::{BRICK, Brick, Cells, Map3d};
use crate::octomap::binary::{FREE, INNER, NONE, OCCUPIED};
use crate::octomap::{DEPTH, Stream};

/// Levels of the tree above the bricks: brick keys have this many bits an axis.
const BRICK_KEY_BITS: u32 = DEPTH - BRICK.trailing_zeros();

/// A subtree, once encoded.
#[derive(Clone, Copy, PartialEq)]
enum Sub {
    Unknown,
    Leaf(bool),
    /// A node with children: its bytes are in the output.
    Inner,
}

/// The stream being written, and the nodes in it.
struct Out {
    data: Vec<u8>,
    nodes: usize,
}

/// The map's stream.
pub(super) fn stream(map: &Map3d) -> Stream {
    let half = 1i64 << (BRICK_KEY_BITS - 1);
    let mut order: Vec<(u64, Brick)> = map
        .bricks
        .keys()
        .filter_map(|brick| {
            let key = brick.map(|b| {
                u64::try_from(b as i64 + half)
                    .ok()
                    .filter(|k| *k < 2 * half as u64)
            });
            let [Some(x), Some(y), Some(z)] = key else {
                return None;
            };
            Some((morton(x, y, z), *brick))
        })
        .collect();
    order.sort_unstable_by_key(|(m, _)| *m);
    let mut out = Out {
        data: Vec::new(),
        nodes: 0,
    };
    // The root is never pruned: it is a node with children, or nothing is known.
    if !order.is_empty() {
        level(map, &order, 0, &mut out);
    }
    Stream {
        resolution: map.params.voxel,
        nodes: out.nodes,
        data: out.data,
    }
}

/// The bits of `x`, `y` and `z` interleaved, x lowest: a key's place in depth-first order.
fn morton(x: u64, y: u64, z: u64) -> u64 {
    (0..BRICK_KEY_BITS as u64).fold(0, |m, b| {
        m | ((x >> b) & 1) << (3 * b)
            | ((y >> b) & 1) << (3 * b + 1)
            | ((z >> b) & 1) << (3 * b + 2)
    })
}

/// Writes the subtree at `depth` holding `items` (bricks sorted by their Morton code, all
/// under it).
fn level(map: &Map3d, items: &[(u64, Brick)], depth: u32, out: &mut Out) -> Sub {
    if depth == BRICK_KEY_BITS {
        let cells = |c: &Cells| brick(c, [0; 3], BRICK, out);
        return map.bricks.with(&items[0].1, cells).unwrap_or(Sub::Unknown);
    }
    let shift = 3 * (BRICK_KEY_BITS - 1 - depth);
    let child_of = |m: u64| ((m >> shift) & 7) as usize;
    node(out, depth > 0, |out| {
        let mut children = [Sub::Unknown; 8];
        let mut rest = items;
        while let Some(&(m, _)) = rest.first() {
            let child = child_of(m);
            let n = rest.partition_point(|(k, _)| child_of(*k) <= child);
            children[child] = level(map, &rest[..n], depth + 1, out);
            rest = &rest[n..];
        }
        children
    })
}

/// Writes the subtree of the cube of `size` voxels at `lower` in a brick.
fn brick(cells: &Cells, lower: [usize; 3], size: usize, out: &mut Out) -> Sub {
    if size == 1 {
        let l = cells[lower[0] + BRICK * (lower[1] + BRICK * lower[2])];
        return if l.is_nan() {
            Sub::Unknown
        } else {
            Sub::Leaf(l >= 0.0)
        };
    }
    let half = size / 2;
    node(out, true, |out| {
        let mut children = [Sub::Unknown; 8];
        for (i, child) in children.iter_mut().enumerate() {
            *child = brick(
                cells,
                [0, 1, 2].map(|a| lower[a] + ((i >> a) & 1) * half),
                half,
                out,
            );
        }
        children
    })
}

/// Writes a node: its two bytes, then what `children` writes of its eight children (bit 0
/// of the index from x, 1 from y, 2 from z), which leaves write nothing of. The node is taken
/// back and is unknown if they all are, or one leaf if `prune` and they are eight leaves of
/// one state.
fn node(out: &mut Out, prune: bool, children: impl FnOnce(&mut Out) -> [Sub; 8]) -> Sub {
    let at = out.data.len();
    out.data.extend_from_slice(&[0, 0]);
    let children = children(out);
    if children.iter().all(|c| *c == Sub::Unknown) {
        out.data.truncate(at);
        return Sub::Unknown;
    }
    if let (true, Sub::Leaf(v)) = (prune, children[0])
        && children.iter().all(|c| *c == Sub::Leaf(v))
    {
        // Leaves wrote nothing: the children's bytes are only this node's two.
        out.data.truncate(at);
        return Sub::Leaf(v);
    }
    for (i, child) in children.iter().enumerate() {
        let code = match child {
            Sub::Unknown => NONE,
            Sub::Leaf(false) => FREE,
            Sub::Leaf(true) => OCCUPIED,
            Sub::Inner => INNER,
        };
        out.data[at + i / 4] |= code << (2 * (i % 4));
    }
    out.nodes += 1 + children
        .iter()
        .filter(|c| matches!(c, Sub::Leaf(_)))
        .count();
    Sub::Inner
}
