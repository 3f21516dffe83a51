//! OctoMap's octree with max-likelihood leaves: each voxel is unknown, free or occupied. Keys
//! and child order are OctoMap's, so a tree built here and one read from a `.bt` file agree
//! node for node.

/// Levels below the root: voxel keys are 16-bit on each axis.
pub const DEPTH: u32 = 16;
/// The key of the voxel whose lower corner is the origin, on each axis.
const KEY_ORIGIN: i64 = 1 << (DEPTH - 1);

/// A voxel's key: `floor(coordinate / resolution) + 32768` on each axis, as OctoMap's
/// `coordToKey`.
pub type Key = [u16; 3];

/// A node of the tree: a leaf (free or occupied, at any depth once pruned) or eight children.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Node {
    Leaf(bool),
    Inner(Box<[Option<Node>; 8]>),
}

impl Node {
    pub(crate) fn empty_inner() -> Node {
        Node::Inner(Box::new(Default::default()))
    }
}

/// An occupancy octree at one resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct OcTree {
    resolution: f64,
    /// The root, always inner while the tree holds anything.
    pub(crate) root: Option<Node>,
}

/// A leaf as [`OcTree::leaves`] gives it: the centre of its cube, the cube's edge in metres,
/// and whether it is occupied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leaf {
    /// The cube's centre, metres.
    pub centre: [f64; 3],
    /// The cube's edge, metres (the resolution, or a power of two times it once pruned).
    pub size: f64,
    /// Occupied (else free).
    pub occupied: bool,
}

/// Which of a node's eight children at `depth` (0 = the root's children) holds `key`:
/// bit 0 from x, bit 1 from y, bit 2 from z.
fn child_index(key: &Key, depth: u32) -> usize {
    let bit = DEPTH - 1 - depth;
    let b = |k: u16| ((k >> bit) & 1) as usize;
    b(key[0]) | (b(key[1]) << 1) | (b(key[2]) << 2)
}

impl OcTree {
    /// An empty tree of voxels `resolution` metres on a side.
    pub fn new(resolution: f64) -> OcTree {
        OcTree {
            resolution,
            root: None,
        }
    }

    pub(crate) fn with_root(resolution: f64, root: Option<Node>) -> OcTree {
        OcTree { resolution, root }
    }

    /// The voxel edge, metres.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The key of the voxel holding `point`, or `None` outside the tree's ±32768 voxels.
    pub fn key_of(&self, point: [f64; 3]) -> Option<Key> {
        let mut key = [0u16; 3];
        for (k, c) in key.iter_mut().zip(point) {
            let v = (c / self.resolution).floor();
            if !v.is_finite() {
                return None;
            }
            let v = v as i64 + KEY_ORIGIN;
            *k = u16::try_from(v).ok()?;
        }
        Some(key)
    }

    /// The centre of voxel `key`.
    pub fn centre_of(&self, key: &Key) -> [f64; 3] {
        key.map(|k| (k as i64 - KEY_ORIGIN) as f64 * self.resolution + 0.5 * self.resolution)
    }

    /// Sets voxel `key` free or occupied, splitting a pruned leaf above it if need be.
    pub fn set(&mut self, key: &Key, occupied: bool) {
        let mut node = self.root.get_or_insert_with(Node::empty_inner);
        for depth in 0..DEPTH {
            if let Node::Leaf(v) = *node {
                *node = Node::Inner(Box::new(std::array::from_fn(|_| Some(Node::Leaf(v)))));
            }
            let Node::Inner(children) = node else {
                unreachable!("split above")
            };
            let slot = &mut children[child_index(key, depth)];
            node = if depth + 1 == DEPTH {
                slot.insert(Node::Leaf(occupied))
            } else {
                slot.get_or_insert_with(Node::empty_inner)
            };
        }
    }

    /// Voxel `key`: `Some(occupied)`, or `None` where unknown.
    pub fn get(&self, key: &Key) -> Option<bool> {
        let mut node = self.root.as_ref()?;
        for depth in 0..DEPTH {
            match node {
                Node::Leaf(v) => return Some(*v),
                Node::Inner(children) => node = children[child_index(key, depth)].as_ref()?,
            }
        }
        match node {
            Node::Leaf(v) => Some(*v),
            Node::Inner(_) => None,
        }
    }

    /// Merges every node whose eight children are leaves of one state into one leaf, from the
    /// bottom up, as OctoMap's `prune`. The root stays a node of children.
    pub fn prune(&mut self) {
        if let Some(Node::Inner(children)) = &mut self.root {
            for child in children.iter_mut().flatten() {
                prune_node(child);
            }
        }
    }

    /// Nodes in the tree, the root among them (the `size` of a `.bt` file).
    pub fn node_count(&self) -> usize {
        fn count(node: &Node) -> usize {
            match node {
                Node::Leaf(_) => 1,
                Node::Inner(children) => 1 + children.iter().flatten().map(count).sum::<usize>(),
            }
        }
        self.root.as_ref().map_or(0, count)
    }

    /// Every leaf, in the tree's depth-first child order.
    pub fn leaves(&self) -> Vec<Leaf> {
        let mut out = Vec::new();
        if let Some(root) = &self.root {
            self.collect(root, 0, [0; 3], &mut out);
        }
        out
    }

    /// The centres of every occupied and every free voxel, pruned leaves expanded to the
    /// voxels they stand for.
    pub fn voxel_centres(&self) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
        (self.centres(true), self.centres(false))
    }

    /// The centres of every occupied (or every free) voxel, pruned leaves expanded.
    pub fn centres(&self, occupied: bool) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        for leaf in self.leaves().into_iter().filter(|l| l.occupied == occupied) {
            let n = (leaf.size / self.resolution).round() as usize;
            let first = leaf
                .centre
                .map(|c| c - 0.5 * leaf.size + 0.5 * self.resolution);
            out.reserve(n * n * n);
            for k in 0..n * n * n {
                let at = [k % n, (k / n) % n, k / (n * n)];
                out.push([0, 1, 2].map(|a| first[a] + at[a] as f64 * self.resolution));
            }
        }
        out
    }

    fn collect(&self, node: &Node, depth: u32, key: [u32; 3], out: &mut Vec<Leaf>) {
        match node {
            Node::Leaf(occupied) => {
                let levels_below = DEPTH - depth;
                let size = self.resolution * (1u64 << levels_below) as f64;
                let lower = key.map(|k| (k as i64 - KEY_ORIGIN) as f64 * self.resolution);
                out.push(Leaf {
                    centre: lower.map(|c| c + 0.5 * size),
                    size,
                    occupied: *occupied,
                });
            }
            Node::Inner(children) => {
                let bit = DEPTH - 1 - depth;
                for (i, child) in children.iter().enumerate() {
                    if let Some(child) = child {
                        let k = [0, 1, 2].map(|axis| key[axis] | (((i >> axis) as u32 & 1) << bit));
                        self.collect(child, depth + 1, k, out);
                    }
                }
            }
        }
    }
}

fn prune_node(node: &mut Node) {
    let Node::Inner(children) = node else { return };
    for child in children.iter_mut().flatten() {
        prune_node(child);
    }
    let first = match &children[0] {
        Some(Node::Leaf(v)) => *v,
        _ => return,
    };
    if children.iter().all(|c| *c == Some(Node::Leaf(first))) {
        *node = Node::Leaf(first);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_octomaps() {
        let tree = OcTree::new(0.2);
        assert_eq!(tree.key_of([0.0, 0.1, -0.1]), Some([32768, 32768, 32767]));
        assert_eq!(
            tree.centre_of(&[32768, 32767, 32770]),
            [0.1, -0.1, 0.5].map(|c| c)
        );
        assert_eq!(tree.key_of([1e9, 0.0, 0.0]), None);
        assert_eq!(tree.key_of([f64::NAN, 0.0, 0.0]), None);
    }

    #[test]
    fn pruning_merges_eight_equal_leaves_and_set_splits_them_again() {
        let mut tree = OcTree::new(1.0);
        for i in 0..8u16 {
            tree.set(
                &[32768 + (i & 1), 32768 + ((i >> 1) & 1), 32768 + (i >> 2)],
                false,
            );
        }
        let before = tree.node_count();
        tree.prune();
        assert_eq!(tree.node_count(), before - 8);
        let leaves = tree.leaves();
        assert_eq!(leaves.len(), 1);
        assert_eq!(leaves[0].size, 2.0);
        assert_eq!(leaves[0].centre, [1.0, 1.0, 1.0]);
        tree.set(&[32769, 32769, 32769], true);
        assert_eq!(tree.get(&[32769, 32769, 32769]), Some(true));
        assert_eq!(tree.get(&[32768, 32768, 32768]), Some(false));
        assert_eq!(tree.get(&[32770, 32768, 32768]), None);
        assert_eq!(tree.leaves().len(), 8);
        let (occupied, free) = tree.voxel_centres();
        assert_eq!((occupied, free.len()), (vec![[1.5, 1.5, 1.5]], 7));
        tree.prune();
        let (_, free) = tree.voxel_centres();
        assert!(free.contains(&[0.5, 0.5, 0.5]) && free.contains(&[1.5, 0.5, 1.5]));
    }
}
